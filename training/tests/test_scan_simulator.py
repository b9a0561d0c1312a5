"""The scan simulator (``mien_training.scans``): PLY, frames, camera, trajectories, and the ground truth's
invariants (on the scan surface where visible, units, rigid frames, determinism by seed)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mien_training.evaluation.registration_metrics import point_to_mesh_distance
from mien_training.scans.depth_camera import PinholeCamera, depth_to_mesh, rasterize_depth
from mien_training.scans.ply import PlyError, read_ply, write_ply
from mien_training.scans.scanner_frames import FRAME_PRESETS, UNITS_MM, frame_preset, is_rotation
from mien_training.scans.trajectories import TRAJECTORY_KINDS, head_motion, sequence_weights


# ---------------------------------------------------------------------------------- no ICT needed


@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip(tmp_path, binary):
    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 3)) * 100
    t = rng.integers(0, 50, size=(30, 3))
    write_ply(tmp_path / "a.ply", v, t, binary=binary, comment="test")
    v2, t2 = read_ply(tmp_path / "a.ply")
    assert np.allclose(v2, v, rtol=1e-5, atol=1e-3) and (t2 == t).all()


def test_ply_rejects_empty_and_truncated_files(tmp_path):
    (tmp_path / "e.ply").write_bytes(b"")
    with pytest.raises(PlyError):
        read_ply(tmp_path / "e.ply")
    write_ply(tmp_path / "a.ply", np.zeros((100, 3)), np.zeros((50, 3), np.int64))
    data = (tmp_path / "a.ply").read_bytes()
    (tmp_path / "t.ply").write_bytes(data[: len(data) // 2])
    with pytest.raises(PlyError):
        read_ply(tmp_path / "t.ply")


def test_scanner_frames_are_right_handed_rotations():
    rng = np.random.default_rng(1)
    for name in [*FRAME_PRESETS, "tilted"]:
        for _ in range(3):
            f = frame_preset(name, rng=rng)
            assert is_rotation(f.axes), name
    assert UNITS_MM == {"m": 1000.0, "cm": 10.0, "mm": 1.0}
    # the conventions say what they claim: where the face looks and which way is up, in scan axes
    face_dir_cam, up_cam = np.array([0.0, 0, -1]), np.array([0.0, -1, 0])
    expect = {"camera_y_down_face_minus_z": ([0, 0, -1], [0, -1, 0]), "y_up_face_plus_z": ([0, 0, 1], [0, 1, 0]),
              "y_up_face_minus_z": ([0, 0, -1], [0, 1, 0]), "y_down_face_plus_z": ([0, 0, 1], [0, -1, 0]),
              "z_up_face_minus_y": ([0, -1, 0], [0, 0, 1])}
    for name, (face, up) in expect.items():
        a = FRAME_PRESETS[name]
        assert np.allclose(a @ face_dir_cam, face) and np.allclose(a @ up_cam, up), name


def test_rasterizer_and_grid_mesh_on_two_planes():
    cam = PinholeCamera(width=40, height=30, fx=50, fy=50, cx=20, cy=15)
    # a near plane (z = 500) on the left half and a far one (z = 700) everywhere
    def plane(z, x0, x1):
        xs, ys = np.meshgrid(np.linspace(x0, x1, 5), np.linspace(-400, 400, 5))
        v = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)], 1)
        r, c = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
        a = (r * 5 + c).ravel()
        return v, np.concatenate([np.stack([a, a + 1, a + 6], 1), np.stack([a, a + 6, a + 5], 1)])
    v1, t1 = plane(500.0, -600, 0)
    v2, t2 = plane(700.0, -900, 900)
    img = rasterize_depth(np.concatenate([v1, v2]), np.concatenate([t1, t2 + len(v1)]), cam)
    left = img.depth[:, :19]
    right = img.depth[:, 21:]
    assert np.allclose(left, 500.0) and np.allclose(right, 700.0)
    pts, tris, pix = depth_to_mesh(img.depth, cam)
    z = pts[tris][:, :, 2]
    assert (z.max(1) - z.min(1) < 1e-6).all()          # no triangle spans the discontinuity
    assert len(pts) == cam.width * cam.height          # every pixel is used by a triangle here


def test_trajectories_are_smooth_and_bounded():
    from mien_training.corpus.expressions import EMOTION_RECIPES
    from mien_training.corpus.visemes import VISEME_RECIPES

    recipes = [*EMOTION_RECIPES.values(), *VISEME_RECIPES.values()]
    names = sorted({n for r in recipes for n in r} | {"eyeBlink_L", "eyeBlink_R"})
    for kind in TRAJECTORY_KINDS:
        w = sequence_weights(kind, 60, 30, names=names, rng=np.random.default_rng(2))
        assert w.shape == (60, len(names)) and w.min() >= 0 and w.max() <= 1 and w.max() > 0.2
    m = head_motion(120, 60, rng=np.random.default_rng(3), base_deg=(25.0, 0, 0), max_deg=30.0)
    assert np.abs(m.angles_deg).max() <= 30.0
    acc = np.abs(np.diff(m.angles_deg, 2, axis=0)).max()
    assert acc < 0.2                                    # degrees per frame^2 at 60 fps: smooth


# ------------------------------------------------------------------------------------- with ICT


@pytest.fixture(scope="module")
def source(ict_path):
    from mien_training.config import CorpusConfig
    from mien_training.scans.heads import HeadSource

    return HeadSource(CorpusConfig(ict_path=ict_path))


def _scan(source, *, seed=0, unit="mm", frame="tilted", **settings):
    from mien_training.scans.simulate import Pose, ScanSettings, render_scan

    rig = source.rig(source.test_identity_ids()[0])
    w = np.zeros(len(source.unit_names))
    w[source.unit_names.index("jawOpen")] = 0.3
    w[source.unit_names.index("mouthSmile_L")] = 0.6
    pose = Pose(np.array([18.0, -7.0, 5.0]), np.array([3.0, -2.0, 4.0]))
    fr = frame_preset(frame, unit=unit, rng=np.random.default_rng(5))
    return rig, w, render_scan(rig, w, pose, ScanSettings(**settings), fr, source=source,
                               rng=np.random.default_rng(seed), clutter_seed=11)


def _boundary_distance(v, t, points):
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    u, cnt = np.unique(e, axis=0, return_counts=True)
    return cKDTree(v[np.unique(u[cnt == 1])]).query(points)[0]


@pytest.mark.parametrize("noise", [0.0, 0.3])
def test_ground_truth_lies_on_the_scan_where_visible(source, noise):
    _, _, s = _scan(source, noise_mm=noise)
    mm = s.vertices * s.truth["mm_per_unit"]
    gt = s.truth["vertices_mm"]
    assert 20_000 <= len(s.vertices) <= 45_000
    vis = s.truth["visible"]
    assert 0.3 < vis[:6706].mean() < 0.95
    inner = vis & (_boundary_distance(mm, s.triangles, gt) > 3.0)   # away from holes and cuts
    d = point_to_mesh_distance(gt[inner], mm, s.triangles)
    assert np.median(d) < 0.05 + 0.8 * noise
    assert np.percentile(d, 95) < 0.3 + 2.5 * noise
    # invisible vertices are, as a whole, off the scan (occluded or dropped)
    assert np.median(point_to_mesh_distance(gt[~vis][::10], mm, s.triangles)) > np.median(d)


def test_units_scale_the_file_and_not_the_truth(source):
    _, _, a = _scan(source, unit="mm")
    _, _, b = _scan(source, unit="m")
    _, _, c = _scan(source, unit="cm")
    assert np.allclose(b.vertices * 1000.0, a.vertices) and np.allclose(c.vertices * 10.0, a.vertices)
    assert np.array_equal(a.truth["vertices_mm"], b.truth["vertices_mm"])
    assert b.truth["unit"] == "m" and b.truth["mm_per_unit"] == 1000.0


def test_truth_is_a_rigid_image_of_the_model_face(source):
    rig, w, s = _scan(source, frame="z_up_face_minus_y", unit="cm")
    r, t = s.truth["model_to_scan_rotation"], s.truth["model_to_scan_translation_mm"]
    assert is_rotation(r)
    model = rig.vertices(w)[: source.face_vertex_count]
    assert np.allclose(model @ r.T + t, s.truth["vertices_mm"], atol=1e-6)
    # z up: the head's up (model +y) points mostly along scan +z
    assert (r @ np.array([0.0, 1, 0]))[2] > 0.8


def test_determinism_by_seed(source):
    _, _, a = _scan(source, seed=3)
    _, _, b = _scan(source, seed=3)
    _, _, c = _scan(source, seed=4)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.triangles, b.triangles)
    assert len(a.vertices) != len(c.vertices) or not np.array_equal(a.vertices, c.vertices)


def test_half_face_missing_removes_one_side(source):
    from mien_training.scans.depth_camera import project

    _, _, full = _scan(source, frame="camera_y_down_face_minus_z", holes=0)
    _, _, half = _scan(source, frame="camera_y_down_face_minus_z", holes=0, missing_half="left")
    cam = PinholeCamera.for_footprint(width=256, height=320, footprint_mm=1.1, distance_mm=600.0)
    u = project(full.truth["vertices_mm"], cam)[:, 0]
    nose_u = u[source.landmarks[30]]
    left = np.arange(source.face_vertex_count)[u < nose_u - 5]
    assert full.truth["visible"][left].mean() > 0.3
    assert half.truth["visible"][left].mean() < 0.02
    assert len(half.vertices) < len(full.vertices)


def test_small_set_layout_and_reuse(tmp_path, source):
    from mien_training.scans.simulate import BenchmarkSetConfig, build_set

    cfg = BenchmarkSetConfig(seed=1, n_static=1, n_sequences=1, n_frames=3, bad_sequence_frames=3)
    m = build_set(tmp_path / "set", cfg, source=source, log=lambda *_: None)
    root = tmp_path / "set"
    kinds = {it["name"]: it for it in m["items"]}
    assert {"static_00", "seq_00", "no_face_torso", "no_face_box", "metres", "empty", "truncated",
            "half_face"} <= set(kinds)
    assert (root / "static" / "static_00.ply").is_file() and (root / "static" / "static_00.npz").is_file()
    frames = sorted((root / "sequences" / "seq_00").glob("*.ply"))
    assert [f.name for f in frames] == ["frame_0000.ply", "frame_0001.ply", "frame_0002.ply"]
    with np.load(root / "sequences" / "seq_00.npz") as z:
        assert z["vertices_mm"].shape == (3, 9409, 3) and z["arkit_weights"].shape == (3, 53)
        assert int(z["identity_id"]) in set(source.test_identity_ids().tolist())
    assert (root / "bad" / "empty.ply").stat().st_size == 0
    with pytest.raises(PlyError):
        read_ply(root / "bad" / "truncated.ply")
    v, _ = read_ply(root / "bad" / "metres.ply")
    assert np.abs(v).max() < 2.0                        # metres: numbers of a metre or less
    with np.load(root / "bad" / "half_face.npz") as z:
        k = int(z["half_missing_frames"][0])
        vis = z["visible"][:, :6706].mean(axis=1)
        assert vis[k] < 0.75 * np.delete(vis, k).mean()
