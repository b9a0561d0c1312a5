"""MLP generator of the chapter-5 GAN (thesis §5.3.2, Appendix A.1 (a)).

``G(z_id, z_exp, z_vis, z_noise)``: the four codes (each (B, d) float32, priors N(0, I)) are
concatenated in :data:`FACTORS` order into z (B, 100), then

    h = LeakyReLU_0.2(Linear(z, 512));  d = Linear(h, 3 n_v) * displacement_scale_mm

and the output is ``reference + d.reshape(B, n_v, 3)``: vertex positions in mm, template vertex
order, corpus frame (+y up, +z out). The reference mesh (mean training face) is a buffer of the
module, so the network is self-contained (ONNX export, ``checkpoint.load_generator``).
``displacements`` returns ``d`` alone (used by the Laplacian regulariser, eq. 5.12).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from .config import FACTORS, GeneratorConfig

__all__ = ["Generator"]


class Generator(nn.Module):
    """Two fully connected layers -> displacements from a reference mesh (mm)."""

    def __init__(self, *, reference: np.ndarray | Tensor, config: GeneratorConfig = GeneratorConfig()) -> None:
        super().__init__()
        ref = torch.as_tensor(np.asarray(reference, dtype=np.float32))
        if ref.ndim != 2 or ref.shape[1] != 3:
            raise ValueError(f"reference must be (n_v, 3), got {tuple(ref.shape)}")
        dims = config.dims
        if tuple(dims) != FACTORS:
            raise ValueError(f"factor order must be {FACTORS}, got {tuple(dims)}")
        self.config = config
        self.factor_dims: dict[str, int] = dict(dims)
        self.n_vertices = int(ref.shape[0])
        self.register_buffer("reference", ref.clone())
        self.fc1 = nn.Linear(config.latent_dim, config.hidden)
        self.act = nn.LeakyReLU(config.leaky_slope)
        self.fc2 = nn.Linear(config.hidden, 3 * self.n_vertices)
        self.scale = float(config.displacement_scale_mm)
        # start near the reference face: small last layer (ours)
        with torch.no_grad():
            self.fc2.weight.mul_(0.1)
            self.fc2.bias.zero_()

    def latent(self, identity: Tensor, expression: Tensor, viseme: Tensor, noise: Tensor) -> Tensor:
        """Concatenate the factor codes into z (B, latent_dim), checking their widths."""
        parts = (identity, expression, viseme, noise)
        tracing = torch.jit.is_tracing() or torch.compiler.is_compiling()
        for name, p in zip(FACTORS, parts if not tracing else ()):
            if p.ndim != 2 or p.shape[1] != self.factor_dims[name]:
                raise ValueError(f"{name} code must be (B, {self.factor_dims[name]}), got {tuple(p.shape)}")
        return torch.cat(parts, dim=1)

    def displacements(self, identity: Tensor, expression: Tensor, viseme: Tensor, noise: Tensor) -> Tensor:
        """(B, n_v, 3) displacement from the reference, mm."""
        z = self.latent(identity, expression, viseme, noise)
        d = self.fc2(self.act(self.fc1(z)))
        return (d * self.scale).reshape(z.shape[0], self.n_vertices, 3)

    def forward(self, identity: Tensor, expression: Tensor, viseme: Tensor, noise: Tensor) -> Tensor:
        """(B, n_v, 3) float32 vertex positions, mm (reference + displacement), template order."""
        return self.reference + self.displacements(identity, expression, viseme, noise)

    def sample_codes(self, *, batch: int, generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """Codes of all factors drawn from their N(0, I) priors."""
        return {k: torch.randn(batch, d, generator=generator) for k, d in self.factor_dims.items()}
