"""Registration metrics (``evaluation.registration_metrics``) against brute force and closed forms; the
benchmark harness end to end with a stand-in CLI; and the real ``mien register`` on the small set where
the release binary and the bundle exist."""

from __future__ import annotations

import json
import os
import stat
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mien_training.evaluation.registration_metrics import (STABLE_LANDMARKS, closest_point_on_triangles, jitter,
                                                           landmark_error, per_vertex_error,
                                                           point_to_mesh_distance, summarize)

REPO = Path(__file__).resolve().parents[2]


def _brute(points, v, t):
    out = []
    for p in points:
        q = np.repeat(p[None], len(t), 0)
        out.append(np.linalg.norm(closest_point_on_triangles(q, v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]) - q, axis=1).min())
    return np.array(out)


def test_closest_point_on_a_triangle_regions():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    cases = {(0.2, 0.2, 3.0): (0.2, 0.2, 0), (-1.0, -1.0, 0): (0, 0, 0), (2.0, -0.5, 1): (1, 0, 0),
             (0.5, -2.0, 0): (0.5, 0, 0), (-3.0, 0.5, 0): (0, 0.5, 0), (1.0, 1.0, 0): (0.5, 0.5, 0)}
    p = np.array(list(cases), float)
    got = closest_point_on_triangles(p, *(np.repeat(x[None], len(p), 0) for x in (a, b, c)))
    assert np.allclose(got, np.array(list(cases.values()), float))
    # a degenerate triangle (a segment) still gives a point of it
    d = closest_point_on_triangles(np.array([[0.5, 1.0, 0]]), a[None], b[None], b[None])
    assert np.isfinite(d).all()


def test_point_to_mesh_distance_is_exact():
    rng = np.random.default_rng(0)
    # a wavy grid with some long, thin triangles
    xs, ys = np.meshgrid(np.linspace(-20, 20, 30) ** 3 / 400, np.linspace(-20, 20, 25))
    v = np.stack([xs.ravel(), ys.ravel(), 2 * np.sin(xs.ravel() / 3) * np.cos(ys.ravel() / 4)], 1)
    r, c = np.meshgrid(np.arange(24), np.arange(29), indexing="ij")
    a = (r * 30 + c).ravel()
    t = np.concatenate([np.stack([a, a + 1, a + 31], 1), np.stack([a, a + 31, a + 30], 1)])
    pts = rng.uniform([-25, -25, -6], [25, 25, 6], size=(300, 3))
    assert np.allclose(point_to_mesh_distance(pts, v, t), _brute(pts, v, t), atol=1e-9)
    assert np.allclose(point_to_mesh_distance(v[::7], v, t), 0.0, atol=1e-9)
    assert np.isinf(point_to_mesh_distance(pts[:3], v, t[:0])).all()


def test_errors_landmarks_and_jitter():
    rng = np.random.default_rng(1)
    gt = rng.normal(size=(5, 9409, 3)) * 50
    off = np.zeros(3)
    off[0] = 2.0
    assert np.allclose(per_vertex_error(gt + off, gt), 2.0)
    assert per_vertex_error(gt, gt).shape == (5, 6706)
    lm = np.arange(68) * 10
    e = landmark_error(gt[0] + off, gt[0], lm, subset=STABLE_LANDMARKS)
    assert e.shape == (11,) and np.allclose(e, 2.0)
    # an error growing linearly in time (a drift) has no jitter; a constant one neither
    drift = gt + np.arange(5)[:, None, None] * np.array([0.3, 0, 0])
    assert jitter(drift, gt) == pytest.approx(0.0, abs=1e-9)
    assert jitter(gt + 1.0, gt) == pytest.approx(0.0, abs=1e-9)
    # +-a alternating: |a - 2(-a) + a| = 4a
    alt = gt + ((-1.0) ** np.arange(5))[:, None, None] * np.array([0.0, 0.25, 0])
    assert jitter(alt, gt) == pytest.approx(1.0)
    assert np.isnan(jitter(gt[:2], gt[:2]))
    s = summarize([1.0, 2.0, np.nan, 3.0])
    assert s["median"] == 2.0 and s["n"] == 3


FAKE_CLI = textwrap.dedent('''\
    #!{python}
    """A stand-in for `mien register` that answers with the ground truth plus noise (harness test only)."""
    import json, sys
    from pathlib import Path
    import numpy as np
    sys.path.insert(0, {training!r})
    from mien_training.scans.ply import read_ply, write_ply, PlyError
    a = sys.argv[1:]
    if a[:1] == ["--version"]:
        print("fake 0"); sys.exit(0)
    if a[:1] != ["register"]:
        sys.exit(2)
    if "--help" in a:
        print("Usage: mien register INPUT... --out DIR [--method M]"); sys.exit(0)
    a = a[1:]
    out = Path(a[a.index("--out") + 1])
    method = a[a.index("--method") + 1] if "--method" in a else "full"
    inputs = [Path(x) for i, x in enumerate(a) if not x.startswith("--") and (i == 0 or not a[i - 1].startswith("--"))]
    sigma = {{"full": 0.2, "static": 0.3, "encoder": 1.5, "no-refine": 0.5}}[method]
    rng = np.random.default_rng(0)
    frames = []
    for inp in inputs:
        files = sorted(inp.glob("*.ply")) if inp.is_dir() else [inp]
        truth = inp.with_suffix(".npz")
        for k, f in enumerate(files):
            try:
                read_ply(f)
            except PlyError as e:
                print(f"error: {{f.name}}: {{e}}", file=sys.stderr); sys.exit(1)
            if not truth.is_file():
                print(f"error: {{f.name}}: no face found", file=sys.stderr); sys.exit(1)
            gt = np.load(truth)["vertices_mm"]
            gt = gt[k] if gt.ndim == 3 else gt
            write_ply(out / f"{{f.stem}}.ply", gt + rng.normal(0, sigma, gt.shape), None)
            frames.append({{"name": f.stem, "status": "ok", "quality": {{"median_scan_distance_mm": 0.1,
                           "matched_fraction": 0.9}}, "seconds": 0.01}})
    (out / "registration.json").write_text(json.dumps({{"frames": frames, "identity": [0.0]}}))
''')


def test_benchmark_harness_with_a_stand_in_cli(tmp_path, ict_path):
    """The whole benchmark (set, runs, metrics, report) with a fake CLI that returns truth + noise: errors
    match the noise it adds, the scan distance is near the truth floor, and the bad inputs are judged."""
    from mien_training.evaluation.registration_benchmark import BenchmarkConfig, run_benchmark
    from mien_training.scans.simulate import BenchmarkSetConfig

    fake = tmp_path / "mien"
    fake.write_text(FAKE_CLI.format(python=sys.executable, training=str(REPO / "training")))
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    cfg = BenchmarkConfig(mien=fake, root=tmp_path / "root", out=tmp_path / "registration.md",
                          set_config=BenchmarkSetConfig(seed=2, n_static=1, n_sequences=1, n_frames=4,
                                                        bad_sequence_frames=3))
    data = run_benchmark(cfg, log=lambda *_: None)
    full = data["methods"]["full"]["all"]
    # |N(0, 0.2^2 I)| in 3-D has median ~ 1.538 * 0.2
    assert full["vertex_error_mm"]["median"] == pytest.approx(1.538 * 0.2, rel=0.05)
    assert data["methods"]["encoder"]["all"]["vertex_error_mm"]["median"] == pytest.approx(1.538 * 1.5, rel=0.05)
    assert full["failed"] == 0 and full["lost_sequences"] == 0 and full["frames"] == 5
    assert full["scan_distance_mm"]["median"] > full["truth_scan_distance_mm"]["median"]
    assert np.isfinite(full["jitter_mm"]) and full["jitter_mm"] < data["methods"]["static"]["all"]["jitter_mm"]
    bad = {b["case"]: b for b in data["bad_inputs"]}
    assert bad["empty"]["exit"] == 1 and bad["empty"]["verdict"] == "pass" and "empty" in bad["empty"]["message"]
    assert bad["truncated"]["verdict"] == "pass" and bad["no_face_box"]["verdict"] == "pass"
    assert bad["metres"]["verdict"] == "pass" and bad["metres"]["correct"]
    assert bad["half_face"]["verdict"] == "pass"
    md = (tmp_path / "registration.md").read_text()
    assert "| full |" in md and "Bad inputs" in md
    assert json.loads((tmp_path / "registration.json").read_text())["goal_check"]["no_sequence_lost"] is True


def _release_binary() -> Path:
    return Path(os.environ.get("MIEN_BIN", REPO / "target" / "release" / "mien"))


def test_small_benchmark_with_the_release_cli(tmp_path, ict_path):
    """`--small` against the real CLI (a few minutes); skipped where the release binary or the bundle is
    absent (CI builds debug binaries only) or `mien register` is not usable yet."""
    from mien_training.evaluation.registration_benchmark import BenchmarkConfig, probe_cli, run_benchmark

    mien = _release_binary()
    if not (REPO / "assets" / "models" / "ict-mae" / "manifest.json").is_file():
        pytest.skip("bundle assets/models/ict-mae absent")
    ok, why = probe_cli(mien)
    if not ok:
        pytest.skip(f"{why} (build it with `cargo build --release -p mien-app`, or set MIEN_BIN)")
    cfg = BenchmarkConfig(mien=mien, small=True, out=tmp_path / "registration_small.md")
    data = run_benchmark(cfg, log=lambda *_: None)
    full = data["methods"]["full"]["all"]
    assert full["frames"] == 14 and full["lost_sequences"] == 0
    assert all(b["crashed"] is False for b in data["bad_inputs"])
    assert np.isfinite(full["vertex_error_mm"]["median"])
