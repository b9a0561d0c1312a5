"""Scan clutter: geometry a face scanner records besides the face (all mm, model frame of a frontal
head: +y up, +z out of the face, origin at the template centroid).

* head-attached (posed with the head): ``hair_cap`` (an offset shell over the scalp, down to a random
  hairline over the forehead) and ``hair_strands`` (ribbons over the forehead and the sides, from
  ``augment.hair_geometry``);
* body-attached (not turned with the head): ``shoulders`` (a shirt-like sheet, ``augment.shoulder_geometry``),
  ``collar`` (the front of a clothing collar around the neck base);
* ``occluder``: an ellipsoid (a hand or a microphone) in front of part of the lower face;
* ``box``: a subdivided box, for the scan that holds no face.

Each function returns (vertices (n, 3) float64, triangles (m, 3) int64) and draws from ``rng`` only.
"""

from __future__ import annotations

import numpy as np

from ..augment import hair_geometry, shoulder_geometry
from ..config import AugmentConfig

__all__ = ["vertex_normals", "hair_cap", "hair_strands", "shoulders", "collar", "occluder", "box", "ellipsoid",
           "grid_triangles"]


def grid_triangles(rows: int, cols: int) -> np.ndarray:
    """Two triangles per cell of a rows x cols vertex grid (row-major)."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    return np.concatenate([np.stack([a, a + 1, a + cols + 1], 1), np.stack([a, a + cols + 1, a + cols], 1)])


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (n, 3) (zero for unused vertices)."""
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, t[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def hair_cap(head: np.ndarray, triangles: np.ndarray, *, skin_vertex_count: int, rng: np.random.Generator,
             long_hair: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A shell over the scalp: skin vertices (< skin_vertex_count) above a random hairline, pushed out
    along their normals by 3-8 mm (short) or 8-20 mm (long), thicker toward the crown, with a wavy
    hairline 80-100 mm above the template centroid at the front (the forehead is partly covered)."""
    v = np.asarray(head, np.float64)[:skin_vertex_count]
    t = np.asarray(triangles, np.int64)
    t = t[(t < skin_vertex_count).all(axis=1)]
    nrm = vertex_normals(v, t)
    front_line = rng.uniform(80, 100)
    side_line = rng.uniform(20, 45)
    wave = rng.uniform(-6, 6, size=3)
    phase = rng.uniform(0, 2 * np.pi, size=3)
    x = v[:, 0]
    line = front_line + sum(wave[k] * np.sin((k + 1) * x / 40 + phase[k]) for k in range(3))
    # hairline: high over the forehead (front), low at the sides and the back
    frontness = _smoothstep((v[:, 2] - 0.0) / 40.0)
    y_line = frontness * line + (1 - frontness) * side_line
    inside = v[:, 1] > y_line
    thick = rng.uniform(8, 20) if long_hair else rng.uniform(3, 8)
    weight = _smoothstep((v[:, 1] - y_line) / 25.0)
    offset = thick * (0.35 + 0.65 * weight) * (1 + 0.15 * np.sin(v[:, 0] / 7 + v[:, 2] / 9))
    keep_t = t[inside[t].all(axis=1)]
    used = np.unique(keep_t)
    remap = np.full(len(v), -1, np.int64)
    remap[used] = np.arange(len(used))
    out = v[used] + nrm[used] * offset[used, None]
    return out, remap[keep_t]


def hair_strands(face: np.ndarray, *, rng: np.random.Generator, count: tuple[int, int] = (2, 6)) -> tuple[np.ndarray, np.ndarray]:
    """Ribbons hanging over the forehead and beside the face (``augment.hair_geometry``)."""
    cfg = AugmentConfig(hair_strips=count)
    return hair_geometry(np.asarray(face, np.float64), rng=rng, config=cfg)


def shoulders(face: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Shirt / shoulders below the chin (``augment.shoulder_geometry``)."""
    v, t = shoulder_geometry(np.asarray(face, np.float64), rng=rng)
    return v, t


def collar(face: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Front half of a conical collar around the neck base, 40-80 mm below the chin, with folds."""
    f = np.asarray(face, np.float64)
    chin_y = f[:, 1].min()
    cz = f[:, 2].min() + rng.uniform(35, 55)
    r_top, r_bot = rng.uniform(55, 70), rng.uniform(80, 100)
    y_top = chin_y - rng.uniform(35, 55)
    y_bot = y_top - rng.uniform(35, 60)
    th = np.linspace(-np.radians(110), np.radians(110), 48)
    ys = np.linspace(y_top, y_bot, 10)
    tt, yy = np.meshgrid(th, ys, indexing="ij")
    s = (yy - y_top) / (y_bot - y_top)
    r = r_top + (r_bot - r_top) * s + 2.0 * np.sin(6 * tt + rng.uniform(0, 6.3))
    v = np.stack([r * np.sin(tt), yy, cz + r * np.cos(tt)], -1).reshape(-1, 3)
    return v, grid_triangles(len(th), len(ys))


def ellipsoid(center, radii, *, rotation: np.ndarray | None = None, n_lat: int = 16,
              n_lon: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A closed UV ellipsoid mesh (poles duplicated per column; fine for rendering)."""
    th = np.linspace(0, np.pi, n_lat)
    ph = np.linspace(0, 2 * np.pi, n_lon)
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    unit = np.stack([np.sin(tt) * np.cos(pp), np.cos(tt), np.sin(tt) * np.sin(pp)], -1).reshape(-1, 3)
    v = unit * np.asarray(radii, np.float64)
    if rotation is not None:
        v = v @ np.asarray(rotation).T
    return v + np.asarray(center, np.float64), grid_triangles(n_lat, n_lon)


def occluder(face: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """An elongated ellipsoid (a hand / microphone) 15-35 mm in front of one side of the jaw or cheek."""
    f = np.asarray(face, np.float64)
    side = rng.choice([-1.0, 1.0])
    x = side * rng.uniform(25, 60)
    y = rng.uniform(-90, -40)
    near = f[np.abs(f[:, 0] - x) < 8]
    near = near[np.abs(near[:, 1] - y) < 8]
    z_skin = near[:, 2].max() if len(near) else f[:, 2].max() - 20
    ang = np.radians(rng.uniform(-40, 40))
    rot = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    radii = (rng.uniform(15, 25), rng.uniform(40, 60), rng.uniform(12, 18))
    return ellipsoid((x, y, z_skin + radii[2] + rng.uniform(15, 35)), radii, rotation=rot)


def box(center, size, *, rotation: np.ndarray | None = None, n: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A box of ``size`` (3,) mm, each side an n x n grid (winding not consistent: the rasteriser draws
    both orientations)."""
    s = np.linspace(-0.5, 0.5, n)
    a, b = np.meshgrid(s, s, indexing="ij")
    a, b = a.ravel(), b.ravel()
    verts, tris = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = np.zeros((len(a), 3))
            u, w = [k for k in range(3) if k != axis]
            p[:, axis] = 0.5 * sign
            p[:, u], p[:, w] = a, b
            t = grid_triangles(n, n)
            tris.append(t + sum(len(x) for x in verts))
            verts.append(p)
    v = np.concatenate(verts) * np.asarray(size, np.float64)
    if rotation is not None:
        v = v @ np.asarray(rotation).T
    return v + np.asarray(center, np.float64), np.concatenate(tris)
