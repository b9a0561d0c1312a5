"""Multilinear autoencoder models (thesis ch. 3): HOSVD-initialised multilinear decoder,
ResNet-18-style heightmap encoder, and the autoencoder that chains them."""

from .multilinear_decoder import MultilinearDecoder, hosvd_init
from .encoder import HeightmapEncoder
from .mae import MultilinearAutoencoder

__all__ = ["MultilinearDecoder", "hosvd_init", "HeightmapEncoder", "MultilinearAutoencoder"]
