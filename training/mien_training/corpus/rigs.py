"""Per-identity ARKit rigs of the corpus: each identity's neutral and its 53 transferred units.

Every corpus sample is ``neutral(a) + sum_j b_j D_j(a)`` (``corpus/transfer.py``), rigidly
aligned. This module rebuilds, for chosen identities, the rig itself: ``neutral(a)`` and the
53 deformation-transferred unit deltas ``D_j(a)``, in the corpus frame (the rigid transform of
that identity's neutral sample, which the GPA computed on skull vertices the units leave
still). With it the complete identity x unit tensor is available, not only the 25 emotion
expressions of ``Corpus.tensor``: any expression of the corpus, and any other ARKit
combination, is ``neutral + b @ units`` exactly up to the per-sample alignment (the
difference is measured by ``rig_residual``).

Shapes / units: ``neutral`` (K, n, 3) and ``units`` (K, 53, n, 3), float32 mm, n = template
vertices (9409), unit order = ``Corpus.arkit_names``. Units are deltas (rotated, not translated).
Cost: one sparse LU per identity (~0.2 s); 230 identities ~1 min.

``rigs_for_neutrals`` does the same for any neutral face in the corpus frame (e.g. a model's face
at an identity drawn from its prior): the ICT identity weights and the rigid transform that best
reproduce it (alternating least squares and Kabsch), then the transfer. That face's own units
are then the data to compare a model's presets with.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .ict import load_ict
from .transfer import IdentitySolver, identity_neutral, make_transfer_setup, transfer_rig

if TYPE_CHECKING:
    from .build import Corpus

__all__ = ["IdentityRigs", "identity_rigs", "rig_residual", "rigs_for_neutrals"]


@dataclass(frozen=True)
class IdentityRigs:
    identity_ids: np.ndarray   # (K,) corpus identity ids
    neutral: np.ndarray        # (K, n, 3) float32 mm, corpus frame
    units: np.ndarray          # (K, 53, n, 3) float32 mm deltas, corpus frame axes
    names: tuple[str, ...]     # the 53 unit names

    def faces(self, k: int, weights: np.ndarray) -> np.ndarray:
        """(B, n, 3): identity row k with unit weights (B, 53)."""
        w = np.atleast_2d(np.asarray(weights, np.float64))
        u = self.units[k].reshape(len(self.names), -1).astype(np.float64)
        return (self.neutral[k].astype(np.float64).reshape(1, -1) + w @ u).reshape(len(w), -1, 3)


def _transfer_of(corpus: "Corpus"):
    """(ICT model, transfer setup, neutral (D, 3) -> unit deltas (53, D, 3)) with the corpus' own settings."""
    cfg = corpus.config
    ict = load_ict(path=cfg.ict_path, cache_dir=cfg.cache_dir)
    setup = make_transfer_setup(ict, pin_motion_mm=cfg.transfer.pin_motion_mm)
    if cfg.transfer.method == "deformation_transfer":
        return ict, setup, lambda p: transfer_rig(setup, p, solver=IdentitySolver(setup, p))
    if cfg.transfer.method == "additive":
        return ict, setup, lambda p: setup.generic_deltas
    raise ValueError(f"unknown transfer method {cfg.transfer.method!r}")


def _neutral_rows(corpus: "Corpus") -> np.ndarray:
    """Sample index of each identity's neutral (label 0), (K_all,)."""
    rows = np.full(len(corpus.identity_codes), -1, np.int64)
    for s in np.nonzero(np.asarray(corpus.expression_label) == 0)[0][::-1]:
        rows[corpus.identity_id[s]] = s
    return rows


def identity_rigs(corpus: "Corpus", identity_ids, *, progress=None) -> IdentityRigs:
    """The rigs of ``identity_ids`` (corpus identity ids), rebuilt with the corpus' own ICT
    data and transfer settings."""
    ict, setup, transfer = _transfer_of(corpus)
    n = corpus.template.vertex_count
    ids = np.asarray(identity_ids, np.int64)
    rows = _neutral_rows(corpus)
    neutral = np.empty((len(ids), n, 3), np.float32)
    units = np.empty((len(ids), setup.generic_deltas.shape[0], n, 3), np.float32)
    for k, i in enumerate(ids):
        if rows[i] < 0:
            raise ValueError(f"identity {i} has no neutral sample in the corpus")
        p = identity_neutral(ict, corpus.identity_codes[i], vertex_count=setup.domain_vertex_count)
        rig = transfer(p)[:, :n]
        r = np.asarray(corpus.rigid_rotation[rows[i]], np.float64)
        t = np.asarray(corpus.rigid_translation[rows[i]], np.float64)
        neutral[k] = p[:n] @ r.T + t
        units[k] = rig @ r.T
        if progress is not None:
            progress(k + 1, len(ids))
    return IdentityRigs(identity_ids=ids, neutral=neutral, units=units, names=tuple(corpus.arkit_names))


def rig_residual(corpus: "Corpus", rigs: IdentityRigs) -> np.ndarray:
    """Per sample of the rigs' identities: largest vertex distance (mm) between the corpus
    sample and ``neutral + weights @ units`` of its identity, (S,). The per-sample GPA
    rotation differs slightly from the neutral's; this says by how much."""
    pos = {int(i): k for k, i in enumerate(rigs.identity_ids)}
    out = []
    for s in np.nonzero(np.isin(corpus.identity_id, rigs.identity_ids))[0]:
        k = pos[int(corpus.identity_id[s])]
        x = rigs.faces(k, corpus.expression_weights[s])[0]
        out.append(float(np.linalg.norm(x - np.asarray(corpus.vertices[s], np.float64), axis=1).max()))
    return np.asarray(out)


def rigs_for_neutrals(corpus: "Corpus", neutrals: np.ndarray, *, iters: int = 4) -> tuple[IdentityRigs, np.ndarray]:
    """(rigs, residual (M,) mm) for neutral faces (M, n, 3) in the corpus frame: each face's ICT identity
    weights a and rigid transform (x ~ (neutral_ICT + sum_i a_i M_i) R^T + t, least squares over the
    template, ``iters`` alternations), its transferred units (rotated by R); residual = the largest vertex
    distance between the face and its ICT reconstruction."""
    from .align import kabsch

    ict, setup, transfer = _transfer_of(corpus)
    n = corpus.template.vertex_count
    modes = np.asarray(ict.identity_modes[:, :n], np.float64).reshape(len(ict.identity_modes), -1).T   # (3n, 100)
    pinv = np.linalg.pinv(modes)
    base = np.asarray(ict.neutral[:n], np.float64)
    x = np.asarray(neutrals, np.float64)
    neutral = np.empty((len(x), n, 3), np.float32)
    units = np.empty((len(x), setup.generic_deltas.shape[0], n, 3), np.float32)
    resid = np.empty(len(x))
    for k, xk in enumerate(x):
        r, t = kabsch(base, xk)
        for _ in range(iters):
            local = (xk - t) @ r                                  # back to ICT axes
            a = pinv @ (local - base).reshape(-1)
            p = base + (modes @ a).reshape(n, 3)
            r, t = kabsch(p, xk)
        full = identity_neutral(ict, a, vertex_count=setup.domain_vertex_count)
        rig = transfer(full)[:, :n]
        neutral[k] = full[:n] @ r.T + t
        units[k] = rig @ r.T
        resid[k] = float(np.linalg.norm(neutral[k] - xk, axis=1).max())
    return IdentityRigs(identity_ids=np.full(len(x), -1), neutral=neutral, units=units,
                        names=tuple(corpus.arkit_names)), resid
