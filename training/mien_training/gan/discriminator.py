"""Discriminator with auxiliary classifiers (thesis §5.3.2, Appendix A.1 (b)).

Input: vertices (B, n_v, 3) in mm. The geometry mapping layer (eq. 5.5) makes the geometry
image (B, 3, 64, 64); it is normalised as ``(I - I_reference) * mask / input_scale_mm``
(uncovered pixels stay 0) and, during training, instance noise N(0, sigma^2) is added
(sigma = 0.1, thesis §5.4.1; noise is added where mask = 1 only). Then

* shared trunk: Conv3x3/s2 16 -> 32x32, LReLU 0.2; Conv3x3/s2 32 -> 16x16, LReLU 0.2;
* one branch per head (``real`` = WGAN critic C_real, ``identity`` C_id, ``expression`` C_exp,
  ``viseme`` C_vis): Conv3x3/s2 64 -> 8x8, LReLU; Conv3x3/s2 128 -> 4x4, LReLU; flatten 2048
  (the feature f of eqs. 5.10-5.11); Linear -> 1 (critic score) or n_classes (logits).

No normalisation layers (WGAN-GP's penalty is per sample; Gulrajani et al. 2017 advise against
batch norm in the critic). ``forward`` returns {head: output} and {head: 2048 features}.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from .config import DiscriminatorConfig
from .geometry_mapping import GeometryMapping
from .random_draws import randn_on

__all__ = ["Discriminator", "ImageCritic"]


def _block(cin: int, cout: int, slope: float) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, kernel_size=3, stride=2, padding=1), nn.LeakyReLU(slope))


class ImageCritic(nn.Module):
    """The convolutional part: normalised geometry image (B, 3, n, n) -> heads and features."""

    def __init__(self, *, heads: dict[str, int], config: DiscriminatorConfig = DiscriminatorConfig()) -> None:
        super().__init__()
        s = config.leaky_slope
        ch = (3,) + tuple(config.shared_channels)
        self.trunk = nn.Sequential(*[_block(a, b, s) for a, b in zip(ch[:-1], ch[1:])])
        side = config.image_size // 2 ** (len(config.shared_channels) + len(config.branch_channels))
        bch = (ch[-1],) + tuple(config.branch_channels)
        feat = bch[-1] * side * side
        self.feature_dim = feat
        self.heads = dict(heads)
        self.branches = nn.ModuleDict({h: nn.Sequential(*[_block(a, b, s) for a, b in zip(bch[:-1], bch[1:])],
                                                        nn.Flatten()) for h in heads})
        self.linear = nn.ModuleDict({h: nn.Linear(feat, k) for h, k in heads.items()})

    def head(self, name: str, trunk_out: Tensor) -> Tensor:
        """Output of one head from the trunk's output."""
        return self.linear[name](self.branches[name](trunk_out))

    def forward(self, image: Tensor, *, heads: tuple[str, ...] | None = None) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        x = self.trunk(image)
        out, feats = {}, {}
        for h in (heads if heads is not None else tuple(self.heads)):
            f = self.branches[h](x)
            feats[h] = f
            out[h] = self.linear[h](f)
        return out, feats


class Discriminator(nn.Module):
    """vertices (B, n_v, 3) mm -> ({head: output}, {head: features}); see the module docstring."""

    def __init__(self, *, uv: np.ndarray, triangles: np.ndarray, reference: np.ndarray,
                 n_classes: dict[str, int], config: DiscriminatorConfig = DiscriminatorConfig()) -> None:
        super().__init__()
        self.config = config
        self.mapping = GeometryMapping(uv=uv, triangles=triangles, size=config.image_size)
        ref = torch.as_tensor(np.asarray(reference, np.float32))[None]
        with torch.no_grad():
            self.register_buffer("reference_image", self.mapping(ref)[0].clone())
        self.scale = float(config.input_scale_mm)
        self.critic = ImageCritic(heads={"real": 1, **n_classes}, config=config)
        self.feature_dim = self.critic.feature_dim

    def image(self, vertices: Tensor, *, noise: float = 0.0, generator: torch.Generator | None = None) -> Tensor:
        """Normalised geometry image (B, 3, n, n), with instance noise ``noise`` (sigma)."""
        img = (self.mapping(vertices) - self.reference_image) * (self.mapping.mask / self.scale)
        if noise > 0:
            eps = randn_on(img.shape, generator=generator, dtype=img.dtype, device=img.device)
            img = img + noise * eps * self.mapping.mask
        return img

    def forward(self, vertices: Tensor, *, heads: tuple[str, ...] | None = None, noise: float = 0.0,
                generator: torch.Generator | None = None) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        return self.critic(self.image(vertices, noise=noise, generator=generator), heads=heads)
