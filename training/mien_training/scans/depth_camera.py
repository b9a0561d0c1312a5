"""Pinhole depth camera: z-buffer rasterisation of triangle meshes and back-projection of the depth
image to a grid mesh, as a depth / structured-light scanner produces it.

Camera frame (OpenCV): origin at the centre of projection, +x right, +y down, +z forward; pixel (i, j)
(row, column) has its centre at image coordinates ``u = j + 0.5``, ``v = i + 0.5`` and sees the ray
through ``((u - cx) / fx, (v - cy) / fy, 1)``. Depth is the camera z in mm (not the ray length).
Rasterisation samples each pixel centre; depth is interpolated perspective-correctly (1/z linear in the
image) on the nearest triangle. Back-projection turns every valid pixel into a vertex and every 2x2 block
of valid pixels into two triangles, unless the block spans a depth discontinuity (its depth range exceeds
``jump_factor`` pixel footprints, i.e. a surface steeper than ~76 degrees to the ray for the default 4, or
``min_jump_mm``), where the mesh is cut, as scanners do at silhouettes and self-occlusions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PinholeCamera", "DepthImage", "rasterize_depth", "pixel_rays", "back_project", "depth_to_mesh",
           "project"]

BARY_EPS = 1e-9


@dataclass(frozen=True, kw_only=True)
class PinholeCamera:
    """Intrinsics in pixels; ``z_near_mm``/``z_far_mm`` bound the working volume (depth outside is not
    measured)."""

    width: int = 256
    height: int = 320
    fx: float = 520.0
    fy: float = 520.0
    cx: float = 128.0
    cy: float = 160.0
    z_near_mm: float = 250.0
    z_far_mm: float = 1200.0

    @staticmethod
    def for_footprint(*, width: int, height: int, footprint_mm: float, distance_mm: float,
                      z_near_mm: float = 250.0, z_far_mm: float = 1200.0) -> "PinholeCamera":
        """A centred camera whose pixels are ``footprint_mm`` wide at ``distance_mm``."""
        f = distance_mm / footprint_mm
        return PinholeCamera(width=width, height=height, fx=f, fy=f, cx=width / 2, cy=height / 2,
                             z_near_mm=z_near_mm, z_far_mm=z_far_mm)

    def as_dict(self) -> dict:
        return {k: float(getattr(self, k)) for k in ("width", "height", "fx", "fy", "cx", "cy", "z_near_mm",
                                                    "z_far_mm")}


@dataclass(frozen=True)
class DepthImage:
    """``depth`` (H, W) float64 mm, inf where nothing was hit; ``triangle`` (H, W) int64 index of the
    visible triangle (-1 where none)."""

    depth: np.ndarray
    triangle: np.ndarray


def project(points: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """Camera-frame points (n, 3) -> image coordinates (n, 2) (u right, v down, pixel units)."""
    p = np.asarray(points, np.float64)
    z = p[:, 2]
    return np.stack([camera.fx * p[:, 0] / z + camera.cx, camera.fy * p[:, 1] / z + camera.cy], axis=1)


def rasterize_depth(vertices: np.ndarray, triangles: np.ndarray, camera: PinholeCamera) -> DepthImage:
    """Z-buffer of a mesh in the camera frame (mm): nearest depth at each pixel centre. Triangles with a
    vertex behind ``z_near_mm`` are skipped; both orientations are drawn (no back-face culling: the
    nearest surface wins, as light would hit it)."""
    w, h = int(camera.width), int(camera.height)
    p = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    depth = np.full(h * w, np.inf)
    tri_img = np.full(h * w, -1, np.int64)
    if t.size == 0:
        return DepthImage(depth.reshape(h, w), tri_img.reshape(h, w))
    z = p[:, 2]
    ok_v = z > camera.z_near_mm
    uv = np.full((len(p), 2), np.nan)
    uv[ok_v] = project(p[ok_v], camera)
    ok = ok_v[t].all(axis=1)
    idx = np.nonzero(ok)[0]
    tt = t[idx]
    u0, v0 = uv[tt[:, 0], 0], uv[tt[:, 0], 1]
    u1, v1 = uv[tt[:, 1], 0], uv[tt[:, 1], 1]
    u2, v2 = uv[tt[:, 2], 0], uv[tt[:, 2], 1]
    d = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
    j_lo = np.maximum(np.ceil(np.minimum(np.minimum(u0, u1), u2) - 0.5), 0)
    j_hi = np.minimum(np.floor(np.maximum(np.maximum(u0, u1), u2) - 0.5), w - 1)
    i_lo = np.maximum(np.ceil(np.minimum(np.minimum(v0, v1), v2) - 0.5), 0)
    i_hi = np.minimum(np.floor(np.maximum(np.maximum(v0, v1), v2) - 0.5), h - 1)
    keep = (np.abs(d) > 1e-12) & (j_hi >= j_lo) & (i_hi >= i_lo)
    sel = np.nonzero(keep)[0]
    if sel.size == 0:
        return DepthImage(depth.reshape(h, w), tri_img.reshape(h, w))
    bw = (j_hi[sel] - j_lo[sel] + 1).astype(np.int64)
    bh = (i_hi[sel] - i_lo[sel] + 1).astype(np.int64)
    cnt = bw * bh
    k = np.repeat(np.arange(sel.size), cnt)
    local = np.arange(int(cnt.sum()), dtype=np.int64) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    jj = j_lo[sel].astype(np.int64)[k] + local % bw[k]
    ii = i_lo[sel].astype(np.int64)[k] + local // bw[k]
    g = sel[k]
    pu, pv = jj + 0.5, ii + 0.5
    du, dv = pu - u0[g], pv - v0[g]
    b1 = (du * (v2[g] - v0[g]) - (u2[g] - u0[g]) * dv) / d[g]
    b2 = ((u1[g] - u0[g]) * dv - du * (v1[g] - v0[g])) / d[g]
    b0 = 1.0 - b1 - b2
    cov = (b0 >= -BARY_EPS) & (b1 >= -BARY_EPS) & (b2 >= -BARY_EPS)
    g, ii, jj, b0, b1, b2 = g[cov], ii[cov], jj[cov], b0[cov], b1[cov], b2[cov]
    tg = tt[g]
    inv_z = b0 / z[tg[:, 0]] + b1 / z[tg[:, 1]] + b2 / z[tg[:, 2]]
    zz = 1.0 / inv_z
    pix = ii * w + jj
    np.minimum.at(depth, pix, zz)
    win = zz <= depth[pix]
    # deterministic tie-break: the highest triangle index among exact ties (sorted assignment)
    order = np.lexsort((g[win], pix[win]))
    tri_img[pix[win][order]] = idx[g[win][order]]
    far = depth > camera.z_far_mm
    depth[far] = np.inf
    tri_img[far] = -1
    return DepthImage(depth.reshape(h, w), tri_img.reshape(h, w))


def pixel_rays(camera: PinholeCamera) -> np.ndarray:
    """(H, W, 3): the camera-frame direction of each pixel centre, scaled to z = 1."""
    jj, ii = np.meshgrid(np.arange(camera.width) + 0.5, np.arange(camera.height) + 0.5)
    return np.stack([(jj - camera.cx) / camera.fx, (ii - camera.cy) / camera.fy, np.ones_like(jj)], axis=-1)


def back_project(depth: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """(H, W, 3) camera-frame points of a depth image (inf stays inf)."""
    return pixel_rays(camera) * np.asarray(depth)[..., None]


def depth_to_mesh(depth: np.ndarray, camera: PinholeCamera, *, jump_factor: float = 4.0,
                  min_jump_mm: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid mesh of a depth image: (vertices (n, 3) camera frame mm, triangles (m, 3), pixel index of each
    vertex (n,) into the flattened image). Only vertices used by a triangle are kept. Each 2x2 block
    (a b / c d) gives triangles (a, c, b) and (b, c, d) -- counter-clockwise seen from the camera, normals
    toward it -- when its valid corners' depth range is below max(min_jump_mm, jump_factor * z / f)."""
    z = np.asarray(depth, np.float64)
    h, w = z.shape
    valid = np.isfinite(z)
    a = (np.arange(h - 1)[:, None] * w + np.arange(w - 1)[None, :]).ravel()
    b, c, d = a + 1, a + w, a + w + 1
    zf = z.ravel()
    vf = valid.ravel()
    tris = []
    for t in (np.stack([a, c, b], 1), np.stack([b, c, d], 1)):
        ok = vf[t].all(axis=1)
        t = t[ok]
        zt = zf[t]
        rng_z = zt.max(axis=1) - zt.min(axis=1)
        limit = np.maximum(min_jump_mm, jump_factor * zt.min(axis=1) / camera.fx)
        tris.append(t[rng_z <= limit])
    t = np.concatenate(tris)
    t = t[np.argsort(t[:, 0], kind="stable")]
    used = np.unique(t)
    remap = np.full(h * w, -1, np.int64)
    remap[used] = np.arange(len(used))
    pts = back_project(z, camera).reshape(-1, 3)[used]
    return pts, remap[t], used
