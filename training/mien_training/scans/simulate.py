"""Simulated raw scans and scan sequences with exact ground truth; the registration benchmark's data set.

One scan (``render_scan``): a full ICT head (``heads``) with ARKit weights, posed (yaw / pitch / roll about
a neck pivot, plus a translation), with clutter (``clutter``: hair on the head; shoulders and a collar on
the body, which does not turn with the head; an occluder), placed ``distance_mm`` in front of a pinhole
depth camera (``depth_camera``), rasterised, corrupted as a scanner would be (depth noise along the ray
growing with depth squared, 3x noisier and sparser on hair, dropouts at grazing angles beyond
``grazing_limit_deg``, specular eyeballs lost, random speckle, hole blobs, optionally one half of the head
missing), back-projected to a grid mesh with depth-discontinuity cuts, and written in a scanner frame and
unit (``scanner_frames``).

Ground truth: the 9409 face-area vertices of the same posed head (template order), in the **scan frame in
mm** (``vertices_mm``: file coordinates x ``mm_per_unit``), and the rigid map from the model frame
(``model_to_scan_rotation`` / ``model_to_scan_translation_mm``: ``vertices_mm = x_model @ R.T + t``), the
identity, the ARKit weights and the pose. ``visible`` marks the vertices whose own pixel made it into the
scan mesh (unoccluded, not dropped).

The benchmark set (``build_set``, ``python -m mien_training.scans.simulate --out DIR``), all from
test-split identities (never trained on), seeded and deterministic::

    DIR/manifest.json                  what is where, with the settings of every item
    DIR/static/<name>.ply, <name>.npz  static scans and their ground truth
    DIR/sequences/<name>/frame_0000.ply ...   sequences (a folder of frames), DIR/sequences/<name>.npz
    DIR/bad/...                        no face (torso; a box), metres, empty, truncated, half-face sequence
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..augment import rotation_matrix
from . import clutter
from .depth_camera import PinholeCamera, back_project, depth_to_mesh, pixel_rays, project, rasterize_depth
from .heads import PARTS, HeadRig, HeadSource
from .ply import write_ply
from .scanner_frames import MODEL_TO_CAMERA, ScannerFrame, frame_preset
from .trajectories import head_motion, sequence_weights

__all__ = ["SIMULATOR_VERSION", "NECK_PIVOT_MM", "ScanSettings", "Pose", "SimulatedScan", "render_scan",
           "render_geometry_only", "BenchmarkSetConfig", "build_set", "set_key", "main"]

SIMULATOR_VERSION = 1
NECK_PIVOT_MM = np.array([0.0, -95.0, -45.0])
"""Model-frame point the head turns about (roughly the upper cervical spine)."""

_PART_INDEX = {name: k for k, name in enumerate(PARTS)}
_HAIR, _BODY, _OCCLUDER, _BOX = 100, 101, 102, 103        # labels of clutter triangles
HEAD_SKIN_END = PARTS["head_neck"][1]


def default_camera() -> PinholeCamera:
    """256 x 320 pixels of 1.1 mm at 600 mm (a 280 x 350 mm field at the head)."""
    return PinholeCamera.for_footprint(width=256, height=320, footprint_mm=1.1, distance_mm=600.0)


@dataclass(frozen=True, kw_only=True)
class ScanSettings:
    """Capture settings of one scan (mm, degrees, pixels).

    ``noise_mm``: depth-noise sigma at ``distance_mm`` (scales with depth squared); ``hair``: ``none`` |
    ``short`` | ``long``; ``holes``: number of hole blobs of radius ``hole_radius_px``; ``speckle``: fraction
    of pixels dropped at random; ``missing_half``: ``none`` | ``left`` | ``right`` (image side of the nose
    tip whose head pixels are all dropped)."""

    camera: PinholeCamera = field(default_factory=default_camera)
    distance_mm: float = 600.0
    noise_mm: float = 0.25
    hair: str = "short"
    hair_strands: bool = False
    shoulders: bool = True
    collar: bool = True
    occluder: bool = False
    holes: int = 3
    hole_radius_px: tuple[float, float] = (2.0, 8.0)
    speckle: float = 0.002
    grazing_limit_deg: float = 80.0
    eyes_missing: bool = True
    hair_noise_factor: float = 3.0
    hair_dropout: float = 0.3
    missing_half: str = "none"
    jump_factor: float = 4.0

    def as_dict(self) -> dict:
        d = asdict(self)
        d["camera"] = self.camera.as_dict()
        return d


@dataclass(frozen=True)
class Pose:
    """Head pose: ``angles_deg`` (yaw about y, pitch about x, roll about z; ``augment.rotation_matrix``) about
    ``NECK_PIVOT_MM``, then ``translation_mm``, all in the model frame of a frontal head."""

    angles_deg: np.ndarray
    translation_mm: np.ndarray

    def rotation(self) -> np.ndarray:
        y, p, r = (float(a) for a in self.angles_deg)
        return rotation_matrix(yaw_deg=y, pitch_deg=p, roll_deg=r)

    def apply(self, x: np.ndarray) -> np.ndarray:
        r = self.rotation()
        return (np.asarray(x, np.float64) - NECK_PIVOT_MM) @ r.T + NECK_PIVOT_MM + np.asarray(self.translation_mm)


@dataclass(frozen=True)
class SimulatedScan:
    """``vertices`` (n, 3) float64 in the scan unit and frame; ``triangles`` (m, 3); ``truth`` a dict of
    ground truth (see module docstring); ``labels`` (n,) int16 what each vertex sees (``PARTS`` index,
    or 100 hair, 101 body, 102 occluder, 103 box)."""

    vertices: np.ndarray
    triangles: np.ndarray
    labels: np.ndarray
    truth: dict


def _model_to_camera(x: np.ndarray, distance_mm: float) -> np.ndarray:
    return np.asarray(x, np.float64) @ MODEL_TO_CAMERA.T + np.array([0.0, 0.0, distance_mm])


def _clutter_geometry(head_model: np.ndarray, tris: np.ndarray, neutral_face: np.ndarray, pose: Pose,
                      settings: ScanSettings, seed: int) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """Model-frame clutter (posed where head-attached): [(vertices, triangles, label)]. ``seed`` fixes the
    shapes (the same in every frame of a sequence)."""
    out = []
    hair_rng, strand_rng, body_rng, occ_rng = (np.random.default_rng([seed, 7, k]) for k in range(4))
    if settings.hair in ("short", "long"):
        v, t = clutter.hair_cap(head_model, tris, skin_vertex_count=HEAD_SKIN_END, rng=hair_rng,
                                long_hair=settings.hair == "long")
        out.append((pose.apply(v), t, _HAIR))
    if settings.hair_strands:
        v, t = clutter.hair_strands(head_model[:PARTS["face"][1]], rng=strand_rng)
        if len(t):
            out.append((pose.apply(v), t, _HAIR))
    if settings.shoulders:
        v, t = clutter.shoulders(neutral_face, rng=body_rng)
        out.append((v, t, _BODY))
    if settings.collar:
        v, t = clutter.collar(neutral_face, rng=body_rng)
        out.append((v, t, _BODY))
    if settings.occluder:
        v, t = clutter.occluder(head_model[:PARTS["face"][1]], rng=occ_rng)
        out.append((pose.apply(v), t, _OCCLUDER))
    return out


def _capture(verts_cam: np.ndarray, tris: np.ndarray, tri_label: np.ndarray, settings: ScanSettings,
             rng: np.random.Generator, *, nose_uv: np.ndarray | None) -> tuple:
    """Rasterise and corrupt: (mesh vertices (n, 3) camera mm, triangles, vertex labels, the visible triangle
    of each pixel before corruption, label image)."""
    cam = settings.camera
    img = rasterize_depth(verts_cam, tris, cam)
    clean = img.depth
    hit = img.triangle >= 0
    label = np.full(clean.shape, -1, np.int64)
    label[hit] = tri_label[img.triangle[hit]]
    z = clean.copy()
    valid = hit.copy()
    # grazing angles: the scanner sees nothing where the surface is nearly parallel to the ray
    p = verts_cam[tris[img.triangle[hit]]]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    ray = pixel_rays(cam)[hit]
    cos = np.abs((n * ray).sum(1)) / (np.linalg.norm(n, axis=1) * np.linalg.norm(ray, axis=1) + 1e-12)
    graze = np.zeros_like(valid)
    graze[hit] = cos < np.cos(np.radians(settings.grazing_limit_deg))
    valid &= ~graze
    if settings.eyes_missing:
        valid &= label != _PART_INDEX["eyeballs"]
    hair = label == _HAIR
    valid &= ~(hair & (rng.random(z.shape) < settings.hair_dropout))
    valid &= rng.random(z.shape) >= settings.speckle
    # hole blobs centred on head pixels
    head_pix = np.argwhere(valid & (label >= 0) & (label < len(PARTS)))
    if settings.holes and len(head_pix):
        ii, jj = np.mgrid[0:z.shape[0], 0:z.shape[1]]
        for _ in range(settings.holes):
            ci, cj = head_pix[int(rng.integers(len(head_pix)))]
            rad = rng.uniform(*settings.hole_radius_px)
            asp, th = rng.uniform(0.4, 1.0), rng.uniform(0, np.pi)
            du, dv = jj - cj, ii - ci
            a = du * np.cos(th) + dv * np.sin(th)
            b = -du * np.sin(th) + dv * np.cos(th)
            valid &= (a / rad) ** 2 + (b / (rad * asp)) ** 2 > 1.0
    if settings.missing_half != "none" and nose_uv is not None:
        jj = np.arange(z.shape[1])[None, :] + 0.5
        side = jj < nose_uv[0] if settings.missing_half == "left" else jj >= nose_uv[0]
        valid &= ~(side & (label >= 0) & (label < len(PARTS)))
    sigma = settings.noise_mm * (np.where(np.isfinite(z), z, 0.0) / settings.distance_mm) ** 2
    sigma = np.where(hair, sigma * settings.hair_noise_factor, sigma)
    z = np.where(valid, z + sigma * rng.standard_normal(z.shape), np.inf)
    verts, faces, pix = depth_to_mesh(z, cam, jump_factor=settings.jump_factor)
    return verts, faces, label.ravel()[pix].astype(np.int16), img.triangle, label


def render_scan(rig: HeadRig, weights: np.ndarray, pose: Pose, settings: ScanSettings, frame: ScannerFrame, *,
                source: HeadSource, rng: np.random.Generator, clutter_seed: int) -> SimulatedScan:
    """One raw scan of ``rig`` with ARKit ``weights`` (53,) in ``pose`` (see module docstring)."""
    head = rig.vertices(weights)
    tris = source.triangles
    posed = pose.apply(head)
    parts = [(posed, tris, None)]
    neutral_face = rig.neutral[:source.face_vertex_count].astype(np.float64)
    parts += _clutter_geometry(head, tris, neutral_face, pose, settings, clutter_seed)
    verts, faces, labels, off = [], [], [], 0
    for v, t, lab in parts:
        verts.append(v)
        faces.append(np.asarray(t, np.int64) + off)
        labels.append(source.triangle_part.astype(np.int64) if lab is None else np.full(len(t), lab))
        off += len(v)
    cam_verts = _model_to_camera(np.concatenate(verts), settings.distance_mm)
    n_face = source.face_vertex_count
    gt_cam = cam_verts[:n_face]
    nose = project(gt_cam[source.landmarks[30:31]], settings.camera)[0]
    all_tris = np.concatenate(faces)
    mesh_cam, mesh_tris, mesh_labels, tri_img, label = _capture(cam_verts, all_tris, np.concatenate(labels),
                                                                settings, rng, nose_uv=nose)
    visible = _visible(gt_cam, mesh_cam, settings.camera, cam_verts[all_tris[np.maximum(tri_img, 0)]], label)
    r_pose = pose.rotation()
    m = frame.axes @ MODEL_TO_CAMERA @ r_pose
    c_cam = _model_to_camera((NECK_PIVOT_MM - NECK_PIVOT_MM @ r_pose.T + pose.translation_mm)[None],
                             settings.distance_mm)[0]
    c = frame.camera_to_scan_mm(c_cam)
    gt_mm = frame.camera_to_scan_mm(gt_cam)
    truth = {
        "vertices_mm": gt_mm, "visible": visible, "unit": frame.unit, "mm_per_unit": frame.mm_per_unit,
        "identity_id": rig.identity_id, "identity_code": rig.identity_code, "arkit_weights": np.asarray(weights),
        "arkit_names": np.array(rig.unit_names), "angles_deg": np.asarray(pose.angles_deg, np.float64),
        "head_translation_mm": np.asarray(pose.translation_mm, np.float64), "model_to_scan_rotation": m,
        "model_to_scan_translation_mm": c, "frame_name": frame.name, "frame_axes": frame.axes,
        "frame_translation_mm": frame.translation_mm, "noise_mm": settings.noise_mm,
        "settings_json": json.dumps(settings.as_dict()),
    }
    return SimulatedScan(vertices=frame.to_file_units(frame.camera_to_scan_mm(mesh_cam)), triangles=mesh_tris,
                         labels=mesh_labels, truth=truth)


def _visible(gt_cam: np.ndarray, mesh_cam: np.ndarray, cam: PinholeCamera, pixel_tri: np.ndarray,
             label: np.ndarray, tol_mm: float = 0.25) -> np.ndarray:
    """Vertices whose pixel (the one their projection falls in) is in the scan mesh and sees them: it shows
    skin (face or head, not hair, an occluder or an eyeball), and the plane of its visible triangle
    (``pixel_tri`` (H, W, 3, 3) corners) meets the vertex's own ray within ``tol_mm`` of the vertex."""
    uv = project(gt_cam, cam)
    j, i = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
    inside = (i >= 0) & (i < cam.height) & (j >= 0) & (j < cam.width)
    meshed = np.zeros(cam.height * cam.width, bool)
    pts = mesh_cam / mesh_cam[:, 2:3]
    pj = np.floor(pts[:, 0] * cam.fx + cam.cx).astype(np.int64)
    pi = np.floor(pts[:, 1] * cam.fy + cam.cy).astype(np.int64)
    meshed[pi * cam.width + pj] = True
    flat = np.where(inside, i * cam.width + j, 0)
    tri = pixel_tri.reshape(-1, 3, 3)[flat]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ray = gt_cam / np.linalg.norm(gt_cam, axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (nrm * tri[:, 0]).sum(1) / (nrm * ray).sum(1)           # distance along the ray to the plane
    near = np.abs(s - np.linalg.norm(gt_cam, axis=1)) < tol_mm
    skin = np.isin(label.ravel()[flat], [_PART_INDEX["face"], _PART_INDEX["head_neck"]])
    return inside & meshed[flat] & skin & near


def render_geometry_only(parts: list[tuple[np.ndarray, np.ndarray]], settings: ScanSettings, frame: ScannerFrame,
                         rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A scan of arbitrary model-frame geometry (no head, no ground truth): (vertices in file units, triangles)."""
    verts, faces, off = [], [], 0
    for v, t in parts:
        verts.append(v)
        faces.append(np.asarray(t, np.int64) + off)
        off += len(v)
    cam_verts = _model_to_camera(np.concatenate(verts), settings.distance_mm)
    tris = np.concatenate(faces)
    mesh_cam, mesh_tris, _, _, _ = _capture(cam_verts, tris, np.full(len(tris), _BODY), settings, rng, nose_uv=None)
    return frame.to_file_units(frame.camera_to_scan_mm(mesh_cam)), mesh_tris


# --------------------------------------------------------------------------------------------- the set


@dataclass(frozen=True, kw_only=True)
class BenchmarkSetConfig:
    """The benchmark set: ``n_static`` static scans and ``n_sequences`` sequences of ``n_frames`` frames, from
    distinct test-split identities, plus the bad inputs (their half-face sequence has ``bad_sequence_frames``)."""

    seed: int = 0
    n_static: int = 8
    n_sequences: int = 4
    n_frames: int = 40
    bad_sequence_frames: int = 30
    frames: tuple[str, ...] = ("y_up_face_plus_z", "camera_y_down_face_minus_z", "y_up_face_minus_z", "tilted",
                               "z_up_face_minus_y", "y_down_face_plus_z")
    units: tuple[str, ...] = ("mm", "cm")
    fps: tuple[int, ...] = (25, 30, 50, 60)
    trajectories: tuple[str, ...] = ("speech", "emotion", "speech_emotion", "speech")
    max_yaw_deg: float = 30.0
    max_pitch_deg: float = 20.0
    max_roll_deg: float = 15.0
    ascii_every: int = 4            # every ascii_every-th static scan is written as ASCII PLY

    @staticmethod
    def small(seed: int = 0) -> "BenchmarkSetConfig":
        return BenchmarkSetConfig(seed=seed, n_static=2, n_sequences=1, n_frames=12, bad_sequence_frames=10)


def set_key(config: BenchmarkSetConfig) -> str:
    """Cache key of a set: its config and the simulator version."""
    blob = json.dumps({"v": SIMULATOR_VERSION, **asdict(config)}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def _static_weights(rng: np.random.Generator, names, k: int) -> tuple[np.ndarray, str]:
    from ..corpus.expressions import EMOTION_RECIPES, recipe_weights
    from ..corpus.visemes import VISEME_RECIPES

    if k % 8 == 0:
        return np.zeros(len(names)), "neutral"
    if rng.random() < 0.5:
        e = list(EMOTION_RECIPES)[int(rng.integers(len(EMOTION_RECIPES)))]
        s = float(rng.uniform(0.4, 1.0))
        return recipe_weights(EMOTION_RECIPES[e], names, scale=s), f"{e}@{s:.2f}"
    v = list(VISEME_RECIPES)[int(rng.integers(len(VISEME_RECIPES)))]
    e = list(EMOTION_RECIPES)[int(rng.integers(len(EMOTION_RECIPES)))]
    w = recipe_weights(VISEME_RECIPES[v], names) + recipe_weights(EMOTION_RECIPES[e], names, scale=0.4)
    return np.clip(w, 0, 1), f"viseme {v} + {e}@0.40"


def _random_settings(rng: np.random.Generator, **over) -> ScanSettings:
    hair = ("none", "short", "long")[int(rng.integers(3))]
    s = ScanSettings(distance_mm=float(rng.uniform(550, 700)), noise_mm=float(rng.uniform(0.1, 0.35)), hair=hair,
                     hair_strands=bool(rng.random() < 0.4), shoulders=bool(rng.random() < 0.8),
                     collar=bool(rng.random() < 0.6), holes=int(rng.integers(0, 5)),
                     eyes_missing=bool(rng.random() < 0.7))
    return replace(s, **over)


def _write_truth(path: Path, truth: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **truth)


def _stack_truth(truths: list[dict], **extra) -> dict:
    out = {}
    for k, v in truths[0].items():
        if isinstance(v, np.ndarray) and k not in ("arkit_names", "identity_code", "frame_axes",
                                                   "frame_translation_mm"):
            out[k] = np.stack([t[k] for t in truths])
        elif k == "noise_mm":
            out[k] = np.array([t[k] for t in truths])
        else:
            out[k] = v
    out.update(extra)
    return out


def _sequence(source: HeadSource, rig: HeadRig, out_dir: Path, *, n_frames: int, fps: int, kind: str,
              settings: ScanSettings, frame: ScannerFrame, rng: np.random.Generator, clutter_seed: int,
              half_missing_frame: int | None = None, base_deg=(0.0, 0.0, 0.0)) -> dict:
    names = list(rig.unit_names)
    w = sequence_weights(kind, n_frames, fps, names=names, rng=rng)
    motion = head_motion(n_frames, fps, rng=rng, base_deg=base_deg)
    truths, counts = [], []
    for f in range(n_frames):
        s = settings
        if half_missing_frame is not None and f == half_missing_frame:
            s = replace(settings, missing_half="left")
        s = replace(s, noise_mm=float(settings.noise_mm * rng.uniform(0.9, 1.1)))
        scan = render_scan(rig, w[f], Pose(motion.angles_deg[f], motion.translation_mm[f]), s, frame, source=source,
                           rng=rng, clutter_seed=clutter_seed)
        write_ply(out_dir / f"frame_{f:04d}.ply", scan.vertices, scan.triangles, binary=True)
        truths.append(scan.truth)
        counts.append(len(scan.vertices))
    truth = _stack_truth(truths, fps=fps, frame_names=np.array([f"frame_{f:04d}" for f in range(n_frames)]),
                         half_missing_frames=np.array([] if half_missing_frame is None else [half_missing_frame]))
    _write_truth(out_dir.with_suffix(".npz"), truth)
    return {"frames": n_frames, "fps": fps, "trajectory": kind, "vertex_count_median": int(np.median(counts))}


def build_set(out: Path, config: BenchmarkSetConfig, *, source: HeadSource | None = None,
              log=print) -> dict:
    """Write the benchmark set under ``out`` (see module docstring); returns the manifest (also written to
    ``out/manifest.json``, last, so a set with a manifest is complete)."""
    t0 = time.time()
    out = Path(out)
    source = source or HeadSource()
    rng = np.random.default_rng([config.seed, 25])
    ids = rng.permutation(source.test_identity_ids())
    need = config.n_static + config.n_sequences + 2
    if need > len(ids):
        ids = np.resize(ids, need)
    names = list(source.unit_names)
    items = []
    for k in range(config.n_static):
        rig = source.rig(ids[k])
        frame = frame_preset(config.frames[k % len(config.frames)], unit=config.units[k % len(config.units)], rng=rng)
        w, expr = _static_weights(rng, names, k)
        pose = Pose(np.array([rng.uniform(-config.max_yaw_deg, config.max_yaw_deg),
                              rng.uniform(-config.max_pitch_deg, config.max_pitch_deg),
                              rng.uniform(-config.max_roll_deg, config.max_roll_deg)]), rng.uniform(-20, 20, 3))
        settings = _random_settings(rng, occluder=bool(k % 4 == 3))
        scan = render_scan(rig, w, pose, settings, frame, source=source, rng=rng, clutter_seed=config.seed * 1000 + k)
        name = f"static_{k:02d}"
        binary = not (config.ascii_every and k % config.ascii_every == config.ascii_every - 1)
        write_ply(out / "static" / f"{name}.ply", scan.vertices, scan.triangles, binary=binary)
        _write_truth(out / "static" / f"{name}.npz", scan.truth)
        items.append({"name": name, "kind": "static", "path": f"static/{name}.ply", "truth": f"static/{name}.npz",
                      "identity_id": int(rig.identity_id), "frame": frame.name, "unit": frame.unit,
                      "expression": expr, "angles_deg": [round(float(a), 2) for a in pose.angles_deg],
                      "ply": "binary" if binary else "ascii", "vertex_count": int(len(scan.vertices)),
                      "settings": settings.as_dict()})
        log(f"  static {name}: {len(scan.vertices)} vertices, {frame.name}, {frame.unit}, {expr}")
    for k in range(config.n_sequences):
        rig = source.rig(ids[config.n_static + k])
        frame = frame_preset(config.frames[(k + 1) % len(config.frames)], unit=config.units[(k + 1) % len(config.units)],
                             rng=rng)
        settings = _random_settings(rng, hair_strands=False, occluder=False)
        name = f"seq_{k:02d}"
        base = (float(rng.uniform(-15, 15)), float(rng.uniform(-8, 8)), float(rng.uniform(-5, 5)))
        info = _sequence(source, rig, out / "sequences" / name, n_frames=config.n_frames,
                         fps=config.fps[k % len(config.fps)], kind=config.trajectories[k % len(config.trajectories)],
                         settings=settings, frame=frame, rng=rng, clutter_seed=config.seed * 1000 + 100 + k,
                         base_deg=base)
        items.append({"name": name, "kind": "sequence", "path": f"sequences/{name}", "truth": f"sequences/{name}.npz",
                      "identity_id": int(rig.identity_id), "frame": frame.name, "unit": frame.unit, **info,
                      "settings": settings.as_dict()})
        log(f"  sequence {name}: {info}")
    items += _bad_cases(out, config, source, rng, ids[config.n_static + config.n_sequences:])
    manifest = {"simulator_version": SIMULATOR_VERSION, "key": set_key(config), "config": asdict(config),
                "ict_fingerprint": source.ict.fingerprint, "identities": "test split (corpus.split, never trained on)",
                "seconds": round(time.time() - t0, 1), "items": items}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


def _bad_cases(out: Path, config: BenchmarkSetConfig, source: HeadSource, rng: np.random.Generator, ids) -> list[dict]:
    bad = out / "bad"
    items = []
    rig = source.rig(ids[0])
    face = rig.neutral[:source.face_vertex_count].astype(np.float64)
    settings = ScanSettings(hair="none", holes=0)
    frame = frame_preset("y_up_face_plus_z", unit="mm", rng=rng)
    # a torso without a head, and a box
    sh = clutter.shoulders(face, rng=np.random.default_rng([config.seed, 31]))
    co = clutter.collar(face, rng=np.random.default_rng([config.seed, 32]))
    v, t = render_geometry_only([sh, co], settings, frame, rng)
    write_ply(bad / "no_face_torso.ply", v, t)
    items.append({"name": "no_face_torso", "kind": "bad", "case": "no_face", "path": "bad/no_face_torso.ply",
                  "expect": "error", "vertex_count": int(len(v))})
    bx = clutter.box((0.0, -20.0, -40.0), (180.0, 220.0, 160.0), rotation=rotation_matrix(yaw_deg=25, pitch_deg=10))
    v, t = render_geometry_only([bx, sh], settings, frame, rng)
    write_ply(bad / "no_face_box.ply", v, t)
    items.append({"name": "no_face_box", "kind": "bad", "case": "no_face", "path": "bad/no_face_box.ply",
                  "expect": "error", "vertex_count": int(len(v))})
    # a good scan in metres (auto units must detect it or refuse it clearly)
    frame_m = frame_preset("y_up_face_plus_z", unit="m", rng=rng)
    pose = Pose(np.array([12.0, -6.0, 4.0]), np.zeros(3))
    w, expr = _static_weights(rng, list(source.unit_names), 1)
    scan = render_scan(rig, w, pose, ScanSettings(), frame_m, source=source, rng=rng, clutter_seed=config.seed * 1000 + 900)
    write_ply(bad / "metres.ply", scan.vertices, scan.triangles)
    _write_truth(bad / "metres.npz", scan.truth)
    items.append({"name": "metres", "kind": "bad", "case": "metres", "path": "bad/metres.ply", "truth": "bad/metres.npz",
                  "expect": "correct_or_error", "unit": "m", "expression": expr})
    # empty and truncated files
    (bad / "empty.ply").write_bytes(b"")
    items.append({"name": "empty", "kind": "bad", "case": "empty", "path": "bad/empty.ply", "expect": "error"})
    tmp = bad / "truncated.full.tmp"
    write_ply(tmp, scan.vertices * 1000.0, scan.triangles)
    data = tmp.read_bytes()
    tmp.unlink()
    (bad / "truncated.ply").write_bytes(data[:int(len(data) * 0.4)])
    items.append({"name": "truncated", "kind": "bad", "case": "truncated", "path": "bad/truncated.ply", "expect": "error"})
    # a sequence with one frame whose left half is missing
    rig2 = source.rig(ids[1] if len(ids) > 1 else ids[0])
    n = config.bad_sequence_frames
    info = _sequence(source, rig2, bad / "half_face", n_frames=n, fps=30, kind="speech", settings=ScanSettings(),
                     frame=frame_preset("y_up_face_plus_z", unit="mm", rng=rng), rng=rng,
                     clutter_seed=config.seed * 1000 + 950, half_missing_frame=n // 2)
    items.append({"name": "half_face", "kind": "bad", "case": "half_face", "path": "bad/half_face",
                  "truth": "bad/half_face.npz", "expect": "flagged_or_correct", "half_missing_frame": n // 2, **info})
    return items


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mien_training.scans.simulate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="folder to write the set into")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--small", action="store_true", help="2 static scans, 1 sequence of 12 frames, the bad inputs")
    ap.add_argument("--static", type=int, default=None, help="number of static scans (default 8)")
    ap.add_argument("--sequences", type=int, default=None, help="number of sequences (default 4)")
    ap.add_argument("--frames", type=int, default=None, help="frames per sequence (default 40)")
    a = ap.parse_args(argv)
    cfg = BenchmarkSetConfig.small(a.seed) if a.small else BenchmarkSetConfig(seed=a.seed)
    over = {k: v for k, v in (("n_static", a.static), ("n_sequences", a.sequences), ("n_frames", a.frames)) if v is not None}
    cfg = replace(cfg, **over)
    m = build_set(a.out, cfg)
    print(json.dumps({"out": str(a.out), "key": m["key"], "items": len(m["items"]), "seconds": m["seconds"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
