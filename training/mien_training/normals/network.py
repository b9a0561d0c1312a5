"""The cross-modal face-normal network of thesis §6.2, with deactivable skip connections.

Two encoder/decoder pairs share one latent space (Figure 6.2): an image encoder ``E_I`` and a
normal encoder ``E_N`` map a (B, 3, R, R) input to a (B, C, R/32, R/32) latent; an image decoder
``D_I`` and a normal decoder ``D_N`` map it back. The three passes trained are image→normal
(E_I→D_N), image→image (E_I→D_I) and normal→normal (E_N→D_N).

Skip connections (§6.2.2, Figure 6.3): each ``D_N`` stage produces ``C_i + m_i`` channels, where
``m_i`` is the channel count of the encoder feature ``F_E^i`` at that resolution. When the skip is
*active* (image→normal), the last ``m_i`` channels are replaced by their element-wise maximum with
``F_E^i``; when *inactive* (normal→normal) the stage's output is used as it is. So the normal
autoencoder cannot short-cut through the skips, while image details still reach ``D_N``.

``skip_mode`` selects the architecture of the ablation (thesis Figure 6.6):

* ``"deactivable"``: the method; skips from ``E_I`` only, off in normal→normal passes;
* ``"standard"``: ordinary concatenated U-Net skips from whichever encoder runs (``E_N`` feeds
  ``D_N`` in the normal→normal pass);
* ``"none"``: no skip connections.

Tensors: images (B, 3, R, R) in [0, 1] (grey images have three equal channels; normalised inside
the network), normals (B, 3, R, R) unit vectors in the camera frame of docs/face-normals.md (x
right, y up, z toward the viewer). Outputs: normals (B, 3, R, R) unit, a face-mask logit
(B, 1, R, R), images (B, 3, R, R) in [0, 1]. R must be a multiple of 32.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

__all__ = ["NetworkConfig", "CrossModalNet", "SKIP_MODES"]

SKIP_MODES = ("deactivable", "standard", "none")


@dataclass(frozen=True, kw_only=True)
class NetworkConfig:
    resolution: int = 128
    widths: tuple[int, ...] = (16, 24, 48, 96, 192)    # stem (R/2), then stages at R/4 .. R/32
    skip_mode: str = "deactivable"
    image_mean: float = 0.5
    image_std: float = 0.25

    def __post_init__(self):
        if self.skip_mode not in SKIP_MODES:
            raise ValueError(f"skip_mode must be one of {SKIP_MODES}, not {self.skip_mode!r}")
        if self.resolution % 32:
            raise ValueError("resolution must be a multiple of 32")


class ResBlock(nn.Module):
    """ResNet basic block (two 3x3 convolutions, batch norm, identity or 1x1 projection)."""

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.c1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.b1 = nn.BatchNorm2d(cout)
        self.c2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.b2 = nn.BatchNorm2d(cout)
        self.proj = None
        if stride != 1 or cin != cout:
            self.proj = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        y = F.relu(self.b1(self.c1(x)))
        y = self.b2(self.c2(y))
        return F.relu(y + (x if self.proj is None else self.proj(x)))


class Encoder(nn.Module):
    """Stem (3x3, stride 2) and four stages of two ResBlocks (the first strided): features at
    R/2, R/4, R/8, R/16 (the skips) and the latent at R/32."""

    def __init__(self, widths):
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(3, widths[0], 3, 2, 1, bias=False), nn.BatchNorm2d(widths[0]),
                                  nn.ReLU(inplace=True))
        self.stages = nn.ModuleList(
            nn.Sequential(ResBlock(widths[i], widths[i + 1], 2), ResBlock(widths[i + 1], widths[i + 1]))
            for i in range(len(widths) - 1))

    def forward(self, x):
        feats = [self.stem(x)]
        for s in self.stages:
            feats.append(s(feats[-1]))
        return feats[:-1], feats[-1]


class Decoder(nn.Module):
    """Latent (R/32) → output (R): per stage a 2x bilinear upsampling and a ResBlock. With skips,
    the stage at the resolution of encoder feature i outputs ``C_i + m_i`` channels (deactivable:
    the last ``m_i`` may be max-fused with the skip) or takes ``C_i + m_i`` input channels after
    concatenation (standard)."""

    def __init__(self, widths, out_channels: int, skip_mode: str):
        super().__init__()
        self.skip_mode = skip_mode
        enc = list(widths[:-1])                    # skip channels at R/2 .. R/16
        self.skip_channels = enc[::-1]              # decoder order: R/16 .. R/2
        cin = widths[-1]
        self.stages = nn.ModuleList()
        self.fuse = nn.ModuleList()
        for m in self.skip_channels:
            base = m
            if skip_mode == "deactivable":
                self.stages.append(ResBlock(cin, base + m))
                cin = base + m
            elif skip_mode == "standard":
                self.stages.append(ResBlock(cin, base))
                self.fuse.append(ResBlock(base + m, base))
                cin = base
            else:
                self.stages.append(ResBlock(cin, base))
                cin = base
        self.head = nn.Sequential(nn.Conv2d(cin, 16, 3, 1, 1), nn.ReLU(inplace=True),
                                  nn.Conv2d(16, out_channels, 3, 1, 1))

    def forward(self, latent, skips=None):
        """``skips``: encoder features (R/2 .. R/16) or None (deactivated)."""
        x = latent
        for k, stage in enumerate(self.stages):
            x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
            x = stage(x)
            if skips is not None and self.skip_mode != "none":
                s = skips[len(skips) - 1 - k]
                m = s.shape[1]
                if self.skip_mode == "deactivable":
                    x = torch.cat([x[:, :-m], torch.maximum(x[:, -m:], s)], dim=1)
                else:
                    x = self.fuse[k](torch.cat([x, s], dim=1))
            elif self.skip_mode == "standard":
                x = self.fuse[k](torch.cat([x, torch.zeros_like(x)], dim=1))
        x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
        return self.head(x)


class CrossModalNet(nn.Module):
    """E_I, E_N, D_I, D_N (see the module doc). ``forward`` is the exported image→normal pass."""

    def __init__(self, config: NetworkConfig | None = None):
        super().__init__()
        self.config = config or NetworkConfig()
        w = self.config.widths
        self.enc_image = Encoder(w)
        self.enc_normal = Encoder(w)
        self.dec_normal = Decoder(w, 4, self.config.skip_mode)     # normal xyz + face-mask logit
        self.dec_image = Decoder(w, 3, "none")

    def _prep_image(self, image):
        return (image - self.config.image_mean) / self.config.image_std

    @staticmethod
    def _normals(raw):
        n = raw[:, :3]
        return n / torch.clamp(torch.linalg.vector_norm(n, dim=1, keepdim=True), min=1e-6), raw[:, 3:4]

    def image_to_normal(self, image):
        skips, z = self.enc_image(self._prep_image(image))
        return self._normals(self.dec_normal(z, skips))

    def image_to_image(self, image):
        _, z = self.enc_image(self._prep_image(image))
        return torch.sigmoid(self.dec_image(z))

    def normal_to_normal(self, normals):
        skips, z = self.enc_normal(normals)
        use = skips if self.config.skip_mode == "standard" else None
        return self._normals(self.dec_normal(z, use))

    def forward(self, image):
        n, mask_logit = self.image_to_normal(image)
        return n, torch.sigmoid(mask_logit)
