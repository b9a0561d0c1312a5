"""Code priors from fitted training codes (thesis §3.4.3), for every model.

Objective: an independent normal prior N(mean, std) per code dimension. To correct for an
imbalanced number of samples per label, codes are grouped by label (-1 = unlabelled, not
used), each group is summarised by its medoid and mean / std are taken over the per-group
medoids; without labels (or with fewer than two groups) over the codes themselves.

Shapes: codes (N, d), labels (N,) int; the prior's mean and std are (d,).
"""

from __future__ import annotations

import numpy as np

from ..baselines.fitting import Prior

__all__ = ["medoid", "code_prior"]


def medoid(codes: np.ndarray) -> np.ndarray:
    """The member minimising the sum of Euclidean distances to the others; for one or two
    codes (where every member is a medoid) their mean."""
    x = np.asarray(codes, np.float64)
    if len(x) <= 2:
        return x.mean(0)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1).sum(1)
    return x[np.argmin(d)]


def code_prior(codes: np.ndarray, *, labels: np.ndarray | None = None, ddof: int = 1,
               min_std: float = 1e-8) -> Prior:
    """Prior of ``codes`` (N, d), from the per-label medoids when ``labels`` (N,) are given.
    ``ddof``: delta degrees of freedom of the std (the MAE's bundle priors use 0, the
    baselines report 1); std is floored at ``min_std``."""
    c = np.asarray(codes, np.float64)
    if labels is not None:
        lab = np.asarray(labels)
        groups = [g for g in np.unique(lab) if g >= 0]
        if len(groups) >= 2:
            c = np.stack([medoid(c[lab == g]) for g in groups])
        elif (lab >= 0).any():
            c = c[lab >= 0]
    return Prior.from_codes(c, ddof=ddof, min_std=min_std)
