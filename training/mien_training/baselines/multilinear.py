"""A multilinear (Tucker-2 + vertex basis) face model: x = mean + U (C x2 w_id x3 w_exp).

``basis`` U (3n x r_v) with orthonormal columns compresses the vertex mode (as stored in the
bundle's ``multilinear.bin``: mean (3n), basis (3n, r_v), core (r_v, d_id, d_exp)); a model
without vertex compression (e.g. a learned MAE decoder M_(1) of thesis eq. 3.4) is
``MultilinearModel(mean=..., basis=None, core=M)`` with M (3n, d_id, d_exp). Coordinates are
xyz-interleaved per vertex (row 3 v + c), mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .fitting import FitResult, Prior, Reduced, fit_alternating

__all__ = ["MultilinearModel"]


@dataclass(frozen=True, kw_only=True)
class MultilinearModel:
    mean: np.ndarray                 # (n, 3) float64 mm
    core: np.ndarray                 # (r_v, d_id, d_exp), or (3n, d_id, d_exp) when basis is None
    basis: np.ndarray | None         # (3n, r_v) orthonormal columns, or None
    prior_id: Prior
    prior_exp: Prior
    name: str = "multilinear"
    _reduced_cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def vertex_count(self) -> int:
        return int(self.mean.shape[0])

    @property
    def d_id(self) -> int:
        return int(self.core.shape[1])

    @property
    def d_exp(self) -> int:
        return int(self.core.shape[2])

    def full_core(self) -> np.ndarray:
        """M (3n, d_id, d_exp) = U x1 C."""
        if self.basis is None:
            return self.core
        return np.tensordot(self.basis, self.core, axes=(1, 0))

    def decode(self, w_id: np.ndarray, w_exp: np.ndarray, *, vertex_count: int | None = None) -> np.ndarray:
        """(B, n, 3) mm from codes (B, d_id), (B, d_exp) (or single codes (d,)).
        ``vertex_count`` decodes only the first vertices (e.g. the evaluation region)."""
        wi = np.atleast_2d(np.asarray(w_id, np.float64))
        we = np.atleast_2d(np.asarray(w_exp, np.float64))
        b = max(len(wi), len(we))
        wi = np.broadcast_to(wi, (b, wi.shape[1]))
        we = np.broadcast_to(we, (b, we.shape[1]))
        v = self.vertex_count if vertex_count is None else int(vertex_count)
        if self.basis is None:
            core = self.core[: 3 * v]
            g = np.einsum("pie,bi,be->bp", core, wi, we, optimize=True)
        else:
            g = np.einsum("kie,bi,be->bk", self.core, wi, we, optimize=True) @ self.basis[: 3 * v].T
        return (self.mean[:v].reshape(1, -1) + g).reshape(b, v, 3)

    def reduced(self, vertex_count: int) -> Reduced:
        key = int(vertex_count)
        if key in self._reduced_cache:
            return self._reduced_cache[key]
        rows = 3 * key
        if self.basis is None:
            m = self.core[:rows].reshape(rows, -1)
            q, r = np.linalg.qr(m)
            core = r.reshape(-1, self.d_id, self.d_exp)
        else:
            q, r = np.linalg.qr(self.basis[:rows])
            core = np.tensordot(r, self.core, axes=(1, 0))
        cm = core.reshape(core.shape[0], -1)
        gram = (cm.T @ cm).reshape(self.d_id, self.d_exp, self.d_id, self.d_exp)
        red = Reduced(q=q, mean=self.mean[:key].reshape(-1), core=core, lin_id=None, lin_exp=None, vertex_count=key,
                      gram=gram)
        self._reduced_cache[key] = red
        return red

    def fit(self, vertices: np.ndarray, *, vertex_count: int | None = None, reg_weight: float = 0.0,
            n_iter: int = 20, init_w_id: np.ndarray | None = None, init_w_exp: np.ndarray | None = None,
            identity_groups: np.ndarray | None = None, init: str = "best") -> FitResult:
        """Codes of meshes (B, n, 3) by alternating least squares (``fitting.fit_alternating``)."""
        return fit_alternating(self, vertices, vertex_count=vertex_count, reg_weight=reg_weight, n_iter=n_iter,
                               init_w_id=init_w_id, init_w_exp=init_w_exp, identity_groups=identity_groups, init=init)
