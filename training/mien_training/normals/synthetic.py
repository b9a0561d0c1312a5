"""Synthetic photo/normal pairs: corpus heads rendered as a camera sees them, with exact normals.

Objective: image/normal training pairs that cover what the real set (Yale B: frontal, grey, one
point light) lacks: pose, expression and viseme, skin tone, colour, several lights, backgrounds,
blur, noise and JPEG artefacts (thesis §6.3.2 renders ICT-3DRFE the same way: random rotations in
[-45°, 45°], random light directions with positive z, intensities in [0, 2]).

* Geometry: ``scans.heads.HeadSource`` heads (face, head and neck, mouth interior, teeth, eyeballs;
  mm, model frame: +y up, +z out of the face) of *train* identities only, with ARKit weights from
  the corpus' emotion and viseme recipes or random sparse units, optionally a hair shell
  (``scans.clutter.hair_cap``).
* Camera: pinhole, head at 400-1400 mm, rotated by yaw/pitch/roll. The intrinsics are chosen so
  that the output is already the network's face crop: ``face_crop_box`` of the projected template
  vertices of MediaPipe's 468 landmarks (``landmarks.template_vertices``), the same rule the app
  applies to the landmarks it detects (docs/face-normals.md); no resampling of normals.
* Rasterisation: ``heightmap.rasterize`` in screen space (x = u, y = R - v, z = -depth), so the
  front-most surface wins and attributes are interpolated linearly in screen space.
* Normals: unit vertex normals rotated into **mien's camera frame: x to the image's right, y up in
  the image, z toward the viewer** (docs/face-normals.md), interpolated and renormalised.
* Shading: albedo · (ambient + Σ_k s_k · max(0, n·l_k) · shadow_k) + a weak Blinn-Phong highlight;
  shadows from an orthographic shadow map along each light.
* Output: ``SyntheticPair`` with the image (R, R, 3) float32 in [0, 1] (grey images have three equal
  channels), normals (R, R, 3) float32 (0 off the mask) and the mask (R, R) bool of the face area
  (template vertices 0-9408 and the eyeballs).
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from ..config import HeightmapSpec
from ..heightmap import rasterize
from ..scans import clutter
from ..corpus.expressions import EMOTION_RECIPES, recipe_weights
from ..corpus.ict import FULL_FACE_VERTEX_COUNT, HEAD_NECK_END
from ..corpus.visemes import VISEME_RECIPES
from ..scans.heads import PARTS, HeadSource

__all__ = ["SyntheticSettings", "SyntheticPair", "SyntheticRenderer", "face_crop_box", "mediapipe_vertices",
           "rotation_ypr"]


@dataclass(frozen=True, kw_only=True)
class SyntheticSettings:
    resolution: int = 128
    crop_rule: str = "mediapipe"       # the box of: "mediapipe" (the 468 landmarks' template vertices) or "ict68"
    crop_scale: float = 1.1            # crop side = crop_scale x the landmark box's longer side (thesis §6.3.1)
    crop_jitter: float = 0.06          # relative jitter of the crop's centre and side
    max_yaw_deg: float = 40.0
    max_pitch_deg: float = 25.0
    max_roll_deg: float = 20.0
    distance_mm: tuple[float, float] = (400.0, 1400.0)
    grey_probability: float = 0.4
    harsh_light_probability: float = 0.5   # a single point light with little ambient, as in Yale B
    hair_probability: float = 0.6
    blur_sigma_px: tuple[float, float] = (0.0, 1.2)
    noise_sigma: tuple[float, float] = (0.0, 0.03)
    jpeg_probability: float = 0.5
    jpeg_quality: tuple[int, int] = (35, 95)


@dataclass(frozen=True)
class SyntheticPair:
    image: np.ndarray      # (R, R, 3) float32 in [0, 1]
    normals: np.ndarray    # (R, R, 3) float32, unit in the mask, 0 outside
    mask: np.ndarray       # (R, R) bool
    identity_id: int
    label: str
    vertex_px: np.ndarray | None = None      # (9409, 2) face-area vertices in crop pixels (x right, y down)
    vertex_visible: np.ndarray | None = None  # (9409,) bool: not hidden by the rendered head


def rotation_ypr(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """R = R_y(yaw) R_x(pitch) R_z(roll) (3, 3): yaw about +y, pitch about +x, roll about +z."""
    y, p, r = np.radians([yaw_deg, pitch_deg, roll_deg])
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    rx = np.array([[1, 0, 0], [0, np.cos(p), -np.sin(p)], [0, np.sin(p), np.cos(p)]])
    rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    return ry @ rx @ rz


def mapping_path():
    """The landmark mapping file (``landmarks.template_vertices``) in the face-normals bundle."""
    from ..report_files import TRAINING_ROOT

    return TRAINING_ROOT.parent / "assets" / "models" / "face-normals" / "mediapipe_landmarks.json"


def mediapipe_vertices() -> np.ndarray:
    """(468,) template vertex of each MediaPipe landmark (``landmarks.template_vertices``)."""
    import json

    path = mapping_path()
    if not path.exists():
        raise FileNotFoundError(f"{path} missing: python -m mien_training.landmarks.template_vertices")
    return np.array([e["vertex"] for e in json.loads(path.read_text())["landmarks"]], np.int64)


def face_crop_box(points_px: np.ndarray, *, scale: float = 1.2) -> tuple[float, float, float]:
    """The face crop of thesis §6.3.1 from 2-D landmarks (n, 2) in pixels: the tightest square around
    them (side l = the longer side of their bounding box), scaled by ``scale`` about its centre.
    Returns (left, top, side) in pixels."""
    p = np.asarray(points_px, np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    side = float(max(hi - lo)) * scale
    c = (lo + hi) / 2
    return float(c[0] - side / 2), float(c[1] - side / 2), side


def _smooth_noise(points: np.ndarray, rng: np.random.Generator, *, scale_mm: float, terms: int = 6) -> np.ndarray:
    """A smooth random field over 3-D points, roughly in [-1, 1] (a sum of random plane waves)."""
    out = np.zeros(len(points))
    for _ in range(terms):
        k = rng.standard_normal(3)
        k *= (2 * np.pi / scale_mm) * rng.uniform(0.5, 1.5) / np.linalg.norm(k)
        out += np.sin(points @ k + rng.uniform(0, 2 * np.pi))
    return out / np.sqrt(terms / 2)


# Skin tones (linear RGB reflectance), light to dark.
_SKIN = np.array([[0.78, 0.57, 0.47], [0.70, 0.50, 0.38], [0.62, 0.43, 0.32], [0.50, 0.33, 0.23],
                  [0.36, 0.23, 0.16], [0.24, 0.15, 0.10]])


class SyntheticRenderer:
    """Renders ``SyntheticPair``s of train identities; rigs are memoised by ``HeadSource``."""

    def __init__(self, source: HeadSource | None = None, settings: SyntheticSettings | None = None):
        self.source = source or HeadSource()
        self.settings = settings or SyntheticSettings()
        self.train_ids = self.source.identities.ids("train")
        tri = self.source.triangles
        part = self.source.triangle_part
        names = list(PARTS)
        self._tri = tri
        self._face_tri = (part == names.index("face")) | (part == names.index("eyeballs"))
        self._part = part
        self._names = tuple(self.source.unit_names)
        lm = self.source.landmarks
        self._landmarks = lm
        if self.settings.crop_rule == "mediapipe":
            self._crop_vertices = mediapipe_vertices()
        elif self.settings.crop_rule == "ict68":
            self._crop_vertices = lm
        else:
            raise ValueError(f"unknown crop rule {self.settings.crop_rule!r}")
        self._lip_vertices, self._brow_vertices = self._regions()

    def _regions(self) -> tuple[np.ndarray, np.ndarray]:
        """Boolean masks over the rendered vertices: inside the outer lip contour (landmarks 48-59)
        and within 5 mm of the brow polyline (landmarks 17-26), on the generic neutral's (x, y),
        front-facing face-area vertices only."""
        v = self.source.ict.neutral[: len(self._part_of_vertex)] - self.source.origin_ict_mm
        front = np.zeros(len(v), bool)
        front[:FULL_FACE_VERTEX_COUNT] = True
        xy = v[:, :2]
        lips = front & _inside_polygon(xy, xy[self._landmarks[48:60]])
        brow_pts = xy[self._landmarks[17:27]]
        d = np.full(len(v), np.inf)
        for side in (brow_pts[:5], brow_pts[5:]):
            for a, b in zip(side[:-1], side[1:]):
                d = np.minimum(d, _segment_distance(xy, a, b))
        brows = front & (d < 5.0) & (v[:, 2] > 0)
        return lips, brows

    @property
    def _part_of_vertex(self) -> np.ndarray:
        """(V,) part index of each rendered vertex."""
        n = max(b for _, b in PARTS.values())
        out = np.zeros(n, np.int8)
        for k, (a, b) in enumerate(PARTS.values()):
            out[a:b] = k
        return out

    def _weights(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        """ARKit weights: neutral, an emotion recipe, a viseme (+ a weak emotion) or random sparse units."""
        names = self._names
        r = rng.random()
        if r < 0.15:
            return np.zeros(len(names)), "neutral"
        if r < 0.5:
            e = list(EMOTION_RECIPES)[int(rng.integers(len(EMOTION_RECIPES)))]
            s = float(rng.uniform(0.3, 1.0))
            return recipe_weights(EMOTION_RECIPES[e], names, scale=s), f"{e}@{s:.2f}"
        if r < 0.8:
            v = list(VISEME_RECIPES)[int(rng.integers(len(VISEME_RECIPES)))]
            e = list(EMOTION_RECIPES)[int(rng.integers(len(EMOTION_RECIPES)))]
            w = recipe_weights(VISEME_RECIPES[v], names) + recipe_weights(EMOTION_RECIPES[e], names, scale=0.3)
            return np.clip(w, 0, 1), f"viseme {v} + {e}@0.30"
        w = np.zeros(len(names))
        k = int(rng.integers(1, 6))
        w[rng.choice(len(names), size=k, replace=False)] = rng.uniform(0.2, 1.0, size=k)
        return w, "random units"

    def _albedo(self, rng: np.random.Generator, vertices: np.ndarray) -> np.ndarray:
        """(V, 3) linear RGB reflectance of the rendered head."""
        part = self._part_of_vertex
        names = list(PARTS)
        t = rng.uniform(0, len(_SKIN) - 1)
        i = int(np.floor(t))
        skin = _SKIN[i] * (1 - (t - i)) + _SKIN[min(i + 1, len(_SKIN) - 1)] * (t - i)
        skin = skin * rng.uniform(0.9, 1.1, size=3)
        var = 1 + 0.08 * _smooth_noise(vertices, rng, scale_mm=40) + 0.04 * _smooth_noise(vertices, rng, scale_mm=9)
        alb = np.clip(skin[None, :] * var[:, None], 0, 1)
        lip_tint = np.array([1.0, 0.72, 0.75]) * rng.uniform(0.75, 0.95)
        alb[self._lip_vertices] *= lip_tint
        hair_colour = _hair_colour(rng)
        if rng.random() < 0.9:
            k = rng.uniform(0.5, 0.9)
            alb[self._brow_vertices] = (1 - k) * alb[self._brow_vertices] + k * hair_colour
        eyes = part == names.index("eyeballs")
        if eyes.any():
            ev = vertices[eyes]
            centre_l = ev[ev[:, 0] < np.median(ev[:, 0])].mean(axis=0)
            centre_r = ev[ev[:, 0] >= np.median(ev[:, 0])].mean(axis=0)
            c = np.where((ev[:, 0] < np.median(ev[:, 0]))[:, None], centre_l, centre_r)
            d = ev - c
            cosz = d[:, 2] / np.maximum(np.linalg.norm(d, axis=1), 1e-9)
            col = np.tile([0.80, 0.77, 0.74], (len(ev), 1))
            iris = np.array([[0.25, 0.13, 0.06], [0.12, 0.2, 0.3], [0.15, 0.2, 0.1]])[int(rng.integers(3))]
            col[cosz > np.cos(np.radians(28))] = iris
            col[cosz > np.cos(np.radians(11))] = 0.02
            alb[eyes] = col
        alb[part == names.index("teeth")] = [0.82, 0.80, 0.72]
        alb[part == names.index("gums_tongue")] = [0.55, 0.22, 0.22]
        alb[part == names.index("mouth_socket")] = [0.25, 0.08, 0.08]
        alb[part == names.index("eye_sockets")] = skin * 0.5
        return alb

    def render(self, rng: np.random.Generator, *, identity_id: int | None = None,
               weights: np.ndarray | None = None, pose_deg: tuple[float, float, float] | None = None) -> SyntheticPair:
        """One random image/normal pair (see the module doc); identity, ARKit weights and
        (yaw, pitch, roll) may be fixed."""
        st = self.settings
        res = int(st.resolution)
        if identity_id is None:
            identity_id = int(rng.choice(self.train_ids))
        rig = self.source.rig(identity_id)
        if weights is None:
            weights, label = self._weights(rng)
        else:
            label = "given weights"
        verts = rig.vertices(weights)
        tris = self._tri
        normals = clutter.vertex_normals(verts, tris)
        albedo = self._albedo(rng, verts)
        face_flag = np.zeros(len(verts))
        face_flag[:FULL_FACE_VERTEX_COUNT] = 1.0
        face_flag[PARTS["eyeballs"][0]:PARTS["eyeballs"][1]] = 1.0
        if rng.random() < st.hair_probability:
            hv, ht = clutter.hair_cap(verts, tris, skin_vertex_count=HEAD_NECK_END, rng=rng,
                                      long_hair=bool(rng.random() < 0.4))
            if len(ht):
                base = len(verts)
                hn = clutter.vertex_normals(hv, ht)
                hc = _hair_colour(rng) * (1 + 0.15 * _smooth_noise(hv, rng, scale_mm=6))[:, None]
                verts = np.concatenate([verts, hv])
                normals = np.concatenate([normals, hn])
                albedo = np.concatenate([albedo, np.clip(hc, 0, 1)])
                face_flag = np.concatenate([face_flag, np.zeros(len(hv))])
                tris = np.concatenate([tris, ht + base])
        if pose_deg is None:
            pose_deg = (rng.uniform(-1, 1) * st.max_yaw_deg, rng.uniform(-1, 1) * st.max_pitch_deg,
                        rng.uniform(-1, 1) * st.max_roll_deg)
        rot = rotation_ypr(*pose_deg)
        dist = float(rng.uniform(*st.distance_mm))
        p = verts @ rot.T + np.array([0.0, 0.0, -dist])       # mien camera frame, camera at the origin
        n_cam = normals @ rot.T
        depth = -p[:, 2]
        u0, v0 = p[:, 0] / depth, -p[:, 1] / depth             # image plane at unit focal length, v down
        left, top, side = face_crop_box(np.stack([u0, v0], 1)[self._crop_vertices], scale=st.crop_scale)
        jit = st.crop_jitter
        side *= 1 + rng.uniform(-jit, jit)
        left += side * rng.uniform(-jit, jit) / 2
        top += side * rng.uniform(-jit, jit) / 2
        xs = (u0 - left) * res / side
        ys = res - (v0 - top) * res / side
        screen = np.stack([xs, ys, p[:, 2]], axis=1)
        spec = HeightmapSpec(resolution=res, center_mm=(res / 2, res / 2), extent_mm=float(res))
        attrs = np.concatenate([n_cam, albedo, p, face_flag[:, None]], axis=1)
        z, a = rasterize(screen, tris, spec=spec, attributes=attrs)
        covered = np.isfinite(z)
        if a is None or not covered.any():
            raise ValueError("the face left the crop")
        n_px = a[..., 0:3]
        n_px = n_px / np.maximum(np.linalg.norm(n_px, axis=-1, keepdims=True), 1e-9)
        alb_px = a[..., 3:6]
        pos_px = a[..., 6:9]
        mask = covered & (a[..., 9] > 0.999)

        lights, ambient = _lights(rng, st)
        view = -pos_px / np.maximum(np.linalg.norm(pos_px, axis=-1, keepdims=True), 1e-9)
        shade = np.full(z.shape + (3,), ambient)
        spec_k = rng.uniform(0.0, 0.12)
        shininess = rng.uniform(15, 60)
        for direction, colour in lights:
            lam = np.clip(n_px @ direction, 0, None)
            vis = _shadow(screen_positions=pos_px, covered=covered, vertices=p, triangles=tris, direction=direction)
            h = direction[None, None, :] + view
            h /= np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-9)
            spec_term = spec_k * np.clip(np.sum(n_px * h, axis=-1), 0, None) ** shininess * (lam > 0)
            shade += (lam * vis)[..., None] * colour + (spec_term * vis)[..., None] * colour / np.maximum(alb_px, 0.05)
        lin = alb_px * shade
        exposure = rng.uniform(0.7, 1.3)
        img = np.clip(lin * exposure, 0, 1) ** (1 / 2.2)
        img = np.where(covered[..., None], img, _background(rng, res))
        if rng.random() < st.grey_probability:
            img = np.repeat((img @ np.array([0.299, 0.587, 0.114]))[..., None], 3, axis=-1)
        sigma = rng.uniform(*st.blur_sigma_px)
        if sigma > 0.3:
            img = gaussian_filter(img, sigma=(sigma, sigma, 0))
        img = img + rng.normal(0, rng.uniform(*st.noise_sigma), size=img.shape)
        img = np.clip(img, 0, 1)
        if rng.random() < st.jpeg_probability:
            img = jpeg_roundtrip(img, quality=int(rng.integers(st.jpeg_quality[0], st.jpeg_quality[1] + 1)))
        out_n = np.where(mask[..., None], n_px, 0).astype(np.float32)
        f = FULL_FACE_VERTEX_COUNT
        vpx = np.stack([xs[:f], res - ys[:f]], axis=1)
        jj = np.clip(np.floor(vpx[:, 0]).astype(int), 0, res - 1)
        ii = np.clip(np.floor(vpx[:, 1]).astype(int), 0, res - 1)
        inside = (vpx >= 0).all(axis=1) & (vpx < res).all(axis=1)
        visible = inside & (screen[:f, 2] >= z[ii, jj] - 1.5)
        return SyntheticPair(image=img.astype(np.float32), normals=out_n, mask=mask, identity_id=identity_id,
                             label=label, vertex_px=vpx.astype(np.float32), vertex_visible=visible)


def jpeg_roundtrip(image: np.ndarray, *, quality: int) -> np.ndarray:
    """(H, W, 3) float in [0, 1] through an 8-bit JPEG encode/decode at ``quality`` (Pillow)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.round(np.clip(image, 0, 1) * 255).astype(np.uint8)).save(buf, format="JPEG", quality=quality)
    buf.seek(0)
    return np.asarray(Image.open(buf).convert("RGB"), np.float32) / 255.0


def _hair_colour(rng: np.random.Generator) -> np.ndarray:
    palette = np.array([[0.03, 0.025, 0.02], [0.12, 0.07, 0.04], [0.30, 0.18, 0.09], [0.55, 0.42, 0.25],
                        [0.45, 0.15, 0.06], [0.5, 0.5, 0.5]])
    return palette[int(rng.integers(len(palette)))] * rng.uniform(0.8, 1.2)


def _lights(rng: np.random.Generator, st: SyntheticSettings) -> tuple[list[tuple[np.ndarray, np.ndarray]], float]:
    """Point lights at infinity (unit direction toward the light, positive z: the viewer's side; RGB
    intensity) and the ambient term."""
    def direction(max_angle_deg: float) -> np.ndarray:
        a = np.radians(rng.uniform(0, max_angle_deg))
        phi = rng.uniform(0, 2 * np.pi)
        return np.array([np.sin(a) * np.cos(phi), np.sin(a) * np.sin(phi), np.cos(a)])

    tint = lambda: rng.uniform(0.9, 1.1, size=3)  # noqa: E731
    if rng.random() < st.harsh_light_probability:
        return [(direction(80), rng.uniform(0.8, 1.6) * tint())], float(rng.uniform(0.0, 0.06))
    out = [(direction(60), rng.uniform(0.6, 1.2) * tint())]
    for _ in range(int(rng.integers(0, 3))):
        out.append((direction(85), rng.uniform(0.1, 0.5) * tint()))
    return out, float(rng.uniform(0.08, 0.35))


def _rotation_to_z(d: np.ndarray) -> np.ndarray:
    """A rotation Q with Q d = +z."""
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(d, z)
    c = float(d @ z)
    if np.linalg.norm(v) < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def _shadow(*, screen_positions: np.ndarray, covered: np.ndarray, vertices: np.ndarray, triangles: np.ndarray,
            direction: np.ndarray, resolution: int = 192, bias_mm: float = 2.0) -> np.ndarray:
    """(H, W) in [0, 1]: 1 where the surface point seen at a pixel sees the light (orthographic shadow
    map along ``direction``), softened by a 3x3 percentage-closer filter."""
    q = _rotation_to_z(direction)
    lv = vertices @ q.T
    lo, hi = lv[:, :2].min(axis=0), lv[:, :2].max(axis=0)
    centre = (lo + hi) / 2
    extent = float(max(hi - lo)) * 1.02
    spec = HeightmapSpec(resolution=resolution, center_mm=(float(centre[0]), float(centre[1])), extent_mm=extent)
    zmap, _ = rasterize(lv, triangles, spec=spec)
    pts = screen_positions[covered] @ q.T
    j = ((pts[:, 0] - centre[0]) / extent + 0.5) * resolution - 0.5
    i = (0.5 - (pts[:, 1] - centre[1]) / extent) * resolution - 0.5
    lit = np.zeros(len(pts))
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            ii = np.clip(np.round(i).astype(int) + di, 0, resolution - 1)
            jj = np.clip(np.round(j).astype(int) + dj, 0, resolution - 1)
            lit += pts[:, 2] >= zmap[ii, jj] - bias_mm
    out = np.ones(covered.shape)
    out[covered] = lit / 9.0
    return out


def _background(rng: np.random.Generator, res: int) -> np.ndarray:
    """(R, R, 3) a random backdrop: a colour, a gradient and smooth blotches."""
    yy, xx = np.mgrid[0:res, 0:res] / res
    base = rng.uniform(0.05, 0.9, size=3)
    grad = rng.uniform(-0.3, 0.3, size=(2, 3))
    img = base + xx[..., None] * grad[0] + yy[..., None] * grad[1]
    blot = gaussian_filter(rng.standard_normal((res, res)), sigma=rng.uniform(3, 15))
    blot /= max(float(np.abs(blot).max()), 1e-9)
    img = img + rng.uniform(0, 0.3) * blot[..., None] * rng.uniform(0.5, 1.0, size=3)
    return np.clip(img, 0, 1)


def _inside_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of the 2-D ``points`` (n, 2) lie inside ``polygon`` (k, 2)."""
    x, y = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), bool)
    k = len(polygon)
    for a in range(k):
        (x0, y0), (x1, y1) = polygon[a], polygon[(a + 1) % k]
        crosses = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < xc)
    return inside


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)
