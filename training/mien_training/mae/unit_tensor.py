"""Closed-form multilinear decoder over the complete identity x ARKit-unit tensor.

Objective: the multilinear model with constant terms (``multilinear_decoder``)
``x(w_id, b) = mean + U (C x2 [1, w_id] x3 [1, b])`` that best reproduces, in least squares,
every training identity's rig (``corpus.rigs``): its neutral at b = 0 and each of its 53
transferred units D_j(a) as the effect of b_j (b = the ARKit weights, in [0, 1]). The corpus is
exactly ``neutral(a) + b @ D(a)``, so the expression mode needs no truncation: its code *is*
the 53 ARKit weights (ARKit semantics: a preset at intensity 1 is that unit at weight 1, and
intensity scales the displacement linearly from the neutral).

Construction (closed form; the identity mode is the additive model's, so the model contains it):
1. Identity mode: PCA of the training identities' neutral faces (centred on the mean face); the
   first ``d_id`` directions scaled by singular value / sqrt(K), so the training identities'
   codes w(a) have unit variance per dimension (prior N(0, I)). ICT identities span a
   100-dimensional space, so d_id = 100 reproduces every ICT neutral.
2. Expression mode: the 53 units, unreduced. Each unit is regressed on the identity code,
   D_j(a) ~ Dbar_j + sum_i w_i(a) G_ij (ridge least squares over the training identities,
   ``interaction_ridge`` times the identity count on the diagonal): Dbar_j is the additive
   model's unit, G_ij the identity x unit interaction (deformation transfer's dependence on the
   face, to first order).
3. Slices (1 + d_id) x (1 + 53) of (3n,) vectors: [0, 0] = 0 (the mean face is ``mean``),
   [i, 0] identity direction i, [0, j] = Dbar_j, [i, j] = G_ij. Vertex mode U (3n x rank,
   orthonormal): an orthonormal basis of the additive part (the d_id + 53 identity directions
   and mean units, kept exactly, so the model contains the additive one whatever the rank),
   then the leading left singular vectors of the interaction slices outside that span (a Gram
   eigendecomposition in float64); C = U^T slices.

``fit_additive`` builds the additive ICT model (the same identity mode, fixed generic units, no
interactions) in the same form: the ``ict-linear`` bundle.

Shapes: faces (n, 3) mm in the corpus frame; ``identity_codes`` (K, d_id). Cost: about a
minute on 2 cores for d_id = 100 (the Gram of 5454 vectors of length 3n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..corpus.rigs import IdentityRigs
from .multilinear_decoder import MultilinearDecoder

__all__ = ["UnitTensorModel", "fit_unit_tensor", "fit_additive", "identity_pca"]


@dataclass(frozen=True)
class UnitTensorModel:
    decoder: MultilinearDecoder      # constant_terms=True, d_exp = 53
    identity_codes: np.ndarray       # (K, d_id) codes of the training identities (unit variance)
    identity_ids: np.ndarray         # (K,) their corpus identity ids
    singular_values: np.ndarray      # (K,) singular values of the centred training neutrals (mm)
    vertex_energy_kept: float        # share of the slices' squared norm inside span(U)


def identity_pca(neutral: np.ndarray, d_id: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """PCA of neutral faces (K, 3n): (mean face (3n,), directions (d_id, 3n) scaled by singular
    value / sqrt(K), unit-variance codes (K, d_id), singular values (K,))."""
    k = len(neutral)
    if d_id >= k:
        raise ValueError(f"d_id {d_id} must be below the number of identities {k}")
    mean_face = neutral.mean(axis=0)
    centred = neutral - mean_face
    evals, evecs = np.linalg.eigh(centred @ centred.T)
    order = np.argsort(evals)[::-1]
    sv = np.sqrt(np.clip(evals[order], 0, None))
    u = evecs[:, order[:d_id]]
    return mean_face, (u.T @ centred) / np.sqrt(k), u * np.sqrt(k), sv


def _decoder_from_slices(mean_face: np.ndarray, slices: np.ndarray, rank: int) -> tuple[MultilinearDecoder, float]:
    """Vertex mode of (1 + d_id, 1 + e, 3n) slices: the additive part exactly, then the leading
    directions of the interactions outside its span (see the module doc)."""
    d1, e1, n3 = slices.shape
    q0, _ = np.linalg.qr(np.concatenate([slices[1:, 0], slices[0, 1:]]).T)        # (3n, d_id + e)
    inter = slices[1:, 1:].reshape(-1, n3)
    inter = inter - (inter @ q0) @ q0.T
    n_extra = max(0, rank - q0.shape[1])
    gv = np.zeros(0)
    top = np.zeros(0, np.int64)
    q1 = np.zeros((n3, 0))
    if n_extra > 0 and np.abs(inter).max() > 0:
        gv, gu = np.linalg.eigh(inter @ inter.T)
        top = np.argsort(gv)[::-1][: min(n_extra, len(gv))]
        q1 = (inter.T @ gu[:, top]) / np.sqrt(np.clip(gv[top], 1e-300, None))
    basis = np.concatenate([q0, q1], axis=1)                                  # (3n, r) orthonormal
    m = slices.reshape(-1, n3)
    core = (m @ basis).reshape(d1, e1, -1).transpose(2, 0, 1)                # (r, 1 + d_id, 1 + e)
    kept = float(1.0 - (gv.sum() - gv[top].sum()) / max(float((m ** 2).sum()), 1e-300))
    # orient each basis column so its largest entry is positive (deterministic signs)
    flip = np.sign(basis[np.abs(basis).argmax(axis=0), np.arange(basis.shape[1])])
    basis, core = basis * flip, core * flip[:, None, None]
    dec = MultilinearDecoder(n_vertices=n3 // 3, d_id=d1 - 1, d_exp=e1 - 1, rank=basis.shape[1], constant_terms=True)
    with torch.no_grad():
        dec.mean.copy_(torch.as_tensor(mean_face, dtype=torch.float32))
        dec.basis.copy_(torch.as_tensor(basis, dtype=torch.float32))
        dec.core.copy_(torch.as_tensor(core, dtype=torch.float32))
    return dec, kept


def fit_unit_tensor(rigs: IdentityRigs, *, d_id: int, rank: int, interaction_ridge: float = 0.1) -> UnitTensorModel:
    k, e, n, _ = rigs.units.shape
    if rank < d_id + e:
        raise ValueError(f"rank {rank} must be at least d_id + units = {d_id + e} to hold the additive model")
    mean_face, id_dirs, codes, sv = identity_pca(rigs.neutral.reshape(k, -1).astype(np.float64), d_id)
    slices = np.zeros((1 + d_id, 1 + e, 3 * n))
    slices[1:, 0] = id_dirs
    lhs = codes.T @ codes + interaction_ridge * k * np.eye(d_id)
    for j in range(e):                                            # one unit at a time (memory)
        dj = rigs.units[:, j].reshape(k, -1).astype(np.float64)
        dbar = dj.mean(axis=0)
        slices[0, 1 + j] = dbar
        slices[1:, 1 + j] = np.linalg.solve(lhs, codes.T @ (dj - dbar))
    dec, kept = _decoder_from_slices(mean_face, slices, rank)
    return UnitTensorModel(decoder=dec, identity_codes=codes, identity_ids=rigs.identity_ids.copy(),
                           singular_values=sv, vertex_energy_kept=kept)


def fit_additive(neutral: np.ndarray, units: np.ndarray, identity_ids: np.ndarray, *, d_id: int) -> UnitTensorModel:
    """The additive ICT model in the same form: identity PCA of ``neutral`` (K, n, 3) (the same
    identity mode as ``fit_unit_tensor``) and fixed ``units`` (53, n, 3) (e.g. the generic ICT
    units), interactions zero; rank d_id + 53, exact."""
    k, n, _ = neutral.shape
    e = units.shape[0]
    mean_face, id_dirs, codes, sv = identity_pca(neutral.reshape(k, -1).astype(np.float64), d_id)
    slices = np.zeros((1 + d_id, 1 + e, 3 * n))
    slices[1:, 0] = id_dirs
    slices[0, 1:] = np.asarray(units, np.float64).reshape(e, -1)
    dec, kept = _decoder_from_slices(mean_face, slices, d_id + e)
    return UnitTensorModel(decoder=dec, identity_codes=codes, identity_ids=np.asarray(identity_ids).copy(),
                           singular_values=sv, vertex_energy_kept=kept)
