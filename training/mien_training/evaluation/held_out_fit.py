"""Fit to held-out plain-ICT faces: how well a model reaches expressions none of its presets name.

Objective (measurement only): for identities never trained on (the corpus' test split), faces
made the ICT way, ``neutral(a) + sum_j b_j D_j(a)`` with the identity's own transferred units
(``corpus.rigs``) and random sparse ARKit weights b (``corpus.expressions.random_mixture``,
3-6 active units at U(0.2, 1), a seed the corpus does not use: none of the corpus recipes), are
fitted by each model (identity and expression codes jointly, unregularised); the error is the
per-vertex Euclidean distance (mm) over the evaluation region, reported as the median (and
mean, 90th percentile) over all vertices of all faces.

Models are ``mae.eval_models`` objects: ``MultilinearEval`` with constant terms is fitted by 20
ALS iterations started from the codes of the additive model it contains
(``MultilinearFitter.additive_start``), ``LinearEval`` by one joint least-squares solve.
Shapes: faces (F, n, 3) float64 mm, corpus frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..corpus.expressions import random_mixture
from ..corpus.rigs import IdentityRigs

__all__ = ["HeldOutFaces", "HeldOutFit", "plain_ict_faces", "fit_held_out"]

SEED = 424242


@dataclass(frozen=True)
class HeldOutFaces:
    vertices: np.ndarray        # (F, n, 3) mm
    identity_row: np.ndarray    # (F,) row in the rigs
    weights: np.ndarray         # (F, 53) ARKit weights used


@dataclass(frozen=True)
class HeldOutFit:
    model: str
    median_mm: float
    mean_mm: float
    p90_mm: float
    faces: int


def plain_ict_faces(rigs: IdentityRigs, *, per_identity: int = 10, seed: int = SEED) -> HeldOutFaces:
    rng = np.random.default_rng(seed)
    rows, ws, xs = [], [], []
    for k in range(len(rigs.identity_ids)):
        w = np.stack([random_mixture(rigs.names, rng=rng, n_units=(3, 6), weight=(0.2, 1.0))
                      for _ in range(per_identity)])
        xs.append(rigs.faces(k, w))
        ws.append(w)
        rows += [k] * per_identity
    return HeldOutFaces(vertices=np.concatenate(xs), identity_row=np.asarray(rows), weights=np.concatenate(ws))


def fit_held_out(model, faces: HeldOutFaces, *, iters: int = 20) -> HeldOutFit:
    x = faces.vertices.reshape(len(faces.vertices), -1)
    n = len(x)
    if getattr(model, "constant_terms", None) is False:
        raise ValueError(f"{model.name}: a multilinear model without constant terms has no neutral start at zero")
    if getattr(model, "constant_terms", False):
        w_id0, w_exp0 = model.fitter.additive_start(x)
    else:
        w_id0, w_exp0 = np.zeros((n, model.d_id)), np.zeros((n, model.d_exp))
    a, b = model.fit(x, w_id0=w_id0, w_exp0=w_exp0, iters=iters)
    pred = model.decode_region(a, b)
    err = np.linalg.norm(pred - faces.vertices[:, : model.region], axis=-1).ravel()
    return HeldOutFit(model=model.name, median_mm=float(np.median(err)), mean_mm=float(err.mean()),
                      p90_mm=float(np.percentile(err, 90)), faces=n)
