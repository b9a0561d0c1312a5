"""The multilinear autoencoder (thesis §3.3): heightmap encoder followed by the multilinear decoder.

heightmap (B, 1, R, R) in [0, 1] -> (vertices (B, n, 3) mm, w_id (B, d_id), w_exp (B, d_exp)).
"""

from __future__ import annotations

import torch
from torch import nn

from .encoder import HeightmapEncoder
from .multilinear_decoder import MultilinearDecoder


class MultilinearAutoencoder(nn.Module):
    def __init__(self, encoder: HeightmapEncoder, decoder: MultilinearDecoder) -> None:
        super().__init__()
        if (encoder.d_id, encoder.d_exp) != (decoder.d_id, decoder.d_exp):
            raise ValueError("encoder and decoder code dimensions differ")
        self.encoder = encoder
        self.decoder = decoder

    def forward(self, heightmap: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        w_id, w_exp = self.encoder(heightmap)
        return self.decoder(w_id.float(), w_exp.float()), w_id, w_exp
