"""Normal maps of meshes (the expression classifier's input, also the GAN evaluation's renders).

``normal_map``: per-pixel interpolated unit vertex normals (xyz) of the front-most surface,
(3, R, R) float32, 0 off the mesh, rasterised by ``mien_training.heightmap.rasterize`` (the
docs/heightmap.md pixel, coverage and depth rules) over a square window (centre, extent mm).
"""

from __future__ import annotations

import numpy as np

from ..config import HeightmapSpec
from ..heightmap import rasterize as heightmap_rasterize


def rasterize(vertices: np.ndarray, triangles: np.ndarray, *, resolution: int, center_mm, extent_mm: float,
              attributes: np.ndarray | None = None):
    """``heightmap.rasterize`` for a square window given by its centre and extent (mm):
    (front-most z (R, R), -inf where uncovered; interpolated attributes (R, R, k) or None)."""
    spec = HeightmapSpec(resolution=int(resolution), center_mm=(float(center_mm[0]), float(center_mm[1])),
                         extent_mm=float(extent_mm))
    return heightmap_rasterize(vertices, triangles, spec=spec, attributes=attributes)


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, t[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def normal_map(vertices: np.ndarray, triangles: np.ndarray, *, resolution: int, center_mm, extent_mm: float) -> np.ndarray:
    """(3, R, R) float32 normal map: xyz of the front-most interpolated normal, 0 off-mesh."""
    nrm = vertex_normals(vertices, triangles)
    _, att = rasterize(vertices, triangles, resolution=resolution, center_mm=center_mm, extent_mm=extent_mm,
                       attributes=nrm)
    if att is None:
        return np.zeros((3, resolution, resolution), np.float32)
    return np.transpose(att, (2, 0, 1)).astype(np.float32)
