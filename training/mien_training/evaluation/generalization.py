"""Generalisation (Davies et al. 2008; thesis 3.4.3): how well a model reconstructs unseen
faces. Each held-out mesh is projected into the model by iterative fitting (alternately fix
one space, solve the other by least squares, with the Tikhonov regulariser of eq. 3.11),
optionally initialised from given codes (e.g. the MAE encoder's: thesis Table 3.6); the
reported figure is the median per-vertex Euclidean error (mm) over the evaluation region
(vertices 0..eval_vertex_count-1, the narrow face) and over all samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GeneralizationResult", "per_vertex_error", "generalization"]


@dataclass(frozen=True, kw_only=True)
class GeneralizationResult:
    median_mm: float
    mean_mm: float
    per_sample_median_mm: np.ndarray   # (B,)
    w_id: np.ndarray                   # (B, d_id) fitted codes
    w_exp: np.ndarray                  # (B, d_exp)
    sample_count: int


def per_vertex_error(a: np.ndarray, b: np.ndarray, *, vertex_count: int | None = None) -> np.ndarray:
    """Euclidean distance per vertex (B, V) between (B, n, 3) arrays (first vertex_count)."""
    v = a.shape[1] if vertex_count is None else int(vertex_count)
    return np.linalg.norm(np.asarray(a, np.float64)[:, :v] - np.asarray(b, np.float64)[:, :v], axis=2)


def generalization(model, *, vertices: np.ndarray, eval_vertex_count: int, reg_weight: float = 0.0,
                   n_iter: int = 20, init_w_id: np.ndarray | None = None, init_w_exp: np.ndarray | None = None,
                   identity_groups: np.ndarray | None = None, batch: int = 512) -> GeneralizationResult:
    """Fit ``model`` (anything with ``fit`` and ``decode``, see ``baselines``) to ``vertices``
    (B, n, 3) mm and measure the per-vertex error over the evaluation region."""
    b = len(vertices)
    res = model.fit(np.asarray(vertices), vertex_count=eval_vertex_count, reg_weight=reg_weight, n_iter=n_iter,
                    init_w_id=init_w_id, init_w_exp=init_w_exp, identity_groups=identity_groups)
    errs = np.empty((b, eval_vertex_count), np.float32)
    for s in range(0, b, batch):
        rec = model.decode(res.w_id[s: s + batch], res.w_exp[s: s + batch], vertex_count=eval_vertex_count)
        errs[s: s + batch] = per_vertex_error(rec, np.asarray(vertices[s: s + batch]), vertex_count=eval_vertex_count)
    return GeneralizationResult(median_mm=float(np.median(errs)), mean_mm=float(errs.mean()),
                                per_sample_median_mm=np.median(errs, axis=1), w_id=res.w_id, w_exp=res.w_exp,
                                sample_count=b)
