"""The multilinear autoencoder (thesis ch. 3): x = mean + U (C x2 w_id x3 w_exp) with an encoder
heightmap -> (w_id, w_exp).

Modules: ``multilinear_decoder`` (HOSVD-initialised decoder), ``encoder`` (ResNet-18-style
heightmap encoder), ``autoencoder`` (the two chained), ``losses`` (eq. 3.5-3.10),
``corpus_adapter`` (what training needs from the corpus), ``heightmap_pool`` (the encoder's
input pool), ``priors`` (medoid code priors), ``fitting`` (alternating least squares of codes),
``eval_models`` (the MAE and the baselines behind one evaluation interface), ``train``
(``python -m mien_training.mae.train``) and ``evaluate`` (``python -m mien_training.mae.evaluate``).
"""

from .autoencoder import MultilinearAutoencoder
from .encoder import HeightmapEncoder
from .multilinear_decoder import MultilinearDecoder, hosvd_init

__all__ = ["MultilinearDecoder", "hosvd_init", "HeightmapEncoder", "MultilinearAutoencoder"]
