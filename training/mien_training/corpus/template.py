"""The template: ICT full face area (vertices 0-9408) with its triangles, UVs, landmarks.

* Triangles: the OBJ polygons (mostly quads) fan-triangulated, keeping only triangles
  whose three vertices are all < 9409.
* UVs, one per vertex: a vertex can be referenced with several ``vt`` indices. Within the
  face area of the ICT mesh 141 vertices are, but only 3 of them (7529, 7548, 8152, at the
  left ear) get *different* values, from two UDIM tiles (u in [0, 1) and u in [1, 2)). The
  rule: take the (u, v) value used by the most triangle corners of the kept triangles at
  that vertex; ties go to the lowest UDIM tile (floor(u)), then to the lowest ``vt``
  index. ``uv_conflicts`` lists the vertices where more than one value existed.
* Landmarks: the 68 Multi-PIE landmark vertices of ``vertex_indices.json``; all are < 6706,
  i.e. inside the evaluation region (checked on construction).
* Positions: the generic neutral in the model frame (mm, +y up, +z out of the face,
  origin at the centroid of the generic neutral's full face area).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ict import FULL_FACE_VERTEX_COUNT, NARROW_FACE_VERTEX_COUNT, IctModel

__all__ = ["Template", "make_template", "region_triangles", "per_vertex_uvs"]


@dataclass(frozen=True, kw_only=True)
class Template:
    positions: np.ndarray       # (n, 3) float32 mm, model frame
    triangles: np.ndarray       # (m, 3) int32
    uvs: np.ndarray             # (n, 2) float32
    landmarks: np.ndarray       # (68,) int32
    eval_vertex_count: int      # vertices 0..eval_vertex_count-1 are the evaluation region
    uv_conflicts: np.ndarray    # vertices whose OBJ corners carried different UV values
    origin_ict_mm: np.ndarray   # (3,) where the frame origin lies in ICT coordinates (mm)

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])


def region_triangles(triangles: np.ndarray, vertex_count: int) -> np.ndarray:
    """Triangles whose vertices are all < vertex_count."""
    keep = (triangles < vertex_count).all(axis=1)
    return triangles[keep]


def per_vertex_uvs(*, triangles: np.ndarray, triangle_uvs: np.ndarray, uv_coords: np.ndarray,
                   vertex_count: int) -> tuple[np.ndarray, np.ndarray]:
    """One UV per vertex by majority over triangle corners (see module docstring).

    Returns (uvs (n, 2) float64, conflicting vertex indices)."""
    v = triangles.ravel()
    t = triangle_uvs.ravel()
    ok = (v < vertex_count) & (t >= 0)
    v, t = v[ok], t[ok]
    uniq_vals, val_id = np.unique(uv_coords, axis=0, return_inverse=True)
    val_id = val_id.ravel()[t]
    n_vals = len(uniq_vals)
    key = v * n_vals + val_id                     # one key per (vertex, exact uv value)
    ukey, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    vt_min = np.full(len(ukey), np.iinfo(np.int64).max)
    np.minimum.at(vt_min, inv.ravel(), t)
    uv_v = ukey // n_vals
    vals = uniq_vals[ukey % n_vals]
    # order: vertex asc, corner count desc, UDIM tile asc, vt index asc; first per vertex wins
    order = np.lexsort((vt_min, np.floor(vals[:, 0]), -counts, uv_v))
    uv_v_o = uv_v[order]
    firsts = order[np.r_[True, uv_v_o[1:] != uv_v_o[:-1]]]
    uvs = np.zeros((vertex_count, 2))
    uvs[uv_v[firsts]] = vals[firsts]
    per_v = np.bincount(uv_v, minlength=vertex_count)
    conflicts = np.nonzero(per_v > 1)[0]
    missing = np.setdiff1d(np.arange(vertex_count), uv_v)
    if missing.size:
        raise ValueError(f"{missing.size} vertices have no UV (first: {missing[:5]})")
    return uvs, conflicts


def make_template(ict: IctModel, *, vertex_count: int = FULL_FACE_VERTEX_COUNT,
                  eval_vertex_count: int = NARROW_FACE_VERTEX_COUNT) -> Template:
    tris = region_triangles(ict.mesh.triangles, vertex_count)
    keep = (ict.mesh.triangles < vertex_count).all(axis=1)
    uvs, conflicts = per_vertex_uvs(triangles=ict.mesh.triangles[keep], triangle_uvs=ict.mesh.triangle_uvs[keep],
                                    uv_coords=ict.mesh.uv_coords, vertex_count=vertex_count)
    lm = ict.landmarks
    if (lm >= eval_vertex_count).any():
        bad = lm[lm >= eval_vertex_count]
        raise ValueError(f"landmarks outside the evaluation region: {bad.tolist()}")
    used = np.zeros(vertex_count, bool)
    used[tris.ravel()] = True
    if not used.all():
        raise ValueError(f"{(~used).sum()} template vertices are in no triangle")
    origin = ict.neutral[:vertex_count].mean(axis=0)
    pos = ict.neutral[:vertex_count] - origin
    return Template(positions=pos.astype(np.float32), triangles=tris.astype(np.int32), uvs=uvs.astype(np.float32),
                    landmarks=lm.astype(np.int32), eval_vertex_count=int(eval_vertex_count),
                    uv_conflicts=conflicts.astype(np.int32), origin_ict_mm=origin)
