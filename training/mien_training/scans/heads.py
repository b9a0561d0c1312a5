"""Full ICT heads of corpus identities, as the scanner sees them, with their ARKit rigs.

A head is ``neutral(a) + sum_j b_j D_j(a)`` over all rendered ICT parts (mm, model frame): the face
area (vertices 0-9408, the ground truth: the bundle template's vertices, in template order), the rest
of the head and neck (ears, scalp, back of the head), the mouth socket, gums, tongue and teeth, and the
eyeballs. The 53 unit deltas ``D_j(a)`` are the corpus' deformation-transferred ones on vertices
0-11247 (``corpus.transfer``, the corpus' own settings) and ICT's generic ones on the interior parts
(mouth, teeth, eyes), so the face area moves exactly as the corpus rigs do. Identity codes and their
split come from ``corpus.split`` (the corpus' identity ids), so ``test_identity_ids`` are faces no model
was trained on. The model frame is ICT mm minus the centroid of the generic neutral's face area (the
template frame, +y up, +z out of the face); the corpus' per-identity GPA rotation is not applied (the
simulator poses every head anyway).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..config import CorpusConfig
from ..corpus.ict import FULL_FACE_VERTEX_COUNT, HEAD_NECK_END, NARROW_FACE_VERTEX_COUNT, load_ict
from ..corpus.split import make_identities
from ..corpus.transfer import IdentitySolver, identity_neutral, make_transfer_setup, transfer_rig

__all__ = ["PARTS", "HeadRig", "HeadSource"]

PARTS: dict[str, tuple[int, int]] = {
    "face": (0, FULL_FACE_VERTEX_COUNT),
    "head_neck": (FULL_FACE_VERTEX_COUNT, HEAD_NECK_END),
    "mouth_socket": (HEAD_NECK_END, 13294),
    "eye_sockets": (13294, 14062),
    "gums_tongue": (14062, 17039),
    "teeth": (17039, 21451),
    "eyeballs": (21451, 24591),
}
"""ICT vertex ranges of the rendered parts (the lacrimal fluid, eye blend and occlusion layers are
transparent films, not rendered)."""

RENDERED_END = 24591


@dataclass(frozen=True)
class HeadRig:
    """One identity's rendered head: ``neutral`` (V, 3) and ``units`` (53, V, 3) float32 mm, model frame."""

    identity_id: int
    identity_code: np.ndarray     # (100,) ICT identity weights
    neutral: np.ndarray
    units: np.ndarray
    unit_names: tuple[str, ...]

    def vertices(self, weights: np.ndarray) -> np.ndarray:
        """(V, 3) float64 mm: the head with ARKit weights (53,)."""
        w = np.asarray(weights, np.float64)
        return self.neutral.astype(np.float64) + np.tensordot(w, self.units, axes=1)

    def vertices_batch(self, weights: np.ndarray) -> np.ndarray:
        """(F, V, 3) float64 mm for weights (F, 53)."""
        w = np.atleast_2d(np.asarray(weights, np.float64))
        u = self.units.reshape(len(self.unit_names), -1)
        return (self.neutral.reshape(1, -1).astype(np.float64) + w @ u).reshape(len(w), -1, 3)


class HeadSource:
    """ICT model, transfer setup and identity table of the corpus config; rigs are built on demand
    (one sparse LU per identity, ~0.3 s) and memoised."""

    def __init__(self, config: CorpusConfig | None = None):
        self.config = config or CorpusConfig()
        self.ict = load_ict(path=self.config.ict_path, cache_dir=self.config.cache_dir)
        self.identities = make_identities(self.config.split)
        self._rigs: dict[int, HeadRig] = {}

    @cached_property
    def setup(self):
        return make_transfer_setup(self.ict, pin_motion_mm=self.config.transfer.pin_motion_mm)

    @cached_property
    def origin_ict_mm(self) -> np.ndarray:
        """The template frame's origin in ICT mm: centroid of the generic neutral's face area."""
        return self.ict.neutral[:FULL_FACE_VERTEX_COUNT].mean(axis=0)

    @cached_property
    def triangles(self) -> np.ndarray:
        """(m, 3) int64: ICT triangles of the rendered parts."""
        t = self.ict.mesh.triangles
        return t[(t < RENDERED_END).all(axis=1)]

    @cached_property
    def triangle_part(self) -> np.ndarray:
        """(m,) int8 index into ``PARTS`` of each rendered triangle (by its first vertex)."""
        first = self.triangles[:, 0]
        out = np.zeros(len(first), np.int8)
        for k, (a, b) in enumerate(PARTS.values()):
            out[(first >= a) & (first < b)] = k
        return out

    @property
    def face_vertex_count(self) -> int:
        return FULL_FACE_VERTEX_COUNT

    @property
    def narrow_face_vertex_count(self) -> int:
        return NARROW_FACE_VERTEX_COUNT

    @property
    def landmarks(self) -> np.ndarray:
        return self.ict.landmarks

    @property
    def unit_names(self) -> tuple[str, ...]:
        return tuple(self.ict.expression_names)

    def test_identity_ids(self) -> np.ndarray:
        return self.identities.ids("test")

    def rig(self, identity_id: int) -> HeadRig:
        identity_id = int(identity_id)
        if identity_id not in self._rigs:
            code = self.identities.codes[identity_id]
            full = identity_neutral(self.ict, code)[:RENDERED_END]
            setup = self.setup
            d = setup.domain_vertex_count
            transferred = transfer_rig(setup, full[:d], solver=IdentitySolver(setup, full[:d]))
            units = np.array(self.ict.expression_modes[:, :RENDERED_END], np.float32)
            units[:, :d] = transferred
            neutral = (full - self.origin_ict_mm).astype(np.float32)
            self._rigs[identity_id] = HeadRig(identity_id=identity_id, identity_code=np.asarray(code),
                                              neutral=neutral, units=units, unit_names=self.unit_names)
        return self._rigs[identity_id]
