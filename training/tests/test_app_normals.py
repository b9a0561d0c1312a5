"""The evaluation of what ``mien normals`` writes (``evaluation/app_normals.py``): reading its PNGs back, the
metric plumbing with coverage on a tiny synthetic case, the face-oval polygon of the Python twin, and -- where
the binary, ONNX Runtime's library, the MediaPipe models and the Yale B crops exist, else skipped -- the app on
two validation images."""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from mien_training.evaluation.app_normals import (AppOutputError, read_app_output, read_normal_png, read_png,
                                                  score_outputs)
from mien_training.evaluation.normal_metrics import NO_PREDICTION_DEG
from mien_training.normals.predict import polygon_mask

REPO = Path(__file__).resolve().parents[2]


def _png(path: Path, values: np.ndarray, *, filters=(0, 1, 2, 3, 4)) -> None:
    """Writes grey (H, W) or RGB (H, W, 3) uint8/uint16 as a PNG, cycling the rows through ``filters``."""
    depth = 16 if values.dtype == np.uint16 else 8
    colour = 2 if values.ndim == 3 else 0
    h, w = values.shape[:2]
    if depth == 16:
        raw = values.astype(">u2").tobytes()
    else:
        raw = values.astype(np.uint8).tobytes()
    bpp = (3 if colour == 2 else 1) * depth // 8
    rows = np.frombuffer(raw, np.uint8).reshape(h, -1).astype(np.int32)
    out = bytearray()
    for j in range(h):
        f = filters[j % len(filters)]
        cur = rows[j]
        up = rows[j - 1] if j else np.zeros_like(cur)
        left = np.concatenate([np.zeros(bpp, np.int32), cur[:-bpp]])
        upleft = np.concatenate([np.zeros(bpp, np.int32), up[:-bpp]])
        if f == 0:
            pred = np.zeros_like(cur)
        elif f == 1:
            pred = left
        elif f == 2:
            pred = up
        elif f == 3:
            pred = (left + up) >> 1
        else:
            p = left + up - upleft
            pa, pb, pc = np.abs(p - left), np.abs(p - up), np.abs(p - upleft)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, upleft))
        out.append(f)
        out += ((cur - pred) & 0xFF).astype(np.uint8).tobytes()

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(bytes(out)))
                     + chunk(b"IEND", b""))


def _write_output(folder: Path, name: str, normals: np.ndarray, mask: np.ndarray) -> None:
    """One output pair as ``mien normals`` writes it (docs/face-normals.md)."""
    codes = np.round((np.clip(normals, -1, 1) + 1) / 2 * 65535).astype(np.uint16)
    codes[~mask] = 0
    _png(folder / f"{name}.png", codes)
    _png(folder / f"{name}_mask.png", np.where(mask, 255, 0).astype(np.uint8))


def test_pngs_of_every_filter_read_back_exactly(tmp_path):
    rng = np.random.default_rng(3)
    rgb16 = rng.integers(0, 65536, size=(9, 7, 3)).astype(np.uint16)
    grey8 = rng.integers(0, 256, size=(6, 11)).astype(np.uint8)
    for f in range(5):
        _png(tmp_path / "a.png", rgb16, filters=(f,))
        assert np.array_equal(read_png(tmp_path / "a.png"), rgb16), f
        _png(tmp_path / "b.png", grey8, filters=(f,))
        assert np.array_equal(read_png(tmp_path / "b.png"), grey8), f
    (tmp_path / "c.png").write_bytes(b"not a png")
    with pytest.raises(AppOutputError):
        read_png(tmp_path / "c.png")


def _tilted(deg: float, shape) -> np.ndarray:
    a = np.radians(deg)
    n = np.zeros((*shape, 3), np.float32)
    n[..., 0], n[..., 2] = np.sin(a), np.cos(a)
    return n


def test_scores_count_empty_face_pixels_as_90_degrees_and_as_lost_coverage(tmp_path):
    shape = (8, 10)
    truth = _tilted(0.0, shape)
    face = np.zeros(shape, bool)
    face[1:7, 1:9] = True                                    # 48 face pixels
    # Image a: the whole picture predicted 10 deg off. Image b: the face's left half 40 deg off, its right
    # half empty (outside the app's mask). Image c: no output at all.
    _write_output(tmp_path, "a", _tilted(10.0, shape), np.ones(shape, bool))
    mask_b = np.zeros(shape, bool)
    mask_b[:, :5] = True
    _write_output(tmp_path, "b", _tilted(40.0, shape), mask_b)
    items = [("a", truth, face), ("b", truth, face), ("c", truth, face)]
    s = score_outputs(items, tmp_path)
    a, b, c = (p["mean_deg"] for p in s.per_image)
    assert a == pytest.approx(10.0, abs=0.01)
    assert b == pytest.approx((24 * 40.0 + 24 * NO_PREDICTION_DEG) / 48, abs=0.01)
    assert c == pytest.approx(NO_PREDICTION_DEG)
    assert s.metrics.mean_deg == pytest.approx((a + b + c) / 3)
    assert s.metrics.std_deg == pytest.approx(np.std([a, b, c]))
    # pooled: 48 pixels under 20 deg (image a) of 144; image b's 40 deg are under none of 20/25/30
    assert s.metrics.percent_under == pytest.approx((100 * 48 / 144,) * 3)
    assert s.coverage_percent == pytest.approx(100 * (48 + 24) / 144)
    assert s.covered_mean_deg == pytest.approx((10.0 + 40.0) / 2, abs=0.01)
    assert s.missing == ["c"]
    assert s.with_output.images == 2 and s.with_output.mean_deg == pytest.approx((a + b) / 2)
    assert [p["coverage_percent"] for p in s.per_image] == pytest.approx([100.0, 50.0, 0.0])


def test_outputs_that_break_the_contract_are_errors(tmp_path):
    shape = (4, 5)
    n = _tilted(5.0, shape)
    codes = np.round((n + 1) / 2 * 65535).astype(np.uint16)   # a normal outside the mask
    _png(tmp_path / "x.png", codes)
    mask = np.zeros(shape, np.uint8)
    mask[1:3, 1:3] = 255
    _png(tmp_path / "x_mask.png", mask)
    with pytest.raises(AppOutputError, match="outside the mask"):
        read_app_output(tmp_path / "x.png", tmp_path / "x_mask.png")
    _write_output(tmp_path, "y", n, mask == 255)
    got, m = read_app_output(tmp_path / "y.png", tmp_path / "y_mask.png")
    assert np.array_equal(m, mask == 255)
    assert np.abs(got[m] - n[m]).max() < 1e-4
    assert (read_normal_png(tmp_path / "y.png")[~m] == 0).all()


def test_polygon_mask_matches_a_brute_force_even_odd_test():
    rng = np.random.default_rng(0)
    shape = (30, 40)
    ys, xs = np.mgrid[0:shape[0], 0:shape[1]] + 0.5
    for _ in range(5):
        k = int(rng.integers(3, 12))
        poly = np.stack([rng.uniform(-5, 45, k), rng.uniform(-5, 35, k)], axis=1)
        inside = np.zeros(shape, bool)
        for a, b in zip(poly, np.roll(poly, -1, axis=0)):
            if a[1] == b[1]:
                continue
            t = (ys - a[1]) / (b[1] - a[1])
            crosses = ((a[1] <= ys) != (b[1] <= ys)) & (a[0] + t * (b[0] - a[0]) <= xs)
            inside ^= crosses
        assert np.array_equal(polygon_mask(poly, shape), inside)
    square = np.array([[10, 5], [20, 5], [20, 15], [10, 15]], float)
    m = polygon_mask(square, shape)
    assert m.sum() == 100 and m[5, 10] and m[14, 19] and not m[15, 10] and not m[5, 20]


def _mien_or_skip() -> Path:
    env = os.environ.get("MIEN_BIN")
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    candidates = [Path(env)] if env else [target / "debug" / "mien", target / "release" / "mien"]
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        pytest.skip(f"no mien binary ({', '.join(map(str, candidates))}; build it with cargo build -p mien-app "
                    "--bin mien, or set MIEN_BIN)")
    if not os.environ.get("ORT_DYLIB_PATH") and not (REPO / "third_party" / "onnxruntime").is_dir():
        pytest.skip("ONNX Runtime's library not found (scripts/setup.sh, or set ORT_DYLIB_PATH)")
    from mien_training.landmarks.mediapipe_onnx import mediapipe_dir

    if not (mediapipe_dir() / "face_landmark.onnx").is_file():
        pytest.skip(f"MediaPipe models not found in {mediapipe_dir()} (scripts/setup.sh)")
    return found


def test_the_app_on_two_validation_images(tmp_path):
    from mien_training.evaluation.app_normals import run_mien, write_inputs
    from mien_training.normals.dataset import YaleNormalsDataset
    from mien_training.normals.yaleb import default_yaleb_path

    mien = _mien_or_skip()
    root = default_yaleb_path()
    if not (root / "yaleB02").is_dir():
        pytest.skip(f"Yale B crops not found at {root}")
    data = YaleNormalsDataset(("yaleB02",), root=root)
    data.items = [i for i in data.items if i.light_id in ("A+000E+00", "A+035E+15")]
    assert len(data.items) == 2
    images = write_inputs(data, tmp_path / "in")
    run_mien(mien, images, tmp_path / "out")
    gt = data.ground_truth("yaleB02")
    s = score_outputs([(p.stem, gt.normals, gt.mask) for p in images], tmp_path / "out")
    assert s.missing == []
    assert s.coverage_percent > 50.0, s.coverage_percent
    assert s.covered_mean_deg < 30.0, s.covered_mean_deg
    assert s.metrics.mean_deg < 45.0, s.metrics.mean_deg


def test_roi_sources_and_region_specs_are_parsed():
    from mien_training.evaluation.app_normals import parse_region, roi_sources

    text = "\n".join([
        "/in/a.png: the face detector found no face; the whole photo was taken as the face",
        "mien: error: /in/c.png: no face found in the photo: the detector found 1 face(s), but the landmark "
        "model did not confirm any (face scores 0.107; 0.5 needed)",
        "mien: error: /in/d.png: no face found in the photo: the face detector found none, and the landmark "
        "model's face score on the whole photo is 0.396 (0.5 needed)",
        "",
        "image                               size  faces   face px   decode   detect  landmark  network",
        "a.png                            168x192  whole     32044      0.6      4.6      17.7     13.9",
        "b.png                            168x192      2     32058      0.6      3.7      15.0     14.6",
        "c.png                        (FAILED)",
        "mean per image                                                 0.6      4.4      19.3     14.9",
        "mien: error: 2 of 4 images failed (the others were written to out): ...",
    ])
    assert roi_sources(text) == {"a": "whole", "b": "detector", "c": "failed: detection not confirmed",
                                 "d": "failed: low face score"}
    assert parse_region("face_oval:0:0.5") == {"polygon": "face_oval", "inside_min_probability": 0.0,
                                                "outside_min_probability": 0.5}
    assert parse_region("face_oval:0.1:-")["outside_min_probability"] is None
    assert parse_region("none:0.5:0.5")["polygon"] == "none"
    for bad in ("hull:0:0.5", "face_oval:0", "face_oval:x:0.5", "face_oval:0:1.5", "face_oval:-:0.5"):
        with pytest.raises(ValueError):
            parse_region(bad)


def test_the_python_twin_shares_the_face_oval_and_defaults_with_the_app():
    """``normals.predict`` mirrors ``crates/mien-photo/src/normal_net.rs``: the same 36 oval landmarks in the
    same order and the same default thresholds (read from the Rust source)."""
    import re as _re

    from mien_training.normals import predict

    src = (REPO / "crates" / "mien-photo" / "src" / "normal_net.rs").read_text()
    oval = _re.search(r"pub const FACE_OVAL: \[usize; 36\] = \[([^\]]*)\]", src)
    assert oval is not None
    assert tuple(int(v) for v in oval.group(1).replace("\n", " ").split(",") if v.strip()) == predict.FACE_OVAL
    for name in ("DEFAULT_INSIDE_MIN_PROBABILITY", "DEFAULT_OUTSIDE_MIN_PROBABILITY"):
        m = _re.search(rf"pub const {name}: f32 = ([0-9.]+);", src)
        assert m is not None, name
        assert float(m.group(1)) == getattr(predict, name), name
    assert len(set(predict.FACE_OVAL)) == 36 and max(predict.FACE_OVAL) < 468
