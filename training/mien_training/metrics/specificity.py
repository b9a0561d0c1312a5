"""Specificity (Davies et al. 2008; thesis 3.4.3): are random model samples valid faces?

Draw ``n_samples`` (1000) codes from independent normal priors per factor, decode them and,
for each, take the minimum over the training faces of the mean vertex distance (mm, over the
evaluation region); specificity is the mean of those minima.

Priors (``code_prior``): per-dimension sample mean and std of the training codes; where
labels exist, the codes are first grouped by label, each group summarised by its medoid
and the statistics computed over the medoids (the thesis' correction for imbalanced labels).

Nearest training face: exactly (``n_candidates=None``) or, by default, among the
``n_candidates`` nearest by RMS distance on every ``prefilter_stride``-th vertex, which is a
cheap Gram-matrix computation; the exact mean distance is then evaluated for those only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..baselines.fitting import Prior

__all__ = ["SpecificityResult", "medoid", "code_prior", "specificity", "nearest_mean_distance"]


@dataclass(frozen=True, kw_only=True)
class SpecificityResult:
    mean_mm: float
    std_mm: float
    per_sample_mm: np.ndarray   # (n_samples,)


def medoid(codes: np.ndarray) -> np.ndarray:
    """The member minimising the sum of Euclidean distances to the others."""
    c = np.asarray(codes, np.float64)
    if len(c) <= 2:
        return c[0]
    sq = (c * c).sum(1)
    d = np.sqrt(np.maximum(sq[:, None] + sq[None] - 2 * c @ c.T, 0.0))
    return c[int(np.argmin(d.sum(1)))]


def code_prior(codes: np.ndarray, *, labels: np.ndarray | None = None) -> Prior:
    """Normal prior from codes (N, d); with labels (N,) (-1 = unlabelled, ignored), from the
    per-label medoids."""
    c = np.asarray(codes, np.float64)
    if labels is None:
        return Prior.from_codes(c)
    lab = np.asarray(labels)
    groups = [g for g in np.unique(lab) if g >= 0]
    if len(groups) < 2:
        return Prior.from_codes(c[lab >= 0] if (lab >= 0).any() else c)
    meds = np.stack([medoid(c[lab == g]) for g in groups])
    return Prior.from_codes(meds)


def nearest_mean_distance(samples: np.ndarray, training: np.ndarray, *, vertex_count: int,
                          n_candidates: int | None = 20, prefilter_stride: int = 8, chunk: int = 256) -> np.ndarray:
    """min over training faces of the mean vertex distance, for each sample (S, n, 3)."""
    s = np.asarray(samples, np.float64)[:, :vertex_count]
    t_all = training
    nt = len(t_all)
    best = np.full(len(s), np.inf)
    if n_candidates is None or n_candidates >= nt:
        for a in range(0, nt, chunk):
            t = np.asarray(t_all[a: a + chunk], np.float64)[:, :vertex_count]
            for i in range(len(s)):
                d = np.linalg.norm(t - s[i][None], axis=2).mean(axis=1)
                best[i] = min(best[i], d.min())
        return best
    sub = slice(None, None, prefilter_stride)
    sv = s[:, sub].reshape(len(s), -1)
    ssq = (sv * sv).sum(1)
    d2 = np.empty((len(s), nt))
    for a in range(0, nt, chunk):
        tv = np.asarray(t_all[a: a + chunk], np.float64)[:, :vertex_count][:, sub].reshape(-1, sv.shape[1])
        d2[:, a: a + len(tv)] = ssq[:, None] + (tv * tv).sum(1)[None] - 2.0 * sv @ tv.T
    k = min(n_candidates, nt)
    cand = np.argpartition(d2, k - 1, axis=1)[:, :k]          # (S, k)
    for i in range(len(s)):
        idx = np.sort(cand[i])
        t = np.asarray(t_all[idx], np.float64)[:, :vertex_count]
        best[i] = np.linalg.norm(t - s[i][None], axis=2).mean(axis=1).min()
    return best


def specificity(model, *, training_vertices: np.ndarray, eval_vertex_count: int, prior_id: Prior | None = None,
                prior_exp: Prior | None = None, n_samples: int = 1000, seed: int = 0, n_candidates: int | None = 20,
                prefilter_stride: int = 8, batch: int = 250) -> SpecificityResult:
    """Specificity of ``model`` w.r.t. ``training_vertices`` (T, n, 3) (may be a memmap).
    Priors default to the model's own (``model.prior_id`` / ``prior_exp``)."""
    rng = np.random.default_rng(seed)
    pi = prior_id if prior_id is not None else model.prior_id
    pe = prior_exp if prior_exp is not None else model.prior_exp
    w_id = pi.sample(n_samples, rng=rng)
    w_exp = pe.sample(n_samples, rng=rng)
    out = np.empty(n_samples)
    for a in range(0, n_samples, batch):
        dec = model.decode(w_id[a: a + batch], w_exp[a: a + batch], vertex_count=eval_vertex_count)
        out[a: a + batch] = nearest_mean_distance(dec, training_vertices, vertex_count=eval_vertex_count,
                                                  n_candidates=n_candidates, prefilter_stride=prefilter_stride)
    return SpecificityResult(mean_mm=float(out.mean()), std_mm=float(out.std()), per_sample_mm=out)
