"""Losses of the multilinear autoencoder (thesis eq. 3.5-3.10)."""

from .generative import generative_loss
from .latent import LatentBank, latent_loss

__all__ = ["generative_loss", "LatentBank", "latent_loss"]
