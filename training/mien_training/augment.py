"""Encoder-input augmentation: make clean registered faces look like raw scans.

Two stages, both driven by one seeded ``np.random.Generator``:

1. Mesh stage (``augment_mesh``), model frame, before rasterisation:
   * extra geometry, placed relative to the face: a neck (vertical half cylinder behind and
     below the chin), shoulders (wide curved sheet below the neck), hair-like clutter
     (ribbons a few mm above the skin, hanging over the forehead and the sides);
   * a random similarity about the frame origin (the template centroid): rotation of
     U(-10, 10) degrees about yaw (y), pitch (x) or roll (z) -- one axis per sample as in
     the thesis (``rotation_axes="one"``) or all three -- and a scale in U(0.95, 1.05).
2. Image stage (``corrupt_heightmap``): Gaussian depth noise on covered pixels (sigma in mm,
   converted with the spec's depth range) and holes: random blobs (unions of 1-3
   overlapping ellipses) set to 0, as missing scan data.

``augmented_heightmap`` chains both with ``heightmap.render_heightmap``. The regression
target stays the un-augmented, aligned mesh (the multilinear decoder has no pose): the
rotation and scale are returned so a caller can also transform the target if it wants to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import AugmentConfig, HeightmapSpec
from .heightmap import render_heightmap

__all__ = ["AugmentConfig", "AugmentedMesh", "rotation_matrix", "random_similarity", "neck_geometry",
           "shoulder_geometry", "hair_geometry", "augment_mesh", "corrupt_heightmap", "augmented_heightmap"]


@dataclass(frozen=True, kw_only=True)
class AugmentedMesh:
    vertices: np.ndarray       # (n', 3) float64 mm; the first face_vertex_count are the input's
    triangles: np.ndarray      # (m', 3) int64
    rotation: np.ndarray       # (3, 3) applied as x @ (scale * R).T
    scale: float
    angles_deg: tuple[float, float, float]   # yaw, pitch, roll
    face_vertex_count: int
    extras: tuple[str, ...]    # which extra geometry was added


def rotation_matrix(*, yaw_deg: float = 0.0, pitch_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """R = R_yaw(y) @ R_pitch(x) @ R_roll(z), angles in degrees."""
    y, p, r = np.radians([yaw_deg, pitch_deg, roll_deg])
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    rx = np.array([[1, 0, 0], [0, np.cos(p), -np.sin(p)], [0, np.sin(p), np.cos(p)]])
    rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    return ry @ rx @ rz


def random_similarity(*, rng: np.random.Generator, config: AugmentConfig) -> tuple[np.ndarray, float, tuple]:
    m = config.max_rotation_deg
    ang = np.zeros(3)
    if config.rotation_axes == "one":
        ang[int(rng.integers(3))] = rng.uniform(-m, m)
    elif config.rotation_axes == "all":
        ang[:] = rng.uniform(-m, m, size=3)
    else:
        raise ValueError(f"rotation_axes must be 'one' or 'all', not {config.rotation_axes!r}")
    s = float(rng.uniform(*config.scale_range))
    r = rotation_matrix(yaw_deg=ang[0], pitch_deg=ang[1], roll_deg=ang[2])
    return r, s, (float(ang[0]), float(ang[1]), float(ang[2]))


def _grid_triangles(rows: int, cols: int, offset: int = 0) -> np.ndarray:
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    b, cc, d = a + 1, a + cols + 1, a + cols
    return np.concatenate([np.stack([a, b, cc], 1), np.stack([a, cc, d], 1)]) + offset


def _face_landmarks(v: np.ndarray) -> dict:
    """Chin, top, width and depth of a face in the model frame (no landmark indices needed)."""
    lo, hi = v.min(axis=0), v.max(axis=0)
    central = v[np.abs(v[:, 0] - 0.5 * (lo[0] + hi[0])) < 0.08 * (hi[0] - lo[0])]
    front = central[central[:, 2] > np.percentile(central[:, 2], 40)]
    chin = front[np.argmin(front[:, 1])] if len(front) else np.array([0.0, lo[1], hi[2]])
    return {"lo": lo, "hi": hi, "chin": chin, "width": hi[0] - lo[0], "height": hi[1] - lo[1]}


def neck_geometry(face: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Front half of a vertical cylinder behind/below the chin, down past the window."""
    f = _face_landmarks(face)
    radius = rng.uniform(0.25, 0.36) * f["width"]
    cx = f["chin"][0] + rng.uniform(-6, 6)
    cz = f["chin"][2] - rng.uniform(15, 40) - radius
    y_top = f["chin"][1] + rng.uniform(0, 25)
    y_bot = f["chin"][1] - rng.uniform(120, 220)
    tilt = np.radians(rng.uniform(-10, 10))
    th = np.linspace(-np.pi / 2, np.pi / 2, 17)
    ys = np.linspace(y_top, y_bot, 12)
    tt, yy = np.meshgrid(th, ys, indexing="ij")
    x = cx + radius * np.sin(tt)
    z = cz + radius * np.cos(tt) + np.tan(tilt) * (yy - y_top)
    v = np.stack([x, yy, z], -1).reshape(-1, 3)
    return v, _grid_triangles(len(th), len(ys))


def shoulder_geometry(face: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Wide sheet curving back at the sides, starting below the chin."""
    f = _face_landmarks(face)
    half_w = rng.uniform(0.9, 1.3) * f["width"]
    y_top = f["chin"][1] - rng.uniform(60, 110)
    y_bot = y_top - rng.uniform(80, 150)
    z0 = f["chin"][2] - rng.uniform(10, 40)
    xs = np.linspace(-half_w, half_w, 21) + f["chin"][0]
    ys = np.linspace(y_top, y_bot, 8)
    xx, yy = np.meshgrid(xs, ys, indexing="ij")
    curv = rng.uniform(0.002, 0.006)
    z = z0 - curv * (xx - f["chin"][0]) ** 2 + rng.uniform(0.1, 0.4) * (y_top - yy)
    v = np.stack([xx, yy, z], -1).reshape(-1, 3)
    return v, _grid_triangles(len(xs), len(ys))


def _surface_z(face: np.ndarray, xy: np.ndarray, radius: float) -> np.ndarray:
    """Front-most face z near each (x, y) (within radius), NaN where no vertex is near."""
    d2 = ((face[None, :, :2] - xy[:, None, :]) ** 2).sum(-1)        # (p, n)
    near = d2 < radius * radius
    z = np.where(near, face[None, :, 2], -np.inf).max(axis=1)
    return np.where(np.isfinite(z), z, np.nan)


def hair_geometry(face: np.ndarray, *, rng: np.random.Generator, config: AugmentConfig) -> tuple[np.ndarray, np.ndarray]:
    """Ribbons hanging from the top / sides of the face, floating above the skin."""
    f = _face_landmarks(face)
    lo, hi, w, h = f["lo"], f["hi"], f["width"], f["height"]
    sub = face[:: max(1, len(face) // 3000)]
    verts, tris = [], []
    k = int(rng.integers(config.hair_strips[0], config.hair_strips[1] + 1))
    for _ in range(k):
        if rng.random() < 0.6:   # forehead fringe
            start = np.array([rng.uniform(lo[0] + 0.2 * w, hi[0] - 0.2 * w), hi[1] - rng.uniform(0.0, 0.08) * h])
            ang = np.radians(-90 + rng.uniform(-35, 35))
        else:                    # side lock
            side = rng.choice([-1.0, 1.0])
            start = np.array([0.5 * (lo[0] + hi[0]) + side * rng.uniform(0.3, 0.48) * w,
                              hi[1] - rng.uniform(0.05, 0.3) * h])
            ang = np.radians(-90 + side * rng.uniform(-5, 25))
        length = rng.uniform(30, 130)
        width = rng.uniform(*config.hair_width_mm)
        offset = rng.uniform(*config.hair_offset_mm)
        n_pts = 10
        steps = length / (n_pts - 1)
        angs = ang + np.cumsum(rng.normal(0, 0.15, n_pts))
        pts = start + np.cumsum(np.stack([np.cos(angs), np.sin(angs)], 1) * steps, axis=0) - \
            np.array([np.cos(angs[0]), np.sin(angs[0])]) * steps
        z = _surface_z(sub, pts, radius=8.0)
        if np.isnan(z).all():
            continue
        z = np.where(np.isnan(z), np.nanmin(z), z)
        z = np.maximum.accumulate(z) * 0.3 + z * 0.7   # drape: do not dive into concavities
        tang = np.gradient(pts, axis=0)
        nrm = np.stack([-tang[:, 1], tang[:, 0]], 1)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-12
        wid = width * (1.0 - 0.6 * np.linspace(0, 1, n_pts))      # tapering
        left = pts + nrm * wid[:, None] / 2
        right = pts - nrm * wid[:, None] / 2
        zz = z + offset
        base = sum(len(v) for v in verts)
        ribbon = np.concatenate([np.c_[left, zz], np.c_[right, zz]])       # (2 n_pts, 3)
        a = np.arange(n_pts - 1)
        t = np.concatenate([np.stack([a, a + 1, a + n_pts], 1), np.stack([a + 1, a + n_pts + 1, a + n_pts], 1)])
        verts.append(ribbon)
        tris.append(t + base)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    return np.concatenate(verts), np.concatenate(tris)


def augment_mesh(vertices: np.ndarray, triangles: np.ndarray, *, rng: np.random.Generator,
                 config: AugmentConfig) -> AugmentedMesh:
    face = np.asarray(vertices, np.float64)
    vs = [face]
    ts = [np.asarray(triangles, np.int64)]
    extras = []
    off = len(face)
    for name, p, fn in (("neck", config.p_neck, lambda: neck_geometry(face, rng=rng)),
                        ("shoulders", config.p_shoulders, lambda: shoulder_geometry(face, rng=rng)),
                        ("hair", config.p_hair, lambda: hair_geometry(face, rng=rng, config=config))):
        if rng.random() < p:
            v, t = fn()
            if len(t):
                vs.append(v)
                ts.append(t + off)
                off += len(v)
                extras.append(name)
    r, s, ang = random_similarity(rng=rng, config=config)
    allv = np.concatenate(vs) @ (s * r).T
    return AugmentedMesh(vertices=allv, triangles=np.concatenate(ts), rotation=r, scale=s, angles_deg=ang,
                         face_vertex_count=len(face), extras=tuple(extras))


def corrupt_heightmap(image: np.ndarray, *, rng: np.random.Generator, config: AugmentConfig,
                      spec: HeightmapSpec) -> np.ndarray:
    img = np.array(image, dtype=np.float32, copy=True)
    r = img.shape[-1]
    covered = img > 0
    if config.depth_noise_mm > 0:
        sigma = config.depth_noise_mm / (spec.z_near_mm - spec.z_far_mm)
        noise = rng.normal(0.0, sigma, size=img.shape).astype(np.float32)
        img = np.where(covered, np.clip(img + noise, 0.0, 1.0), 0.0).astype(np.float32)
    if rng.random() < config.p_holes and covered.any():
        ii, jj = np.nonzero(covered)
        yy, xx = np.mgrid[0:r, 0:r]
        k = int(rng.integers(config.holes[0], config.holes[1] + 1))
        mask = np.zeros(img.shape, bool)
        for _ in range(k):
            c = int(rng.integers(len(ii)))
            ci, cj = float(ii[c]), float(jj[c])
            for _ in range(int(rng.integers(1, 4))):
                rad = rng.uniform(*config.hole_radius_px)
                asp = rng.uniform(0.4, 1.0)
                th = rng.uniform(0, np.pi)
                oi, oj = ci + rng.normal(0, rad / 2), cj + rng.normal(0, rad / 2)
                dy, dx = yy - oi, xx - oj
                u = dx * np.cos(th) + dy * np.sin(th)
                v = -dx * np.sin(th) + dy * np.cos(th)
                mask |= (u / rad) ** 2 + (v / (rad * asp)) ** 2 <= 1.0
        img[mask] = 0.0
    return img


def augmented_heightmap(vertices: np.ndarray, triangles: np.ndarray, *, spec: HeightmapSpec,
                        rng: np.random.Generator, config: AugmentConfig) -> tuple[np.ndarray, AugmentedMesh]:
    """Augmented heightmap (R, R) float32 of one aligned face, and what was done to it."""
    am = augment_mesh(vertices, triangles, rng=rng, config=config)
    img = render_heightmap(am.vertices, am.triangles, spec=spec)
    return corrupt_heightmap(img, rng=rng, config=config, spec=spec), am
