"""Higher-order orthogonal iteration (De Lathauwer et al. 2000b) at the same ranks as HOSVD.

Starts from the HOSVD factors and alternately re-estimates each mode's factor as the leading
left singular vectors of the tensor projected onto the other two modes' current factors;
each step cannot increase the approximation error ``||X||^2 - ||C||^2``. Stops when the
relative change of ``||C||^2`` falls below ``tol`` or after ``max_iter`` sweeps.
"""

from __future__ import annotations

import numpy as np

from .hosvd import TuckerResult, _result, centred_tensor, fit_hosvd, leading_left_singular_vectors

__all__ = ["fit_hooi"]


def fit_hooi(tensor: np.ndarray, *, rank_id: int, rank_exp: int, rank_vertex: int, max_iter: int = 20,
             tol: float = 1e-7, init: TuckerResult | None = None) -> TuckerResult:
    i, e, n = tensor.shape[:3]
    start = init if init is not None else fit_hosvd(tensor, rank_id=rank_id, rank_exp=rank_exp, rank_vertex=rank_vertex)
    x, mean = centred_tensor(tensor)
    p = x.shape[2]
    u_id = start.w_id_train
    u_exp = start.w_exp_train
    u_v = start.model.basis
    prev = None
    it = 0
    for it in range(1, max_iter + 1):
        pv = (x.reshape(i * e, p) @ u_v).reshape(i, e, -1)                    # X x1 U_v^T: (I, E, r_v)
        a_id = np.einsum("iek,eb->ibk", pv, u_exp, optimize=True).reshape(i, -1)
        u_id, _ = leading_left_singular_vectors(a_id, rank_id)
        a_exp = np.einsum("iek,ia->eak", pv, u_id, optimize=True).reshape(e, -1)
        u_exp, _ = leading_left_singular_vectors(a_exp, rank_exp)
        y = np.einsum("iep,eb->ibp", x, u_exp, optimize=True)                  # (I, r_exp, 3n)
        y = np.einsum("ibp,ia->pab", y, u_id, optimize=True).reshape(p, -1)    # (3n, r_id r_exp)
        u_v, _ = leading_left_singular_vectors(y, rank_vertex)
        fit = float(np.square(u_v.T @ y).sum())                                # ||C||^2
        if prev is not None and abs(fit - prev) <= tol * max(prev, 1e-30):
            break
        prev = fit
    res = _result(x, mean, n, u_v, u_id, u_exp, start.singular_values, "hooi", iterations=it)
    return res
