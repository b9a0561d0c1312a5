"""Decoupling of identity and expression (thesis 3.4.3), by expression transfer.

Protocol: fit identity and expression codes to the test meshes with the Tikhonov prior and
one shared identity code per test identity; transfer the expressions of each test identity
to every other one by replacing the expression code; judge the transferred faces.

* ``fit_shared_identity``: the regularised fit (one identity code per identity).
* ``transfer_expressions``: decode every (identity code, expression code) pair.
* ``ground_truth_transfer_error``: this corpus is synthetic, so the transferred face can be
  compared with the *true* face of the target identity performing that expression (which
  exists in the corpus for the tensor expressions): median per-vertex error (mm) over the
  evaluation region. A classifier-free decoupling metric; 0 = perfect.
* ``expression_transfer_accuracy``: the thesis' figure. The external expression classifier
  trained on renders is supplied by the caller (the MAE side owns it): any callable
  ``classify(vertices (B, n, 3) float32 mm) -> labels (B,) int`` in the same label space as
  ``expression``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..baselines.fitting import FitResult
from .generalization import per_vertex_error

__all__ = ["fit_shared_identity", "transfer_expressions", "TransferResult", "ground_truth_transfer_error",
           "expression_transfer_accuracy"]


def fit_shared_identity(model, *, vertices: np.ndarray, identity: np.ndarray, eval_vertex_count: int,
                        reg_weight: float = 1e-3, n_iter: int = 30, init_w_id=None, init_w_exp=None) -> FitResult:
    return model.fit(np.asarray(vertices), vertex_count=eval_vertex_count, reg_weight=reg_weight, n_iter=n_iter,
                     init_w_id=init_w_id, init_w_exp=init_w_exp, identity_groups=np.asarray(identity))


def transfer_expressions(model, *, w_id: np.ndarray, w_exp: np.ndarray, vertex_count: int | None = None) -> np.ndarray:
    """(A, E, V, 3): identity code a (A, d_id) with expression code e (E, d_exp)."""
    a, e = len(w_id), len(w_exp)
    wi = np.repeat(np.asarray(w_id), e, axis=0)
    we = np.tile(np.asarray(w_exp), (a, 1))
    out = model.decode(wi, we, vertex_count=vertex_count)
    return out.reshape(a, e, *out.shape[1:])


@dataclass(frozen=True, kw_only=True)
class TransferResult:
    median_mm: float                 # median per-vertex error of transferred vs true faces
    mean_mm: float
    self_median_mm: float            # same, for the fitted (untransferred) faces: the floor
    per_expression_median_mm: dict   # expression label -> median
    pairs: int


def ground_truth_transfer_error(model, *, vertices: np.ndarray, identity: np.ndarray, expression: np.ndarray,
                                eval_vertex_count: int, reg_weight: float = 1e-3, n_iter: int = 30,
                                max_pairs: int | None = 4000, seed: int = 0) -> TransferResult:
    """See module docstring. ``vertices`` (N, n, 3) of test identities with labelled
    ``expression`` (N,) (>= 0) and ``identity`` (N,)."""
    vertices = np.asarray(vertices)
    identity = np.asarray(identity)
    expression = np.asarray(expression)
    fit = fit_shared_identity(model, vertices=vertices, identity=identity, eval_vertex_count=eval_vertex_count,
                              reg_weight=reg_weight, n_iter=n_iter)
    rec = model.decode(fit.w_id, fit.w_exp, vertex_count=eval_vertex_count)
    self_err = per_vertex_error(rec, vertices, vertex_count=eval_vertex_count)
    ids = np.unique(identity)
    id_code = {int(i): fit.w_id[np.nonzero(identity == i)[0][0]] for i in ids}
    lookup = {(int(i), int(e)): k for k, (i, e) in enumerate(zip(identity, expression))}
    pairs = [(src, int(identity[tgt_k]), k_src) for k_src, src in enumerate(identity)
             for tgt_k in [lookup.get((int(b), int(expression[k_src]))) for b in ids if b != src]
             if tgt_k is not None]
    rng = np.random.default_rng(seed)
    if max_pairs is not None and len(pairs) > max_pairs:
        pairs = [pairs[i] for i in np.sort(rng.choice(len(pairs), size=max_pairs, replace=False))]
    errs = []
    per_exp: dict[int, list] = {}
    for s in range(0, len(pairs), 256):
        chunk = pairs[s: s + 256]
        wi = np.stack([id_code[t] for _, t, _ in chunk])
        we = np.stack([fit.w_exp[k] for _, _, k in chunk])
        truth = np.stack([vertices[lookup[(t, int(expression[k]))]] for _, t, k in chunk])
        out = model.decode(wi, we, vertex_count=eval_vertex_count)
        e = per_vertex_error(out, truth, vertex_count=eval_vertex_count)
        errs.append(e)
        for (_, _, k), row in zip(chunk, e):
            per_exp.setdefault(int(expression[k]), []).append(row)
    allv = np.concatenate(errs) if errs else np.zeros((0, eval_vertex_count))
    return TransferResult(median_mm=float(np.median(allv)) if allv.size else float("nan"),
                          mean_mm=float(allv.mean()) if allv.size else float("nan"),
                          self_median_mm=float(np.median(self_err)),
                          per_expression_median_mm={k: float(np.median(np.stack(v))) for k, v in sorted(per_exp.items())},
                          pairs=len(pairs))


def expression_transfer_accuracy(model, *, vertices: np.ndarray, identity: np.ndarray, expression: np.ndarray,
                                 classify: Callable[[np.ndarray], np.ndarray], eval_vertex_count: int,
                                 reg_weight: float = 1e-3, n_iter: int = 30) -> float:
    """Thesis protocol: fraction of transferred expressions the external classifier
    recognises as the source expression. Transfers every labelled expression of every test
    identity onto every other test identity (full vertex set decoded for the classifier)."""
    vertices = np.asarray(vertices)
    identity = np.asarray(identity)
    expression = np.asarray(expression)
    fit = fit_shared_identity(model, vertices=vertices, identity=identity, eval_vertex_count=eval_vertex_count,
                              reg_weight=reg_weight, n_iter=n_iter)
    ids = np.unique(identity)
    id_code = np.stack([fit.w_id[np.nonzero(identity == i)[0][0]] for i in ids])
    correct = 0
    total = 0
    for k in range(len(vertices)):
        targets = id_code[ids != identity[k]]
        if len(targets) == 0:
            continue
        out = model.decode(targets, np.repeat(fit.w_exp[k][None], len(targets), axis=0)).astype(np.float32)
        pred = np.asarray(classify(out))
        correct += int((pred == expression[k]).sum())
        total += len(targets)
    return correct / max(total, 1)
