"""Higher-order SVD (De Lathauwer et al. 2000a) of the complete identity x expression tensor,
with the vertex mode compressed too: x = mean + U_v (C x2 w_id x3 w_exp).

The tensor (I identities, E expressions, n vertices, 3) is centred by the mean face over
all I x E samples; each mode's factor matrix holds the leading left singular vectors of that
mode's unfolding (computed from the small Gram matrices: I x I, E x E and IE x IE), and the
core is the centred tensor multiplied by the transposed factors. The training codes are the
rows of the identity / expression factor matrices (orthonormal columns). At full ranks
(I, E, min(3n, IE)) the decomposition reconstructs the tensor exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fitting import Prior
from .multilinear import MultilinearModel

__all__ = ["TuckerResult", "fit_hosvd", "leading_left_singular_vectors", "tucker_core", "centred_tensor"]


@dataclass(frozen=True, kw_only=True)
class TuckerResult:
    model: MultilinearModel
    w_id_train: np.ndarray        # (I, d_id) identity code of each tensor row
    w_exp_train: np.ndarray       # (E, d_exp) expression code of each tensor column
    singular_values: dict         # per mode: all singular values of its unfolding
    relative_error: float         # ||X - X_hat||_F / ||X - mean||_F on the training tensor
    iterations: int = 0


def centred_tensor(tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(I, E, 3n) float64 centred data and the mean (3n,)."""
    i, e = tensor.shape[:2]
    x = np.asarray(tensor, dtype=np.float64).reshape(i, e, -1)
    mean = x.mean(axis=(0, 1))
    return x - mean, mean     # a new array: a float64 input is not modified


def leading_left_singular_vectors(a: np.ndarray, rank: int, *, orient: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Leading ``rank`` left singular vectors of a (p x q) matrix and all its singular values
    (descending), via the Gram matrix of the smaller side.

    For p > q the vectors a v / s are re-orthonormalised by QR (the Gram route loses accuracy
    for tiny singular values); QR fixes each column's sign arbitrarily, ``orient=True`` flips
    the columns back to the signs of a v / s (the MAE decoder's initialisation convention; the
    baselines and the GAN evaluation's linear model keep the QR signs)."""
    p, q = a.shape
    ev, vec = np.linalg.eigh(a @ a.T if p <= q else a.T @ a)
    order = np.argsort(ev)[::-1]
    s = np.sqrt(np.maximum(ev[order], 0.0))
    top = order[:rank]
    if p <= q:
        return vec[:, top], s
    u = (a @ vec[:, top]) / np.sqrt(np.maximum(ev[top], 1e-30))[None, :]
    qm, _ = np.linalg.qr(u)
    if orient:
        qm = qm * np.sign(np.sum(qm * u, axis=0, keepdims=True) + 1e-30)
    return qm, s


def tucker_core(x: np.ndarray, u_v: np.ndarray, u_id: np.ndarray, u_exp: np.ndarray) -> np.ndarray:
    """C = X x1 U_v^T x2 U_id^T x3 U_exp^T with X (I, E, 3n): (r_v, r_id, r_exp)."""
    core = np.einsum("abv,vr->rab", x, u_v, optimize=True)
    return np.einsum("rab,ai,be->rie", core, u_id, u_exp, optimize=True)


def _result(x: np.ndarray, mean: np.ndarray, n: int, u_v, u_id, u_exp, svals, name: str, iterations: int = 0) -> TuckerResult:
    core = tucker_core(x, u_v, u_id, u_exp)
    total = float((x * x).sum())
    fit = float((core * core).sum())
    rel = float(np.sqrt(max(total - fit, 0.0) / total)) if total > 0 else 0.0
    model = MultilinearModel(mean=mean.reshape(n, 3), core=core, basis=u_v, prior_id=Prior.from_codes(u_id),
                             prior_exp=Prior.from_codes(u_exp), name=name)
    return TuckerResult(model=model, w_id_train=u_id, w_exp_train=u_exp, singular_values=svals, relative_error=rel,
                        iterations=iterations)


def fit_hosvd(tensor: np.ndarray, *, rank_id: int, rank_exp: int, rank_vertex: int, orient: bool = False) -> TuckerResult:
    """HOSVD of ``tensor`` (I, E, n, 3) mm at the given ranks (see module docstring);
    ``orient``: sign convention of the vertex basis (``leading_left_singular_vectors``)."""
    i, e, n = tensor.shape[:3]
    if not (1 <= rank_id <= i and 1 <= rank_exp <= e and 1 <= rank_vertex <= min(3 * n, i * e)):
        raise ValueError(f"ranks ({rank_id}, {rank_exp}, {rank_vertex}) exceed the tensor ({i}, {e}, {3 * n})")
    x, mean = centred_tensor(tensor)
    u_id, s_id = leading_left_singular_vectors(x.reshape(i, -1), rank_id, orient=orient)
    u_exp, s_exp = leading_left_singular_vectors(x.transpose(1, 0, 2).reshape(e, -1), rank_exp, orient=orient)
    u_v, s_v = leading_left_singular_vectors(x.reshape(i * e, -1).T, rank_vertex, orient=orient)
    return _result(x, mean, n, u_v, u_id, u_exp, {"identity": s_id, "expression": s_exp, "vertex": s_v}, "hosvd")
