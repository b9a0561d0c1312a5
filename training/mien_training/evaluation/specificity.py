"""Specificity (thesis §5.4.3; Davies et al. 2008): are random samples valid faces?

Objective: draw n codes from the model's prior, decode, and for each sample take the minimum
over the training faces of the mean vertex distance (mm, evaluation region); report the mean
of the n minima (lower is better). Thesis: n = 1000 against the whole training set.

Nearest training face: candidates by squared L2 on every ``stride``-th evaluation-region
vertex (a Gram-matrix computation over all training faces), then the exact mean vertex
distance on all region vertices for the ``candidates`` nearest; the minimum over those is
reported (an upper bound of the exact minimum, equal to it whenever the exact nearest face
is among the candidates; see the test).

Shapes/units: mm; training faces (T, n, 3) (a memmap is fine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .face_models import FaceModel, decode_numpy

__all__ = ["SpecificityConfig", "TrainingIndex", "specificity"]


@dataclass(frozen=True, kw_only=True)
class SpecificityConfig:
    n: int = 1000
    seed: int = 0
    stride: int = 4
    candidates: int = 16


class TrainingIndex:
    """Training faces prepared once for nearest-face queries."""

    def __init__(self, vertices: np.ndarray, indices: np.ndarray, *, region: int, stride: int) -> None:
        self.vertices = vertices
        self.indices = np.asarray(indices)
        self.region = region
        self.stride = stride
        sub = np.empty((len(self.indices), len(range(0, region, stride)) * 3), np.float32)
        for s in range(0, len(self.indices), 512):
            sub[s:s + 512] = np.asarray(vertices[self.indices[s:s + 512]])[:, :region:stride].reshape(-1, sub.shape[1])
        self.sub = torch.from_numpy(sub)
        self.sq = (self.sub.double() ** 2).sum(1)

    def nearest(self, samples: np.ndarray, *, candidates: int) -> np.ndarray:
        """(S,) min mean vertex distance (mm) of each sample (S, >= region, 3)."""
        q = torch.from_numpy(np.ascontiguousarray(samples[:, :self.region:self.stride]).reshape(len(samples), -1)).double()
        d2 = (q ** 2).sum(1, keepdim=True) - 2 * q @ self.sub.double().T + self.sq[None]
        cand = torch.topk(d2, k=min(candidates, len(self.indices)), dim=1, largest=False).indices.numpy()
        out = np.empty(len(samples))
        for i in range(len(samples)):
            rows = self.indices[np.sort(cand[i])]
            t = np.asarray(self.vertices[rows])[:, :self.region].astype(np.float64)
            out[i] = np.linalg.norm(t - samples[i, :self.region][None].astype(np.float64), axis=2).mean(1).min()
        return out


def specificity(model: FaceModel, index: TrainingIndex, *, config: SpecificityConfig) -> dict:
    g = torch.Generator().manual_seed(config.seed)
    out = []
    for s in range(0, config.n, 250):
        codes = model.sample_codes(min(250, config.n - s), generator=g)
        out.append(index.nearest(decode_numpy(model, codes, vertex_count=index.region), candidates=config.candidates))
    d = np.concatenate(out)
    return {"mean_mm": float(d.mean()), "std_mm": float(d.std()), "median_mm": float(np.median(d)), "n": config.n,
            "training_faces": int(len(index.indices)), "stride": config.stride, "candidates": config.candidates}
