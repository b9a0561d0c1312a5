"""Specificity (thesis §5.4.3; Davies et al. 2008): are random samples valid faces?

Objective: draw n codes from the model's prior, decode, and for each sample take the minimum
over the training faces of the mean vertex distance (mm, evaluation region); report the mean
of the n minima (lower is better). Thesis: n = 1000 against the whole training set.

One nearest-face search (:class:`TrainingIndex`) serves two samplers: :func:`specificity`
draws codes through the :class:`face_models.FaceModel` interface (torch generator; the GAN
evaluation), :func:`prior_specificity` draws (w_id, w_exp) from two numpy
:class:`baselines.fitting.Prior` objects and decodes with any callable (the MAE evaluation
and the baselines report).

Nearest training face: candidates by squared L2 on every ``stride``-th evaluation-region
vertex (a Gram-matrix computation over all training faces), then the exact mean vertex
distance on all region vertices for the ``candidates`` nearest; the minimum over those is
reported (an upper bound of the exact minimum, equal to it whenever the exact nearest face
is among the candidates; see the test).

Shapes/units: mm; training faces (T, n, 3) (a memmap is fine).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from ..baselines.fitting import Prior
from .face_models import FaceModel, decode_numpy

__all__ = ["SpecificityConfig", "SpecificityResult", "TrainingIndex", "specificity", "prior_specificity"]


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


@dataclass(frozen=True, kw_only=True)
class SpecificityResult:
    mean_mm: float
    std_mm: float
    per_sample_mm: np.ndarray   # (n,)


def prior_specificity(decode: Callable[[np.ndarray, np.ndarray], np.ndarray], prior_id: Prior, prior_exp: Prior,
                      index: TrainingIndex, *, n: int = 1000, seed: int = 0, candidates: int = 16,
                      batch: int = 250) -> SpecificityResult:
    """Specificity of a (w_id, w_exp) model: ``n`` identity codes then ``n`` expression codes from
    ``np.random.default_rng(seed)`` via the priors, ``decode(w_id, w_exp)`` -> (B, >= region, 3) mm."""
    rng = np.random.default_rng(seed)
    w_id = prior_id.sample(n, rng=rng)
    w_exp = prior_exp.sample(n, rng=rng)
    out = np.concatenate([index.nearest(np.asarray(decode(w_id[a:a + batch], w_exp[a:a + batch])), candidates=candidates)
                          for a in range(0, n, batch)])
    return SpecificityResult(mean_mm=float(out.mean()), std_mm=float(out.std()), per_sample_mm=out)
