"""Diversity of generated faces (thesis §5.4.3, "a new measure").

Objective: the mean, over p pairs of faces, of the mean vertex distance between the two
faces of a pair (mm, over the evaluation region): *global* (two independent samples),
*identity* (the pair shares the identity code, everything else resampled) and *expression*
(the pair shares the expression code(s), everything else resampled). Higher is more diverse;
the thesis compares to the training data (same statistics with pairs chosen by the labels:
random pairs; pairs of the same identity; pairs of the same expression label on different
identities). Thesis: p = 10000.

Shapes/units: mm; faces (B, n, 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .face_models import FaceModel, decode_numpy, sample_with_shared

__all__ = ["DiversityConfig", "mean_pair_distance", "model_diversity", "data_diversity"]


@dataclass(frozen=True, kw_only=True)
class DiversityConfig:
    pairs: int = 10000
    seed: int = 0
    batch: int = 500


def mean_pair_distance(a: np.ndarray, b: np.ndarray, *, vertex_count: int | None = None) -> np.ndarray:
    """(B,) mean vertex distance (mm) between corresponding faces of a, b (B, n, 3)."""
    v = a.shape[1] if vertex_count is None else vertex_count
    return np.linalg.norm(np.asarray(a[:, :v], np.float64) - np.asarray(b[:, :v], np.float64), axis=2).mean(1)


def model_diversity(model: FaceModel, *, region: int, config: DiversityConfig) -> dict:
    g = torch.Generator().manual_seed(config.seed)
    out = {}
    for kind, shared in (("global", ()), ("identity", model.identity_factors), ("expression", model.expression_factors)):
        d = []
        for s in range(0, config.pairs, config.batch):
            k = min(config.batch, config.pairs - s)
            a = model.sample_codes(k, generator=g)
            b = sample_with_shared(model, a, repeats=1, shared=shared, generator=g)
            d.append(mean_pair_distance(decode_numpy(model, a, vertex_count=region),
                                        decode_numpy(model, b, vertex_count=region)))
        out[kind] = float(np.concatenate(d).mean())
    out["pairs"] = config.pairs
    return out


def _pairs(rng, n: int, ok, count: int) -> np.ndarray:
    res = []
    while len(res) < count:
        a = rng.integers(0, n, 4 * count)
        b = rng.integers(0, n, 4 * count)
        m = (a != b) & ok(a, b)
        res.extend(zip(a[m].tolist(), b[m].tolist()))
    return np.asarray(res[:count])


def data_diversity(vertices: np.ndarray, *, identity: np.ndarray, label: np.ndarray, region: int,
                   config: DiversityConfig) -> dict:
    """Training-data diversity: ``vertices`` (N, n, 3) (may be a memmap), ``identity`` (N,),
    ``label`` (N,) expression labels (-1 = unlabelled, excluded from the expression pairs)."""
    rng = np.random.default_rng(config.seed)
    n = len(identity)
    sets = {"global": lambda a, b: np.ones(len(a), bool),
            "identity": lambda a, b: identity[a] == identity[b],
            "expression": lambda a, b: (label[a] >= 0) & (label[a] == label[b]) & (identity[a] != identity[b])}
    out = {}
    for kind, ok in sets.items():
        p = _pairs(rng, n, ok, config.pairs)
        d = []
        for s in range(0, len(p), config.batch):
            q = p[s:s + config.batch]
            d.append(mean_pair_distance(np.asarray(vertices[q[:, 0]])[:, :region], np.asarray(vertices[q[:, 1]])[:, :region]))
        out[kind] = float(np.concatenate(d).mean())
    out["pairs"] = config.pairs
    return out
