"""Off-manifold content: the part of a generated face that no face of the corpus has (ours).

Objective: every corpus face is, to about 0.1 mm, a face of the ICT linear model as it appears
in the corpus frame, x ~ mu + A w_id + B w_exp (the read-out of
``evaluation.decoupling_ground_truth``; deformation transfer adds only that much outside it).
For a model's prior samples we report

* ``off_span_rms_mm``: rms over faces and region vertices of the residual r = x - P(x), P the
  orthogonal projection onto that affine span (mm; the corpus' own test faces give the floor);
* ``off_span_energy_fraction``: |r|^2 / |x - mu|^2 over all faces (0 = every face lies in the span);
* ``vertex_noise_rms_mm``: rms of r minus its 1-ring mean (uniform weights over the region's edges),
  i.e. the vertex-level roughness of the residual, which shaded renders show as speckle and the
  embedding judges of ``evaluation.embedding`` see, while a 64² geometry image barely samples it.

Lower is better for all three. Shapes/units: faces (n, n_v, 3) mm; only the evaluation region
(the first ``readout.region`` vertices) is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import torch

from .decoupling_ground_truth import IctReadout
from .face_models import FaceModel, decode_numpy

__all__ = ["OffManifoldConfig", "ring_mean_operator", "off_manifold_stats", "model_off_manifold"]


@dataclass(frozen=True, kw_only=True)
class OffManifoldConfig:
    n: int = 300
    seed: int = 0


def ring_mean_operator(triangles: np.ndarray, region: int) -> sp.csr_matrix:
    """(region, region) sparse operator: each vertex -> mean of its 1-ring neighbours, over the
    edges of the triangles that lie entirely in the region (isolated vertices map to 0)."""
    t = np.asarray(triangles, np.int64)
    t = t[(t < region).all(axis=1)]
    i = np.concatenate([t[:, 0], t[:, 1], t[:, 2], t[:, 1], t[:, 2], t[:, 0]])
    j = np.concatenate([t[:, 1], t[:, 2], t[:, 0], t[:, 0], t[:, 1], t[:, 2]])
    adj = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(region, region)).tocsr()
    adj.data[:] = 1.0
    deg = np.asarray(adj.sum(axis=1)).ravel()
    return sp.diags(1.0 / np.maximum(deg, 1.0)) @ adj


def off_manifold_stats(faces: np.ndarray, *, readout: IctReadout, ring_mean: sp.csr_matrix) -> dict:
    """The three statistics of the module docstring for ``faces`` (n, >= region, 3) mm."""
    v = readout.region
    x = np.asarray(faces[:, :v], np.float64).reshape(len(faces), -1) - readout.mu
    r = x - (x @ readout.solve) @ readout.modes
    r3 = r.reshape(len(faces), v, 3)
    hf = np.stack([r3[k] - ring_mean @ r3[k] for k in range(len(faces))])
    return {"off_span_rms_mm": float(np.sqrt((r3 ** 2).sum(-1).mean())),
            "off_span_energy_fraction": float((r ** 2).sum() / max((x ** 2).sum(), 1e-30)),
            "vertex_noise_rms_mm": float(np.sqrt((hf ** 2).sum(-1).mean())), "faces": int(len(faces))}


def model_off_manifold(model: FaceModel, *, readout: IctReadout, ring_mean: sp.csr_matrix,
                       config: OffManifoldConfig = OffManifoldConfig()) -> dict:
    """:func:`off_manifold_stats` of ``config.n`` prior samples of ``model``."""
    g = torch.Generator().manual_seed(config.seed)
    faces = decode_numpy(model, model.sample_codes(config.n, generator=g), vertex_count=readout.region)
    return off_manifold_stats(faces, readout=readout, ring_mean=ring_mean)
