"""Vectorised orthographic rasteriser (NumPy, float64).

Implements the pixel/coverage/depth rules of docs/heightmap.md (pixel centres, barycentric
coverage >= -1e-6, both orientations, skip |area| < 1e-12, front-most z wins), but
vectorised over triangles instead of a per-triangle Python loop. ``rasterize`` also
interpolates per-vertex attributes of the front-most surface: ``normal_map`` returns the
interpolated vertex normals (the expression classifier's input). Heightmaps are rendered by
``mien_training.heightmap``.
"""

from __future__ import annotations

import numpy as np


def _pixel_coords(xy: np.ndarray, *, resolution: int, center_mm, extent_mm: float) -> np.ndarray:
    """mm (x, y) -> continuous (col, row) such that pixel centre (i, j) sits at (j, i)."""
    r = resolution
    col = (xy[:, 0] - center_mm[0]) / extent_mm * r + 0.5 * r - 0.5
    row = (center_mm[1] - xy[:, 1]) / extent_mm * r + 0.5 * r - 0.5
    return np.stack([col, row], axis=1)


def rasterize(vertices: np.ndarray, triangles: np.ndarray, *, resolution: int, center_mm, extent_mm: float,
              attributes: np.ndarray | None = None):
    """Rasterise one mesh. Returns (zbuf (R, R) with -inf where uncovered, attr (R, R, k) or None)."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    r = resolution
    p = _pixel_coords(v[:, :2], resolution=r, center_mm=center_mm, extent_mm=extent_mm)
    p0, p1, p2 = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    # area test in mm^2 (docs: skip degenerate projected triangles)
    q0, q1, q2 = v[t[:, 0], :2], v[t[:, 1], :2], v[t[:, 2], :2]
    area_mm = (q1[:, 0] - q0[:, 0]) * (q2[:, 1] - q0[:, 1]) - (q2[:, 0] - q0[:, 0]) * (q1[:, 1] - q0[:, 1])
    keep = np.abs(0.5 * area_mm) >= 1e-12
    pmin = np.minimum(np.minimum(p0, p1), p2)
    pmax = np.maximum(np.maximum(p0, p1), p2)
    lo = np.maximum(np.ceil(pmin), 0).astype(np.int64)
    hi = np.minimum(np.floor(pmax), r - 1).astype(np.int64)
    size = np.maximum(hi - lo + 1, 0)
    keep &= (size[:, 0] > 0) & (size[:, 1] > 0)
    zbuf = np.full(r * r, -np.inf)
    tid_buf = None
    ext = np.maximum(size[:, 0], size[:, 1])
    cand_pix, cand_z, cand_tri, cand_b = [], [], [], []
    for k in np.unique(ext[keep]):
        sel = np.nonzero(keep & (ext == k))[0]
        oj, oi = np.meshgrid(np.arange(k), np.arange(k), indexing="xy")
        oj = oj.ravel(); oi = oi.ravel()
        jj = lo[sel, 0][:, None] + oj[None, :]
        ii = lo[sel, 1][:, None] + oi[None, :]
        inb = (jj <= hi[sel, 0][:, None]) & (ii <= hi[sel, 1][:, None])
        a, b, c = p0[sel], p1[sel], p2[sel]
        den = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        den = den[:, None]
        b1 = ((jj - a[:, 0:1]) * (c[:, 1:2] - a[:, 1:2]) - (c[:, 0:1] - a[:, 0:1]) * (ii - a[:, 1:2])) / den
        b2 = ((b[:, 0:1] - a[:, 0:1]) * (ii - a[:, 1:2]) - (jj - a[:, 0:1]) * (b[:, 1:2] - a[:, 1:2])) / den
        b0 = 1.0 - b1 - b2
        cov = inb & (b0 >= -1e-6) & (b1 >= -1e-6) & (b2 >= -1e-6)
        if not cov.any():
            continue
        ts = t[sel]
        z = b0 * v[ts[:, 0], 2][:, None] + b1 * v[ts[:, 1], 2][:, None] + b2 * v[ts[:, 2], 2][:, None]
        rows, cols = np.nonzero(cov)
        cand_pix.append(ii[rows, cols] * r + jj[rows, cols])
        cand_z.append(z[rows, cols])
        if attributes is not None:
            cand_tri.append(sel[rows])
            cand_b.append(np.stack([b0[rows, cols], b1[rows, cols], b2[rows, cols]], 1))
    if not cand_pix:
        return zbuf.reshape(r, r), None
    pix = np.concatenate(cand_pix)
    z = np.concatenate(cand_z)
    np.maximum.at(zbuf, pix, z)
    attr = None
    if attributes is not None:
        tri = np.concatenate(cand_tri)
        bb = np.concatenate(cand_b)
        win = z >= zbuf[pix]
        order = np.nonzero(win)[0]
        att = np.asarray(attributes, dtype=np.float64)
        vals = (bb[order, 0:1] * att[t[tri[order], 0]] + bb[order, 1:2] * att[t[tri[order], 1]]
                + bb[order, 2:3] * att[t[tri[order], 2]])
        attr = np.zeros((r * r, att.shape[1]))
        attr[pix[order]] = vals
        attr = attr.reshape(r, r, -1)
    return zbuf.reshape(r, r), attr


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
