"""External expression classifier (thesis §3.4.3, footnote 6: normal-map renders).

Meshes are rendered to orthographic normal maps (``render.normal_map``, 3 x R x R, front-most
interpolated vertex normal, 0 off-mesh) over the narrow-face region, and a small CNN
classifies them into the 7 emotion classes (neutral, anger, disgust, fear, happiness,
sadness, surprise). It is trained on the emotion samples of training identities only; its
accuracy on the ground-truth emotion samples of held-out test identities is reported next
to the expression-transfer accuracy it measures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .render import normal_map


@dataclass(frozen=True, kw_only=True)
class ClassifierConfig:
    resolution: int = 64
    extent_mm: float | None = None          # None: fitted to the region's bounding box
    steps: int = 600
    batch_size: int = 64
    lr: float = 2e-3
    seed: int = 0
    threads: int = 2


class ExpressionCNN(nn.Module):
    def __init__(self, n_classes: int = 7) -> None:
        super().__init__()

        def blk(i, o):
            return nn.Sequential(nn.Conv2d(i, o, 3, padding=1, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True),
                                 nn.MaxPool2d(2))

        self.f = nn.Sequential(blk(3, 16), blk(16, 32), blk(32, 64), blk(64, 64))
        self.head = nn.Sequential(nn.Flatten(), nn.Dropout(0.3), nn.Linear(64 * 16, 128), nn.ReLU(inplace=True),
                                  nn.Linear(128, n_classes))

    def forward(self, x):
        return self.head(self.f(x))


class NormalMapRenderer:
    """Normal maps of the narrow-face region (vertices < region) of template-topology meshes."""

    def __init__(self, triangles: np.ndarray, region_vertices: int, reference: np.ndarray, *, resolution: int,
                 extent_mm: float | None = None) -> None:
        self.tris = triangles[(triangles < region_vertices).all(1)]
        ref = reference[:region_vertices]
        lo, hi = ref[:, :2].min(0), ref[:, :2].max(0)
        self.center = tuple(((lo + hi) / 2).tolist())
        self.extent = float(extent_mm if extent_mm is not None else (hi - lo).max() * 1.08)
        self.resolution = resolution
        self.region = region_vertices

    def __call__(self, verts: np.ndarray) -> np.ndarray:
        v = np.asarray(verts)
        if v.ndim == 2:
            return normal_map(v[: self.region], self.tris, resolution=self.resolution, center_mm=self.center,
                              extent_mm=self.extent)
        return np.stack([self(x) for x in v])


class ExpressionClassifier:
    def __init__(self, renderer: NormalMapRenderer, net: ExpressionCNN) -> None:
        self.renderer = renderer
        self.net = net

    @torch.no_grad()
    def predict(self, verts: np.ndarray, *, batch: int = 128) -> np.ndarray:
        self.net.eval()
        out = []
        for s in range(0, len(verts), batch):
            x = torch.from_numpy(self.renderer(verts[s:s + batch]))
            out.append(self.net(x).argmax(1).numpy())
        return np.concatenate(out) if out else np.zeros(0, np.int64)


def train_classifier(verts: np.ndarray, labels: np.ndarray, *, triangles: np.ndarray, region_vertices: int,
                     reference: np.ndarray, cfg: ClassifierConfig = ClassifierConfig(), log=print) -> ExpressionClassifier:
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rend = NormalMapRenderer(triangles, region_vertices, reference, resolution=cfg.resolution, extent_mm=cfg.extent_mm)
    imgs = rend(verts)
    y = torch.as_tensor(labels, dtype=torch.long)
    x = torch.from_numpy(imgs)
    net = ExpressionCNN(7)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=1e-4)
    rng = np.random.default_rng(cfg.seed)
    net.train()
    for step in range(cfg.steps):
        for g in opt.param_groups:
            g["lr"] = cfg.lr * 0.5 * (1 + np.cos(np.pi * step / cfg.steps))
        idx = rng.integers(0, len(x), cfg.batch_size)
        xb = x[idx]
        # light augmentation: 0-2 px shifts and small normal noise
        dx, dy = rng.integers(-2, 3, 2)
        xb = torch.roll(xb, shifts=(int(dy), int(dx)), dims=(2, 3))
        xb = xb + 0.02 * torch.randn_like(xb) * (xb.abs().sum(1, keepdim=True) > 0)
        loss = nn.functional.cross_entropy(net(xb), y[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        if (step + 1) % 100 == 0:
            log(f"classifier step {step + 1}: loss {float(loss):.3f}")
    return ExpressionClassifier(rend, net)
