"""Code priors from training codes (thesis §3.4.3): to account for an imbalanced number of
samples per label, codes are grouped by label, each group is summarised by its medoid, and
the normal distribution's mean/std are computed over the per-group medoids (identity codes
grouped by identity label, expression codes by expression label; unlabelled samples are
not used for the expression prior)."""

from __future__ import annotations

import numpy as np


def medoid(x: np.ndarray) -> np.ndarray:
    if len(x) <= 2:
        return x.mean(0)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1).sum(1)
    return x[np.argmin(d)]


def group_medoids(codes: np.ndarray, labels: np.ndarray) -> np.ndarray:
    labs = np.unique(labels[labels >= 0])
    return np.stack([medoid(codes[labels == g]) for g in labs])


def medoid_prior(codes: np.ndarray, labels: np.ndarray, *, min_std: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    m = group_medoids(np.asarray(codes, np.float64), np.asarray(labels))
    return m.mean(0), np.maximum(m.std(0), min_std)
