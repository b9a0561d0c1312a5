"""Fitting identity / expression codes of a (multi)linear face model to registered meshes.

Alternating least squares (Vlasic et al. 2005; thesis 3.4.3): with the expression code fixed
the model is affine in the identity code and vice versa, so each half-step is a linear least
squares problem, here with the Tikhonov term of thesis eq. 3.11::

    E(w_id, w_exp) = ||x_R - f_R(w_id, w_exp)||^2 / |R| + reg_weight * (||(w_id - mu_id) / sd_id||^2
                                                                  + ||(w_exp - mu_exp) / sd_exp||^2)

over the vertices R of the evaluation region (so the data term is the mean squared vertex
error in mm^2). Samples can share one identity code (``identity_groups``: the thesis'
"simultaneously registering all the expressions of a same identity").

Speed: a model exposes ``reduced(vertex_count)``: an orthonormal basis Q of the span of its
region rows, so the residual splits into a constant (outside span Q) plus a small k-dim
problem; all iterations run on k-dim projections (k = 256 for a rank-256 vertex basis), and
the normal equations of each half-step are built from the precomputed core Gram matrix
(``_Normal``), never from per-sample design matrices. 1000 meshes x 30 iterations at 65/20
take a few seconds per start on 2 cores.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["Prior", "FitResult", "Reduced", "FittableModel", "fit_alternating", "codes_prior_or_default"]


@dataclass(frozen=True, kw_only=True)
class Prior:
    """Independent normal per code dimension."""

    mean: np.ndarray   # (d,)
    std: np.ndarray    # (d,) > 0

    @classmethod
    def from_codes(cls, codes: np.ndarray, *, ddof: int = 1, min_std: float = 1e-8) -> "Prior":
        """Sample mean and std (``ddof`` delta degrees of freedom, floored at ``min_std``) of codes (N, d)."""
        c = np.asarray(codes, np.float64)
        sd = c.std(axis=0, ddof=ddof) if len(c) > ddof else np.ones(c.shape[1])
        return cls(mean=c.mean(axis=0), std=np.maximum(sd, min_std))

    def sample(self, n: int, *, rng: np.random.Generator) -> np.ndarray:
        return self.mean + self.std * rng.standard_normal((n, len(self.mean)))


@dataclass(frozen=True, kw_only=True)
class FitResult:
    w_id: np.ndarray       # (B, d_id) (one row per sample, also with identity groups)
    w_exp: np.ndarray      # (B, d_exp)
    objective: np.ndarray  # (B,) final value of E per sample (data term + regulariser)
    iterations: int


@dataclass(frozen=True, kw_only=True)
class Reduced:
    """Region-restricted model in an orthonormal basis Q (3V x k) of its span:
    ``f_R(w_id, w_exp) = mean_R + Q g(w_id, w_exp)`` with
    ``g = core x2 w_id x3 w_exp + lin_id w_id + lin_exp w_exp`` (the linear terms are used by
    the additive model; a multilinear model has them zero)."""

    q: np.ndarray                 # (3V, k)
    mean: np.ndarray              # (3V,)
    core: np.ndarray | None       # (k, d_id, d_exp)
    lin_id: np.ndarray | None     # (k, d_id)
    lin_exp: np.ndarray | None    # (k, d_exp)
    vertex_count: int
    gram: np.ndarray | None = None  # (d_id, d_exp, d_id, d_exp) = core^T core, computed if absent

    def core_gram(self) -> np.ndarray:
        if self.gram is not None:
            return self.gram
        k, d_id, d_exp = self.core.shape
        cm = self.core.reshape(k, d_id * d_exp)
        return (cm.T @ cm).reshape(d_id, d_exp, d_id, d_exp)


class FittableModel(Protocol):
    prior_id: Prior
    prior_exp: Prior

    @property
    def vertex_count(self) -> int: ...

    def reduced(self, vertex_count: int) -> Reduced: ...


class _Normal:
    """Normal equations of the two half-steps without forming per-sample design matrices:
    with H = core^T core (precomputed) and YC = y^T core, A^T A and A^T y of either code are
    small matrix products of the other code's outer product with H."""

    def __init__(self, red: Reduced, y: np.ndarray):
        self.y2 = (y * y).sum(axis=1)
        if red.core is not None:
            k, d_id, d_exp = red.core.shape
            h = red.core_gram()
            self.g_id = np.ascontiguousarray(h.transpose(0, 2, 1, 3).reshape(d_id * d_id, d_exp * d_exp))
            self.g_exp = np.ascontiguousarray(h.transpose(1, 3, 0, 2).reshape(d_exp * d_exp, d_id * d_id))
            self.yc = (y @ red.core.reshape(k, -1)).reshape(len(y), d_id, d_exp)
            self.d = (d_id, d_exp)
            self.core = True
        else:
            self.core = False
            self.lii = red.lin_id.T @ red.lin_id
            self.lee = red.lin_exp.T @ red.lin_exp
            self.lie = red.lin_id.T @ red.lin_exp
            self.yi = y @ red.lin_id
            self.ye = y @ red.lin_exp

    def id_step(self, w_exp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b = len(w_exp)
        if self.core:
            d_id = self.d[0]
            w2 = (w_exp[:, :, None] * w_exp[:, None, :]).reshape(b, -1)
            return (w2 @ self.g_id.T).reshape(b, d_id, d_id), np.einsum("bie,be->bi", self.yc, w_exp)
        return np.broadcast_to(self.lii, (b,) + self.lii.shape), self.yi - w_exp @ self.lie.T

    def exp_step(self, w_id: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A^T A, A^T (y - c) and ||y - c||^2 for the expression code."""
        b = len(w_id)
        if self.core:
            d_exp = self.d[1]
            w2 = (w_id[:, :, None] * w_id[:, None, :]).reshape(b, -1)
            return (w2 @ self.g_exp.T).reshape(b, d_exp, d_exp), np.einsum("bie,bi->be", self.yc, w_id), self.y2
        rr = self.y2 - 2 * (w_id * self.yi).sum(1) + np.einsum("bi,ij,bj->b", w_id, self.lii, w_id)
        return np.broadcast_to(self.lee, (b,) + self.lee.shape), self.ye - w_id @ self.lie, rr


def _solve(ata: np.ndarray, atb: np.ndarray, prior: Prior, lam: float, groups: np.ndarray | None,
           n_groups: int) -> np.ndarray:
    """min_w ||A w - rhs||^2 + lam ||(w - mu)/sd||^2 per sample or per group, from A^T A, A^T rhs."""
    if groups is not None:
        g_ata = np.zeros((n_groups,) + ata.shape[1:])
        g_atb = np.zeros((n_groups, atb.shape[1]))
        np.add.at(g_ata, groups, ata)
        np.add.at(g_atb, groups, atb)
        ata, atb = g_ata, g_atb            # one prior term per group (one identity code)
    p = 1.0 / prior.std ** 2
    d = ata.shape[1]
    ata = ata + lam * np.diag(p)[None]
    atb = atb + lam * (p * prior.mean)[None]
    # tiny ridge for rank-deficient designs (e.g. a zero code on the other side)
    ata = ata + 1e-12 * np.trace(ata, axis1=1, axis2=2)[:, None, None] / d * np.eye(d)[None]
    w = np.linalg.solve(ata, atb[..., None])[..., 0]
    return w[groups] if groups is not None else w


def _start(prior: Prior, given: np.ndarray | None, b: int) -> np.ndarray:
    if given is not None:
        w = np.asarray(given, np.float64)
        return np.broadcast_to(w, (b, w.shape[-1])).copy()
    m = prior.mean.copy()
    if np.linalg.norm(m) < 1e-8 * max(np.linalg.norm(prior.std), 1e-30):
        m = prior.std.copy()     # an all-zero start would make the other half-step singular
    return np.repeat(m[None], b, axis=0)


def codes_prior_or_default(prior: Prior | None, d: int) -> Prior:
    return prior if prior is not None else Prior(mean=np.zeros(d), std=np.ones(d))


def fit_alternating(model: FittableModel, vertices: np.ndarray, *, vertex_count: int | None = None,
                    reg_weight: float = 0.0, n_iter: int = 20, tol: float = 1e-7,
                    init_w_id: np.ndarray | None = None, init_w_exp: np.ndarray | None = None,
                    identity_groups: np.ndarray | None = None, reduced: Reduced | None = None,
                    init: str = "best") -> FitResult:
    """Alternating LS fit (see module docstring). ``vertices`` (B, n, 3) mm; returns codes.

    ``identity_groups`` (B,) ints: samples with the same value share one identity code.
    Start (when ``init_w_id`` / ``init_w_exp`` are not given): ``init="mean"`` starts from
    the prior means (the thesis' "average initialisation"); ``"kronecker"`` solves the
    linear least-squares problem in the Kronecker product z = w_id (x) w_exp (min-norm) and
    takes its best rank-1 factorisation; ``"best"`` runs both and keeps, per sample (per
    identity group), the lower final objective. ALS can stall in poor stationary points from
    the mean start, the Kronecker start avoids most of them."""
    v = model.vertex_count if vertex_count is None else int(vertex_count)
    red = reduced if reduced is not None else model.reduced(v)
    x = np.asarray(vertices, np.float64)[:, :v].reshape(len(vertices), -1) - red.mean[None]
    y = x @ red.q                                                    # (B, k)
    const = (x * x).sum(axis=1) - (y * y).sum(axis=1)                # residual outside span(Q)
    b = len(x)
    groups = None
    n_groups = 0
    if identity_groups is not None:
        _, groups = np.unique(np.asarray(identity_groups), return_inverse=True)
        groups = groups.ravel()
        n_groups = int(groups.max()) + 1
    if red.core is None and groups is None:
        return _fit_linear_joint(model, red, y, const, v, reg_weight)
    if init_w_id is not None or init_w_exp is not None or red.core is None or init == "mean":
        return _als(model, red, y, const, v, reg_weight, n_iter, tol, _start(model.prior_id, init_w_id, b),
                    _start(model.prior_exp, init_w_exp, b), groups, n_groups)
    if init not in ("kronecker", "best"):
        raise ValueError(f"init must be 'mean', 'kronecker' or 'best', not {init!r}")
    k_id, k_exp = _kronecker_start(model, red, y, groups, n_groups)
    res = _als(model, red, y, const, v, reg_weight, n_iter, tol, k_id, k_exp, groups, n_groups)
    if init == "kronecker":
        return res
    alt = _als(model, red, y, const, v, reg_weight, n_iter, tol, _start(model.prior_id, None, b),
               _start(model.prior_exp, None, b), groups, n_groups)
    o_res, o_alt = res.objective, alt.objective
    if groups is not None:   # choose per identity group (codes are shared inside a group)
        o_res = np.bincount(groups, o_res, n_groups)[groups]
        o_alt = np.bincount(groups, o_alt, n_groups)[groups]
    pick = o_alt < o_res
    return FitResult(w_id=np.where(pick[:, None], alt.w_id, res.w_id), w_exp=np.where(pick[:, None], alt.w_exp, res.w_exp),
                     objective=np.where(pick, alt.objective, res.objective),
                     iterations=max(res.iterations, alt.iterations))


def _kronecker_start(model: FittableModel, red: Reduced, y: np.ndarray, groups, n_groups) -> tuple[np.ndarray, np.ndarray]:
    k, d_id, d_exp = red.core.shape
    cm = red.core.reshape(k, d_id * d_exp)
    z = np.linalg.lstsq(cm, y.T, rcond=None)[0].T.reshape(-1, d_id, d_exp)     # (B, d_id, d_exp)
    if groups is not None:
        # shared identity: the stacked [Z_1 ... Z_m] (d_id x m d_exp) is rank-1 on the left
        w_id_g = np.empty((n_groups, d_id))
        for g in range(n_groups):
            zz = z[groups == g].transpose(1, 0, 2).reshape(d_id, -1)
            u, s, _ = np.linalg.svd(zz, full_matrices=False)
            w_id_g[g] = u[:, 0] * np.sqrt(s[0])
        w_id = w_id_g[groups]
    else:
        u, s, _ = np.linalg.svd(z, full_matrices=False)
        w_id = u[:, :, 0] * np.sqrt(s[:, :1])
    # orient the identity code towards the prior mean (sign is otherwise arbitrary)
    flip = np.sign((w_id * (model.prior_id.mean + 1e-12)).sum(1, keepdims=True))
    w_id = w_id * np.where(flip == 0, 1.0, flip)
    # balance the scale between the factors in prior units
    w_exp = np.einsum("bie,bi->be", z, w_id) / np.maximum((w_id * w_id).sum(1, keepdims=True), 1e-30)
    t = np.sqrt(np.linalg.norm(w_exp / model.prior_exp.std, axis=1) /
                np.maximum(np.linalg.norm(w_id / model.prior_id.std, axis=1), 1e-30))
    t = np.where(np.isfinite(t) & (t > 0), t, 1.0)
    if groups is not None:   # one scale per group keeps the identity code shared
        t = (np.bincount(groups, t, n_groups) / np.bincount(groups, minlength=n_groups))[groups]
    return w_id * t[:, None], w_exp / t[:, None]


def _als(model, red, y, const, v, reg_weight, n_iter, tol, w_id, w_exp, groups, n_groups) -> FitResult:
    b = len(y)
    lam = float(reg_weight) * v
    ne = _Normal(red, y)
    prev = np.inf
    it = 0
    obj = np.full(b, np.inf)
    for it in range(1, n_iter + 1):
        ata, atb = ne.id_step(w_exp)
        w_id = _solve(ata, atb, model.prior_id, lam, groups, n_groups)
        ata, atb, rr = ne.exp_step(w_id)
        w_exp = _solve(ata, atb, model.prior_exp, lam, None, 0)
        resid = np.einsum("bi,bij,bj->b", w_exp, ata, w_exp) - 2 * (w_exp * atb).sum(1) + rr
        data = (np.maximum(resid, 0.0) + const) / v
        reg = (((w_id - model.prior_id.mean) / model.prior_id.std) ** 2).sum(1) + \
              (((w_exp - model.prior_exp.mean) / model.prior_exp.std) ** 2).sum(1)
        obj = data + reg_weight * reg
        tot = float(obj.sum())
        if np.isfinite(prev) and abs(prev - tot) <= tol * abs(prev) + 1e-12 * b:
            break
        prev = tot
    return FitResult(w_id=w_id, w_exp=w_exp, objective=obj, iterations=it)


def _fit_linear_joint(model: FittableModel, red: Reduced, y: np.ndarray, const: np.ndarray, v: int,
                      reg_weight: float) -> FitResult:
    """Additive model without shared identities: one joint least-squares solve (exact)."""
    a = np.concatenate([red.lin_id, red.lin_exp], axis=1)               # (k, d)
    prior = Prior(mean=np.r_[model.prior_id.mean, model.prior_exp.mean],
                  std=np.r_[model.prior_id.std, model.prior_exp.std])
    p = 1.0 / prior.std ** 2
    lam = float(reg_weight) * v
    ata = a.T @ a + lam * np.diag(p)
    ata = ata + 1e-12 * np.trace(ata) / len(ata) * np.eye(len(ata))
    w = np.linalg.solve(ata, (y @ a + lam * p * prior.mean).T).T      # (B, d)
    d_id = red.lin_id.shape[1]
    r = w @ a.T - y
    data = ((r * r).sum(axis=1) + const) / v
    obj = data + reg_weight * (((w - prior.mean) / prior.std) ** 2).sum(axis=1)
    return FitResult(w_id=w[:, :d_id], w_exp=w[:, d_id:], objective=obj, iterations=1)
