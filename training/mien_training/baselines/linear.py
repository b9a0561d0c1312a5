"""Additive linear model (a 3DMM with expressions, Amberg et al. 2008 style):
x = mean_neutral + U_id w_id + U_exp w_exp.

Identity: PCA of the (centred) neutral faces of the training identities; expression: PCA
(uncentred, so w_exp = 0 is the neutral) of expression deltas x - neutral of the same
identity. Training codes are the PCA scores; priors are their sample mean and std.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fitting import FitResult, Prior, Reduced, fit_alternating
from .hosvd import leading_left_singular_vectors

__all__ = ["LinearModel", "LinearResult", "fit_linear", "fit_linear_from_tensor"]


@dataclass(frozen=True, kw_only=True)
class LinearModel:
    mean: np.ndarray        # (n, 3) mean neutral, mm
    id_basis: np.ndarray    # (3n, d_id) orthonormal columns
    exp_basis: np.ndarray   # (3n, d_exp) orthonormal columns
    prior_id: Prior
    prior_exp: Prior
    name: str = "linear"

    @property
    def vertex_count(self) -> int:
        return int(self.mean.shape[0])

    @property
    def d_id(self) -> int:
        return int(self.id_basis.shape[1])

    @property
    def d_exp(self) -> int:
        return int(self.exp_basis.shape[1])

    def decode(self, w_id: np.ndarray, w_exp: np.ndarray, *, vertex_count: int | None = None) -> np.ndarray:
        wi = np.atleast_2d(np.asarray(w_id, np.float64))
        we = np.atleast_2d(np.asarray(w_exp, np.float64))
        v = self.vertex_count if vertex_count is None else int(vertex_count)
        g = wi @ self.id_basis[: 3 * v].T + we @ self.exp_basis[: 3 * v].T
        return (self.mean[:v].reshape(1, -1) + g).reshape(-1, v, 3)

    def reduced(self, vertex_count: int) -> Reduced:
        rows = 3 * int(vertex_count)
        a = np.concatenate([self.id_basis[:rows], self.exp_basis[:rows]], axis=1)
        q, r = np.linalg.qr(a)
        return Reduced(q=q, mean=self.mean[:vertex_count].reshape(-1), core=None, lin_id=r[:, : self.d_id],
                       lin_exp=r[:, self.d_id:], vertex_count=int(vertex_count))

    def fit(self, vertices: np.ndarray, *, vertex_count: int | None = None, reg_weight: float = 0.0,
            n_iter: int = 50, init_w_id: np.ndarray | None = None, init_w_exp: np.ndarray | None = None,
            identity_groups: np.ndarray | None = None, init: str = "best") -> FitResult:
        """Joint least squares (exact, one solve); alternating when identities are shared."""
        return fit_alternating(self, vertices, vertex_count=vertex_count, reg_weight=reg_weight, n_iter=n_iter,
                               init_w_id=init_w_id, init_w_exp=init_w_exp, identity_groups=identity_groups, init=init)


@dataclass(frozen=True, kw_only=True)
class LinearResult:
    model: LinearModel
    w_id_train: np.ndarray     # (I, d_id) scores of the training neutrals
    w_exp_train: np.ndarray    # (M, d_exp) scores of the training deltas
    singular_values: dict


def fit_linear(*, neutrals: np.ndarray, deltas: np.ndarray, rank_id: int, rank_exp: int) -> LinearResult:
    """neutrals (I, n, 3), deltas (M, n, 3) mm."""
    i, n = neutrals.shape[:2]
    nn = np.asarray(neutrals, np.float64).reshape(i, -1)
    mean = nn.mean(axis=0)
    c = nn - mean
    if rank_id > i - 1:
        raise ValueError(f"identity rank {rank_id} > {i - 1} (centred neutrals)")
    u_id, s_id = leading_left_singular_vectors(c.T, rank_id)
    d = np.asarray(deltas, np.float64).reshape(len(deltas), -1)
    u_exp, s_exp = leading_left_singular_vectors(d.T, rank_exp)
    w_id = c @ u_id
    w_exp = d @ u_exp
    model = LinearModel(mean=mean.reshape(n, 3), id_basis=u_id, exp_basis=u_exp, prior_id=Prior.from_codes(w_id),
                        prior_exp=Prior.from_codes(w_exp))
    return LinearResult(model=model, w_id_train=w_id, w_exp_train=w_exp,
                        singular_values={"identity": s_id, "expression": s_exp})


def fit_linear_from_tensor(tensor: np.ndarray, *, rank_id: int, rank_exp: int, neutral_index: int = 0) -> LinearResult:
    """Linear model of a complete tensor (I, E, n, 3): neutrals = column ``neutral_index``,
    deltas = every other column minus its identity's neutral."""
    t = np.asarray(tensor, np.float64)
    neutrals = t[:, neutral_index]
    others = [k for k in range(t.shape[1]) if k != neutral_index]
    deltas = (t[:, others] - neutrals[:, None]).reshape(-1, *t.shape[2:])
    return fit_linear(neutrals=neutrals, deltas=deltas, rank_id=rank_id, rank_exp=rank_exp)
