"""The models of the MAE evaluation table (``mae.evaluate``) behind one interface.

Every model decodes (w_id, w_exp) -> vertices (B, n, 3) mm (``decode``; ``decode_region``: the
evaluation region only) and fits codes to registered meshes x_flat (B, 3n) (``fit``):
  * ``MultilinearEval``: x = mean + U (C x2 w_id x3 w_exp) (MAE decoder, HOSVD, HOOI), fitted by
    alternating least squares (``fitting.MultilinearFitter``);
  * ``LinearEval``: x = mean + A w_id + B w_exp (additive 3DMM), fitted by joint least squares.
Both support a Tikhonov prior (thesis eq. 3.11) and a shared identity code per group.

Overlap, kept on purpose: ``baselines.MultilinearModel`` / ``LinearModel`` (fitted by
``baselines.fitting.fit_alternating``, the baselines report) and
``evaluation.face_models.FaceModel`` (torch, the GAN evaluation) describe the same two model
families. The three fitters solve the same least-squares problems with different starts,
ridge terms and objective scaling, so their codes agree only to rounding: moving this table or
the shipped presets (``export``, which fit with ``MultilinearFitter``) to another fitter would
change the published numbers and the bundle's preset codes. The metrics themselves are shared
(``evaluation.specificity``, ``evaluation.priors``).
"""

from __future__ import annotations

import numpy as np
import torch

from .fitting import MultilinearFitter


class MultilinearEval:
    kind = "multilinear"

    def __init__(self, name: str, mean: np.ndarray, basis: np.ndarray, core: np.ndarray, *, region_vertices: int,
                 constant_terms: bool = False):
        self.name = name
        self.mean = np.asarray(mean, np.float64)
        self.basis = np.asarray(basis, np.float64)
        self.core = np.asarray(core, np.float64)
        self.constant_terms = bool(constant_terms)
        self.fitter = MultilinearFitter(self.mean, self.basis, self.core, region_vertices=region_vertices,
                                        constant_terms=constant_terms)
        self.d_id, self.d_exp = self.fitter.d_id, self.fitter.d_exp
        self.region = region_vertices

    def _aug(self, w) -> np.ndarray:
        w = np.asarray(w, np.float64)
        return np.concatenate([np.ones((len(w), 1)), w], 1) if self.constant_terms else w

    def decode(self, w_id, w_exp, *, vertex_count: int | None = None) -> np.ndarray:
        """(B, n, 3) mm, or the first ``vertex_count`` vertices only."""
        rows = slice(None) if vertex_count is None else slice(0, 3 * vertex_count)
        m = np.einsum("rie,ni,ne->nr", self.core, self._aug(w_id), self._aug(w_exp), optimize=True)
        return (self.mean[rows] + m @ self.basis[rows].T).reshape(len(m), -1, 3)

    def decode_region(self, w_id, w_exp) -> np.ndarray:
        return self.decode(w_id, w_exp, vertex_count=self.region)

    def fit(self, x_flat, *, w_id0, w_exp0, iters=10, reg=0.0, prior=None, shared_identity=None, starts_exp=None):
        """ALS from (w_id0, w_exp0), or, with ``starts_exp`` (K, d_exp), multi-start ALS."""
        if starts_exp is not None:
            a, b = self.fitter.fit_multistart(x_flat, starts_exp=starts_exp, iters=iters, reg=reg, prior=prior,
                                              shared_identity=shared_identity)
        else:
            a, b = self.fitter.fit(x_flat, w_id0=w_id0, w_exp0=w_exp0, iters=iters, reg=reg, prior=prior,
                                   shared_identity=shared_identity)
        return a.numpy(), b.numpy()


class LinearEval:
    kind = "linear"

    def __init__(self, name: str, mean: np.ndarray, a_id: np.ndarray, a_exp: np.ndarray, *, region_vertices: int):
        self.name = name
        self.mean = np.asarray(mean, np.float64)
        self.a_id = np.asarray(a_id, np.float64)
        self.a_exp = np.asarray(a_exp, np.float64)
        self.d_id, self.d_exp = self.a_id.shape[1], self.a_exp.shape[1]
        self.region = region_vertices

    def decode(self, w_id, w_exp, *, vertex_count: int | None = None) -> np.ndarray:
        """(B, n, 3) mm, or the first ``vertex_count`` vertices only."""
        rows = slice(None) if vertex_count is None else slice(0, 3 * vertex_count)
        x = (self.mean[rows] + np.asarray(w_id, np.float64) @ self.a_id[rows].T
             + np.asarray(w_exp, np.float64) @ self.a_exp[rows].T)
        return x.reshape(len(x), -1, 3)

    def decode_region(self, w_id, w_exp) -> np.ndarray:
        return self.decode(w_id, w_exp, vertex_count=self.region)

    def fit(self, x_flat, *, w_id0=None, w_exp0=None, iters=1, reg=0.0, prior=None, shared_identity=None):
        rows = np.arange(3 * self.region)
        a = torch.as_tensor(np.concatenate([self.a_id[rows], self.a_exp[rows]], 1))
        y = torch.as_tensor(np.asarray(x_flat, np.float64)[:, rows] - self.mean[rows])
        d = a.shape[1]
        ata = a.T @ a
        aty = y @ a  # (N, d)
        pm = torch.zeros(d, dtype=torch.float64)
        pw = torch.zeros(d, dtype=torch.float64)
        if prior is not None and reg > 0:
            mu = np.concatenate([prior["identity_mean"], prior["expression_mean"]])
            sd = np.concatenate([prior["identity_std"], prior["expression_std"]])
            pw = torch.as_tensor(reg / sd**2)
            pm = torch.as_tensor(mu)
        n = y.shape[0]
        if shared_identity is None:
            w = torch.linalg.solve(ata + torch.diag(pw) + 1e-9 * torch.eye(d, dtype=ata.dtype),
                                   (aty + pw * pm).T).T
            return w[:, : self.d_id].numpy(), w[:, self.d_id:].numpy()
        # shared identity per group: block system [sum_g A_id^T A_id, ...]
        groups = np.asarray(shared_identity)
        w_id = np.zeros((n, self.d_id))
        w_exp = np.zeros((n, self.d_exp))
        di = self.d_id
        for g in np.unique(groups):
            sel = np.nonzero(groups == g)[0]
            k = len(sel)
            size = di + k * self.d_exp
            m = torch.zeros(size, size, dtype=torch.float64)
            v = torch.zeros(size, dtype=torch.float64)
            m[:di, :di] = k * ata[:di, :di] + torch.diag(pw[:di])
            v[:di] = aty[sel, :di].sum(0) + pw[:di] * pm[:di]
            for j, s in enumerate(sel):
                o = di + j * self.d_exp
                m[:di, o:o + self.d_exp] = ata[:di, di:]
                m[o:o + self.d_exp, :di] = ata[di:, :di]
                m[o:o + self.d_exp, o:o + self.d_exp] = ata[di:, di:] + torch.diag(pw[di:])
                v[o:o + self.d_exp] = aty[s, di:] + pw[di:] * pm[di:]
            sol = torch.linalg.solve(m + 1e-9 * torch.eye(size, dtype=m.dtype), v)
            w_id[sel] = sol[:di].numpy()
            w_exp[sel] = sol[di:].reshape(k, self.d_exp).numpy()
        return w_id, w_exp
