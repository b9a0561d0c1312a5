"""Decoupling by ground truth: spread of the ICT weights behind a shared code.

Objective: the corpus is synthetic, so every face has known generating weights (100 ICT
identity weights ~ N(0, I), 53 ICT/ARKit unit weights in [0, 1]). A linear read-out of those
weights from a face lets us ask, without any learned judge: when the expression code is
held fixed and the identity varies, do the faces keep the same ICT expression weights?
(and vice versa for identity).

Read-out (:class:`IctReadout`): the ICT linear model *as it appears in the corpus frame*,
x ~ mu + A w_id + B w_exp, estimated by least squares regression of the training faces
(7000, evaluation region) on their ground-truth weights (w_id 100, w_exp 53). This is the
ICT model (generic identity modes, generic ``arkit_units``) rotated into the GPA frame plus
the average effect of the identity-dependent deformation transfer; using the regression
instead of rotating the raw ICT modes needs no access to the ICT files and absorbs the
alignment. A face's weights are then its least-squares coordinates in [A B] (jointly, so
identity and expression cannot explain each other away).

Metric: a grid of n_id identity codes x n_exp expression codes (other factors resampled per
cell) is decoded and read out, giving W[i, j]. Expression spread = mean over units u and
expression codes j of std_i W_exp[i, j, u] (the same expression code on different
identities); identity spread = mean over identity weights k and identity codes i of
std_j W_id[i, j, k]. Both also as a ratio to the global std of the read-out over the whole
grid (1 = the shared code carries no information about that factor, 0 = perfect).
Floor: the same statistics on the corpus' complete training tensor (100 identities x 25
expressions, ground-truth spread exactly 0), i.e. what the read-out itself adds.

Shapes/units: ICT weights (identity: prior-std units of the ICT model; expression: blend
weights, 0..1); lower is better.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .face_models import FaceModel, decode_numpy

__all__ = ["GroundTruthConfig", "IctReadout", "fit_readout", "grid_spread", "model_ground_truth_decoupling",
           "data_ground_truth_decoupling"]


@dataclass(frozen=True, kw_only=True)
class GroundTruthConfig:
    n_identity: int = 40
    n_expression: int = 25
    seed: int = 0


@dataclass(frozen=True, kw_only=True)
class IctReadout:
    mu: np.ndarray        # (3V,)
    solve: np.ndarray     # (3V, d_id + d_exp): x - mu -> weights (pseudo-inverse, transposed)
    modes: np.ndarray     # (d_id + d_exp, 3V): weights -> x - mu ([A B] transposed)
    d_id: int
    region: int

    def __call__(self, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(faces[:, :self.region], np.float64).reshape(len(faces), -1) - self.mu
        w = x @ self.solve
        return w[:, :self.d_id], w[:, self.d_id:]


def fit_readout(vertices: np.ndarray, indices: np.ndarray, *, identity_weights: np.ndarray,
                expression_weights: np.ndarray, region: int, batch: int = 512) -> IctReadout:
    """Least-squares ICT linear model in the corpus frame from faces ``vertices[indices]``
    with their ground-truth weights (rows aligned with ``indices``)."""
    d = np.concatenate([np.ones((len(indices), 1)), identity_weights, expression_weights], axis=1)
    dtx = np.zeros((d.shape[1], 3 * region))
    for s in range(0, len(indices), batch):
        x = np.asarray(vertices[indices[s:s + batch]])[:, :region].reshape(-1, 3 * region).astype(np.float64)
        dtx += d[s:s + batch].T @ x
    coef = np.linalg.solve(d.T @ d, dtx)        # (1 + 153, 3V)
    mu, m = coef[0], coef[1:]
    solve = np.linalg.pinv(m)                   # (3V, 153): least squares in the model's span
    return IctReadout(mu=mu, solve=solve, modes=m, d_id=identity_weights.shape[1], region=region)


def grid_spread(w_id: np.ndarray, w_exp: np.ndarray) -> dict:
    """w_id (I, J, 100), w_exp (I, J, 53) read-outs of a grid (identity i, expression j)."""
    exp_spread = w_exp.std(axis=0).mean()                  # across identities, same expression code
    id_spread = w_id.std(axis=1).mean()                    # across expressions, same identity code
    exp_global = w_exp.reshape(-1, w_exp.shape[-1]).std(axis=0).mean()
    id_global = w_id.reshape(-1, w_id.shape[-1]).std(axis=0).mean()
    return {"expression_spread": float(exp_spread), "identity_spread": float(id_spread),
            "expression_global_std": float(exp_global), "identity_global_std": float(id_global),
            "expression_ratio": float(exp_spread / max(exp_global, 1e-12)),
            "identity_ratio": float(id_spread / max(id_global, 1e-12)), "grid": [int(w_id.shape[0]), int(w_id.shape[1])]}


def model_ground_truth_decoupling(model: FaceModel, readout: IctReadout, *, config: GroundTruthConfig) -> dict:
    g = torch.Generator().manual_seed(config.seed)
    ni, ne = config.n_identity, config.n_expression
    ids = model.sample_codes(ni, generator=g)
    exps = model.sample_codes(ne, generator=g)
    cells = model.sample_codes(ni * ne, generator=g)           # nuisance factors fresh per cell
    for k in model.identity_factors:
        cells[k] = ids[k].repeat_interleave(ne, dim=0)
    for k in model.expression_factors:
        cells[k] = exps[k].repeat(ni, 1)
    wi, we = readout(decode_numpy(model, cells, vertex_count=readout.region))
    return grid_spread(wi.reshape(ni, ne, -1), we.reshape(ni, ne, -1))


def data_ground_truth_decoupling(vertices: np.ndarray, *, tensor_shape: tuple[int, int], readout: IctReadout) -> dict:
    """The floor: the corpus' complete tensor (first I * E rows, identity-major)."""
    ni, ne = tensor_shape
    wi, we = [], []
    for s in range(0, ni * ne, 500):
        a, b = readout(np.asarray(vertices[s:min(s + 500, ni * ne)]))
        wi.append(a); we.append(b)
    return grid_spread(np.concatenate(wi).reshape(ni, ne, -1), np.concatenate(we).reshape(ni, ne, -1))
