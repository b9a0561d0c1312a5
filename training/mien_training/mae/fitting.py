"""Fitting codes of a (multi)linear model to registered meshes.

Multilinear model: x = mean + U (C x2 w_id x3 w_exp). Restricted to a vertex subset S,
with U_S = Q R (thin QR), ||x_S - mean_S - U_S m||^2 = ||Q^T (x_S - mean_S) - R m||^2 + const,
so alternating least squares (Vlasic et al. 2005: fix one factor, solve the other) runs in
the r-dimensional space with the effective core R C. With ``constant_terms`` the core is
(r, 1 + d_id, 1 + d_exp) over [1, w] in each mode (``multilinear_decoder``): each step is then
an affine least-squares problem (the constant column moves to the right-hand side). Optional Tikhonov prior (thesis eq.
3.11): sum_k ((w(k) - mean(k)) / std(k))^2 times ``reg`` for each factor. torch float64.

Used by the MAE evaluation table (``eval_models``) and the bundle's presets (``export``);
``baselines.fitting.fit_alternating`` solves the same problems for the baselines report with
other starts, ridge and objective scaling (see ``eval_models``), so the two are kept apart:
either move would change published numbers.
"""

from __future__ import annotations

import numpy as np
import torch


def region_rows(n_region_vertices: int | None, n_vertices: int) -> np.ndarray:
    nv = n_vertices if n_region_vertices is None else n_region_vertices
    return np.arange(3 * nv)


class MultilinearFitter:
    def __init__(self, mean: np.ndarray, basis: np.ndarray, core: np.ndarray, *, region_vertices: int | None = None,
                 dtype=torch.float64, constant_terms: bool = False) -> None:
        n3, r = basis.shape
        rows = region_rows(region_vertices, n3 // 3)
        u = torch.as_tensor(basis[rows], dtype=dtype)
        q, rr = torch.linalg.qr(u)
        self.q = q
        self.mean = torch.as_tensor(mean[rows], dtype=dtype)
        self.core = torch.einsum("rs,sie->rie", rr, torch.as_tensor(core, dtype=dtype))  # R C
        self.rows = rows
        self.dtype = dtype
        self.constant_terms = bool(constant_terms)
        c = 1 if constant_terms else 0
        self.d_id, self.d_exp = self.core.shape[1] - c, self.core.shape[2] - c

    def _aug(self, w: torch.Tensor) -> torch.Tensor:
        if not self.constant_terms:
            return w
        return torch.cat([torch.ones_like(w[:, :1]), w], dim=1)

    def _split(self, a: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, r, 1 + d) design -> ((N, r, d), y - constant column) with constant terms."""
        if not self.constant_terms:
            return a, y
        return a[:, :, 1:], y - a[:, :, 0]
        # residual of the target outside span(U_S) is constant; kept for error computation only

    def project(self, x_flat: torch.Tensor) -> torch.Tensor:
        """x_flat (N, 3n) full vertices -> (N, r) coordinates Q^T (x_S - mean_S)."""
        xs = torch.as_tensor(x_flat, dtype=self.dtype)[:, self.rows]
        return (xs - self.mean) @ self.q

    def fit(self, x_flat, *, w_id0: torch.Tensor, w_exp0: torch.Tensor, iters: int = 10, reg: float = 0.0,
            prior: dict | None = None, shared_identity: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """ALS. shared_identity: optional (N,) group ids; samples of a group share one w_id."""
        y = self.project(x_flat)  # (N, r)
        w_id = torch.as_tensor(w_id0, dtype=self.dtype).clone()
        w_exp = torch.as_tensor(w_exp0, dtype=self.dtype).clone()
        if prior is not None:
            mi = torch.as_tensor(prior["identity_mean"], dtype=self.dtype)
            si = torch.as_tensor(prior["identity_std"], dtype=self.dtype)
            me = torch.as_tensor(prior["expression_mean"], dtype=self.dtype)
            se = torch.as_tensor(prior["expression_std"], dtype=self.dtype)
        for _ in range(iters):
            # identity step: y ~ A_id w_id, A_id = C x3 w_exp : (N, r, d_id)
            a, ya = self._split(torch.einsum("rie,ne->nri", self.core, self._aug(w_exp)), y)
            if shared_identity is None:
                w_id = _solve(a, ya, reg, None if prior is None else (mi, si))
            else:
                w_id = _solve_shared(a, ya, reg, None if prior is None else (mi, si), shared_identity)
            b, yb = self._split(torch.einsum("rie,ni->nre", self.core, self._aug(w_id)), y)
            w_exp = _solve(b, yb, reg, None if prior is None else (me, se))
        return w_id, w_exp

    def additive_start(self, x_flat, *, reg: float = 0.0, prior: dict | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Codes of the additive model a constant-term core contains (its C[:, 1:, 0] and
        C[:, 0, 1:] slices, interactions dropped), by one joint least-squares solve: a start
        from which ALS can only lower the error, so the fit is never worse than that model's."""
        if not self.constant_terms:
            raise ValueError("additive_start needs a model with constant terms")
        y = self.project(x_flat) - self.core[:, 0, 0]
        a = torch.cat([self.core[:, 1:, 0], self.core[:, 0, 1:]], dim=1)          # (r, d_id + d_exp)
        ata = a.T @ a
        aty = y @ a
        d = a.shape[1]
        if prior is not None and reg > 0:
            mu = torch.as_tensor(np.concatenate([prior["identity_mean"], prior["expression_mean"]]), dtype=self.dtype)
            sd = torch.as_tensor(np.concatenate([prior["identity_std"], prior["expression_std"]]), dtype=self.dtype)
            p = reg / sd**2
            ata, aty = ata + torch.diag(p), aty + p * mu
        w = torch.linalg.solve(ata + 1e-9 * torch.eye(d, dtype=self.dtype), aty.T).T
        return w[:, : self.d_id], w[:, self.d_id:]

    def fit_multistart(self, x_flat, *, starts_exp: np.ndarray, w_id0=None, probe_iters: int = 3, iters: int = 20,
                       reg: float = 0.0, prior: dict | None = None, shared_identity=None):
        """ALS from several expression starts (K, d_exp): each sample keeps the start with the
        lowest residual after ``probe_iters`` iterations, then continues for ``iters``.
        (ALS for a bilinear model is slow to leave a poor start; this avoids that swamp.)"""
        n = len(x_flat)
        d_id = self.d_id
        best = None
        for k in range(len(starts_exp)):
            a, b = self.fit(x_flat, w_id0=np.zeros((n, d_id)) if w_id0 is None else w_id0,
                            w_exp0=np.tile(starts_exp[k], (n, 1)), iters=probe_iters, reg=reg, prior=prior,
                            shared_identity=shared_identity)
            e = self.residual_error(x_flat, a, b).pow(2).mean(1)
            if shared_identity is not None:  # pick per group
                g = np.asarray(shared_identity)
                eg = torch.zeros_like(e)
                for u in np.unique(g):
                    sel = torch.as_tensor(np.nonzero(g == u)[0])
                    eg[sel] = e[sel].mean()
                e = eg
            if best is None:
                best = [e, a, b]
            else:
                m = e < best[0]
                best[0] = torch.where(m, e, best[0])
                best[1] = torch.where(m[:, None], a, best[1])
                best[2] = torch.where(m[:, None], b, best[2])
        return self.fit(x_flat, w_id0=best[1], w_exp0=best[2], iters=iters, reg=reg, prior=prior,
                        shared_identity=shared_identity)

    def residual_error(self, x_flat, w_id, w_exp) -> torch.Tensor:
        """Per-vertex Euclidean error (N, n_S) over the region, full space (mm)."""
        xs = torch.as_tensor(x_flat, dtype=self.dtype)[:, self.rows]
        m = torch.einsum("rie,ni,ne->nr", self.core, self._aug(torch.as_tensor(w_id, dtype=self.dtype)),
                         self._aug(torch.as_tensor(w_exp, dtype=self.dtype)))
        pred = self.mean + m @ self.q.T
        return torch.linalg.norm((pred - xs).reshape(xs.shape[0], -1, 3), dim=-1)


def _solve(a: torch.Tensor, y: torch.Tensor, reg: float, prior) -> torch.Tensor:
    ata = a.transpose(1, 2) @ a
    aty = (a.transpose(1, 2) @ y.unsqueeze(-1)).squeeze(-1)
    d = ata.shape[-1]
    if prior is not None and reg > 0:
        mu, sd = prior
        p = reg / sd**2
        ata = ata + torch.diag_embed(p.expand(a.shape[0], d))
        aty = aty + p * mu
    else:
        ata = ata + 1e-9 * torch.eye(d, dtype=a.dtype)
    return torch.linalg.solve(ata, aty)


def _solve_shared(a, y, reg, prior, groups) -> torch.Tensor:
    groups = np.asarray(groups)
    out = torch.zeros(a.shape[0], a.shape[2], dtype=a.dtype)
    ata = a.transpose(1, 2) @ a
    aty = (a.transpose(1, 2) @ y.unsqueeze(-1)).squeeze(-1)
    d = a.shape[2]
    for g in np.unique(groups):
        sel = torch.as_tensor(np.nonzero(groups == g)[0])
        m = ata[sel].sum(0)
        v = aty[sel].sum(0)
        if prior is not None and reg > 0:
            mu, sd = prior
            p = reg / sd**2
            m = m + torch.diag(p)
            v = v + p * mu
        else:
            m = m + 1e-9 * torch.eye(d, dtype=a.dtype)
        out[sel] = torch.linalg.solve(m, v)
    return out
