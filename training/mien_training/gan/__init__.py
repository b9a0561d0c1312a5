"""Chapter-5 GAN: a decoupled 3D face model by adversarial learning (thesis ch. 5, App. A.1).

Modules (one algorithm per file): ``uv_parameterization`` (harmonic UV map of the template),
``geometry_mapping`` (vertices -> geometry image, eq. 5.5), ``generator`` / ``discriminator``
(Appendix A.1), ``labels`` (which samples carry which label), ``losses`` (WGAN-GP, weighted
classification, feature loss, Laplacian regulariser), ``checkpoint`` and ``train`` (CLI); ours:
``pair_critic`` (same-identity pair critic), ``output_subspace`` (faces kept in the training faces'
principal subspace), ``fork``, ``weight_average``, ``recipe`` (the shipped ict-gan's training in one
program), ``sanity``; ``evaluate`` (CLI: the evaluation table of ``training/reports/gan.md``, over
``mien_training.evaluation``); the reports that write sections of the shipped card: ``code_leakage_report``,
``label_code_report``, ``seed_spread_report`` (``trainer_reports``: what the checkpoint reports share).
Public API used by evaluation / ONNX export: ``Generator`` and ``checkpoint.load_generator``.
"""

from .checkpoint import GanMeta, load_generator
from .config import GanConfig
from .generator import Generator

__all__ = ["Generator", "GanMeta", "GanConfig", "load_generator"]
