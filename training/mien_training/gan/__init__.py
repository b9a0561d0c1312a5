"""Chapter-5 GAN: a decoupled 3D face model by adversarial learning (thesis ch. 5, App. A.1).

Modules (one algorithm per file): ``uv_parameterization`` (harmonic UV map of the template),
``geometry_mapping`` (vertices -> geometry image, eq. 5.5), ``generator`` / ``discriminator``
(Appendix A.1), ``labels`` (which samples carry which label), ``losses`` (WGAN-GP, weighted
classification, feature loss, Laplacian regulariser), ``checkpoint`` and ``train`` (CLI); side
critics and judges of our own, off by default: ``pair_critic``, ``neutral_critic``,
``nearest_mean_judge`` (fixed nearest-class-mean judge of the label-code faces).
Public API used by evaluation / ONNX export: ``Generator`` and ``checkpoint.load_generator``.
"""

from .checkpoint import GanMeta, load_generator
from .config import GanConfig
from .generator import Generator

__all__ = ["Generator", "GanMeta", "GanConfig", "load_generator"]
