"""Pool of encoder inputs: for each sample, copy 0 is the clean heightmap and copies
1..K-1 are augmented (thesis §3.4.2): random rotation in [-10, 10] degrees about yaw, pitch
and roll, random scale in [0.95, 1.05] (about the face centroid), extra head/neck geometry
(clutter) with probability ``p_neck``, random holes (elliptic drop-outs) with probability
``p_holes``, and Gaussian depth noise. The regression target of every copy is the
un-augmented registered mesh. Heightmaps are stored as uint16 (1/65535 steps, i.e.
~0.002 mm for a 150 mm depth range)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..classifier.render import heightmap as render_heightmap
from ..classifier.render import rasterize


@dataclass(frozen=True)
class HeightmapSpec:
    resolution: int = 128
    center_mm: tuple[float, float] = (0.0, -25.0)
    extent_mm: float = 300.0
    z_near_mm: float = 100.0
    z_far_mm: float = -110.0

    def as_dict(self) -> dict:
        return {"resolution": self.resolution, "center_mm": list(self.center_mm), "extent_mm": self.extent_mm,
                "z_near_mm": self.z_near_mm, "z_far_mm": self.z_far_mm}


@dataclass(frozen=True)
class AugmentConfig:
    max_rot_deg: float = 10.0
    scale_range: tuple[float, float] = (0.95, 1.05)
    p_neck: float = 0.5
    p_shoulders: float = 0.3
    p_hair: float = 0.4
    p_holes: float = 0.5
    max_holes: int = 4
    noise_mm: float = 0.5


def rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return rz @ rx @ ry


def _clutter_z(zb: np.ndarray, spec: HeightmapSpec, rng: np.random.Generator, aug: AugmentConfig,
               verts: np.ndarray) -> np.ndarray:
    """Image-space clutter depth (-inf where none): a neck cylinder below the chin, a shoulder
    slab, hair strips above the forehead skin."""
    r = spec.resolution
    e = spec.extent_mm
    cx, cy = spec.center_mm
    xs = cx + ((np.arange(r) + 0.5) / r - 0.5) * e
    ys = cy + (0.5 - (np.arange(r) + 0.5) / r) * e
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    out = np.full((r, r), -np.inf)
    ymin = float(verts[:, 1].min())
    zmid = float(np.median(verts[:, 2]))
    if rng.random() < aug.p_neck:
        rad = rng.uniform(45, 65)
        zc = zmid - rng.uniform(30, 60)
        top = ymin + rng.uniform(20, 60)
        m = (np.abs(X) < rad) & (Y < top)
        out[m] = np.maximum(out[m], zc + np.sqrt(np.maximum(rad**2 - X[m] ** 2, 0)))
    if rng.random() < aug.p_shoulders:
        top = ymin - rng.uniform(0, 30)
        m = Y < top
        out[m] = np.maximum(out[m], zmid - rng.uniform(40, 80) - 0.3 * np.abs(X[m]) + 0.2 * (Y[m] - top))
    if rng.random() < aug.p_hair and np.isfinite(zb).any():
        cov = np.isfinite(zb)
        rows = np.nonzero(cov.any(1))[0]
        top_row = rows.min()
        for _ in range(rng.integers(1, 7)):
            c0 = rng.uniform(0.25 * r, 0.75 * r)
            w = rng.uniform(4, 18) / e * r
            h = rng.uniform(0.1, 0.3) * r
            off = rng.uniform(1, 12)
            m = cov & (np.abs(np.arange(r)[None, :] - c0) < w / 2) & (np.arange(r)[:, None] < top_row + h)
            out[m] = np.maximum(out[m], zb[m] + off)
    return out


def augmented_heightmap(verts: np.ndarray, tris: np.ndarray, spec: HeightmapSpec, aug: AugmentConfig,
                        rng: np.random.Generator, *, extra_verts: np.ndarray | None = None,
                        extra_tris: np.ndarray | None = None) -> np.ndarray:
    v = verts.astype(np.float64)
    t = tris
    image_clutter = True
    if extra_verts is not None and extra_tris is not None:
        image_clutter = False
        if rng.random() < aug.p_neck:
            v = np.concatenate([v, extra_verts.astype(np.float64)], 0)
            t = np.concatenate([tris, extra_tris], 0)
    c = verts.mean(0)
    ang = np.deg2rad(rng.uniform(-aug.max_rot_deg, aug.max_rot_deg, size=3))
    s = rng.uniform(*aug.scale_range)
    v = (v - c) @ (rotation(*ang).T * s) + c
    zb, _ = rasterize(v, t, resolution=spec.resolution, center_mm=spec.center_mm, extent_mm=spec.extent_mm)
    if image_clutter:
        zb = np.maximum(zb, _clutter_z(zb, spec, rng, aug, v))
    cov = np.isfinite(zb)
    h = np.zeros_like(zb)
    h[cov] = np.clip((zb[cov] - spec.z_far_mm) / (spec.z_near_mm - spec.z_far_mm), 0.0, 1.0)
    r = spec.resolution
    noise = rng.standard_normal(h.shape) * (aug.noise_mm / (spec.z_near_mm - spec.z_far_mm))
    h = np.where(cov, np.clip(h + noise, 0, 1), 0)
    if rng.random() < aug.p_holes:
        yy, xx = np.mgrid[0:r, 0:r]
        for _ in range(rng.integers(1, aug.max_holes + 1)):
            cy_, cx_ = rng.uniform(0.2 * r, 0.8 * r, size=2)
            ay, ax = rng.uniform(0.02 * r, 0.08 * r, size=2)
            h[((yy - cy_) / ay) ** 2 + ((xx - cx_) / ax) ** 2 < 1] = 0
    return h.astype(np.float32)


def clean_heightmap(verts: np.ndarray, tris: np.ndarray, spec: HeightmapSpec) -> np.ndarray:
    return render_heightmap(verts, tris, resolution=spec.resolution, center_mm=spec.center_mm,
                            extent_mm=spec.extent_mm, z_near_mm=spec.z_near_mm, z_far_mm=spec.z_far_mm)


def build_pool(vertices: np.ndarray, tris: np.ndarray, index: np.ndarray, *, copies: int, spec: HeightmapSpec,
               aug: AugmentConfig, seed: int, extra_vertices: np.ndarray | None = None,
               extra_tris: np.ndarray | None = None, clean_first: bool = True, log=None) -> np.ndarray:
    """(len(index), copies, R, R) uint16."""
    rng = np.random.default_rng(seed)
    r = spec.resolution
    out = np.zeros((len(index), copies, r, r), np.uint16)
    for k, i in enumerate(index):
        for c in range(copies):
            if c == 0 and clean_first:
                h = clean_heightmap(vertices[i], tris, spec)
            else:
                ev = None if extra_vertices is None else extra_vertices[i]
                h = augmented_heightmap(vertices[i], tris, spec, aug, rng, extra_verts=ev, extra_tris=extra_tris)
            out[k, c] = np.round(h * 65535.0).astype(np.uint16)
        if log is not None and k % 500 == 0:
            log(f"pool {k}/{len(index)}")
    return out
