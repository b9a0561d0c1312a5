"""What the app writes, measured: ``mien normals`` on the Yale B validation images against photometric stereo.

Objective: one evaluation of the normal maps the user gets (``mien normals IMAGE --out DIR``: a 16-bit
normal map and a mask per photo, ``docs/face-normals.md``), with the metrics of ``evaluation/face_normals.py``
(``normal_metrics``: Table 6.1, mean +- std over images of the per-image mean angular error over the ground
truth's face mask, % of pooled face pixels under 20/25/30 deg; a face pixel the app leaves empty counts as
90 deg), so the figures are comparable with ``training/reports/face_normals.md``. Two more figures say what
the 90 deg rule folds in: **coverage**, the % of ground-truth face pixels (pooled) to which the app gave a
normal, and the mean error over the covered face pixels only.

Steps: every point-light image of the validation subjects (``normals.split``; 383 images) written as an 8-bit
grey PNG (lossless: the app reads PNG and JPEG, not PGM), one ``mien normals`` run over all of them per
configuration, then each output read back (``read_normal_png``; an output whose normal map and mask disagree
is an error, not a figure) and scored against the subject's photometric-stereo normals
(``normals.dataset``). A configuration is the shipped bundle, or a copy of it whose manifest sets another
``face_region`` (``--region POLYGON:INSIDE:OUTSIDE``, ``parse_region``; ``none:0.5:0.5`` is the network's
mask alone, as the app did before the face oval). ``--python`` adds the Python twin of the app (``normals.predict.BundlePredictor``:
the same ONNX graph behind ``LandmarkModel.run_tight_crop``) and the per-pixel angle between its map and the
app's.

    python -m mien_training.evaluation.app_normals --mien ../target/debug/mien --out reports/app_normals.md
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..normals.dataset import DEFAULT_PS_CACHE, YaleNormalsDataset
from ..normals.split import VALIDATION_SUBJECTS
from ..normals.yaleb import default_yaleb_path, load_image
from ..report_files import TRAINING_ROOT, shown_path, write_markdown_and_json
from .normal_metrics import (NO_PREDICTION_DEG, THRESHOLDS_DEG, NormalErrorAccumulator, NormalMetrics,
                             angular_error_deg)

__all__ = ["AppOutputError", "read_png", "read_normal_png", "read_app_output", "AppScore", "score_outputs",
           "write_inputs", "run_mien", "roi_sources", "parse_region", "region_bundle", "render_report", "main"]

DEFAULT_OUT = TRAINING_ROOT / "reports" / "app_normals.md"
DEFAULT_BUNDLE = TRAINING_ROOT.parent / "assets" / "models" / "face-normals"


class AppOutputError(ValueError):
    """An output of ``mien normals`` that breaks the documented contract (``docs/face-normals.md``)."""


# --- reading the app's PNGs (16-bit RGB; Pillow reduces 48-bit PNGs to 8 bits) ---------------------------

def _unfilter(raw: bytes, width: int, height: int, bpp: int) -> np.ndarray:
    """PNG scanline unfiltering (filter types 0-4) of one non-interlaced image: (height, width * bpp) uint8."""
    stride = width * bpp
    data = np.frombuffer(raw, np.uint8)
    if data.size != height * (stride + 1):
        raise AppOutputError(f"PNG data has {data.size} bytes, expected {height * (stride + 1)}")
    rows = data.reshape(height, stride + 1)
    out = np.zeros((height, stride), np.uint8)
    prev = np.zeros(stride, np.int32)
    for j in range(height):
        f, line = rows[j, 0], rows[j, 1:].astype(np.int32)
        if f == 0:
            cur = line
        elif f == 1:                                            # Sub: cumulative per byte of the pixel
            cur = np.cumsum(line.reshape(width, bpp), axis=0).reshape(-1) & 0xFF
        elif f == 2:
            cur = (line + prev) & 0xFF
        elif f in (3, 4):                                       # Average, Paeth: sequential, on Python ints
            up, raw_line = prev.tolist(), line.tolist()
            row = raw_line[:bpp]
            for i in range(bpp):
                row[i] = (raw_line[i] + (up[i] >> 1 if f == 3 else up[i])) & 0xFF
            for i in range(bpp, stride):
                a, b = row[i - bpp], up[i]
                if f == 3:
                    pred = (a + b) >> 1
                else:
                    c = up[i - bpp]
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                row.append((raw_line[i] + pred) & 0xFF)
            cur = np.array(row, np.int32)
        else:
            raise AppOutputError(f"PNG filter type {f} is not one of 0-4")
        out[j] = cur
        prev = cur
    return out


def read_png(path: Path) -> np.ndarray:
    """A non-interlaced grey (H, W) or RGB (H, W, 3) PNG of 8 or 16 bits as uint8 / uint16."""
    blob = Path(path).read_bytes()
    if blob[:8] != b"\x89PNG\r\n\x1a\n":
        raise AppOutputError(f"{path}: not a PNG file")
    pos, idat, header = 8, [], None
    while pos + 8 <= len(blob):
        (length,), kind = struct.unpack(">I", blob[pos:pos + 4]), blob[pos + 4:pos + 8]
        body = blob[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    if header is None:
        raise AppOutputError(f"{path}: no IHDR chunk")
    width, height, depth, colour, _, _, interlace = header
    channels = {0: 1, 2: 3}.get(colour)
    if channels is None or depth not in (8, 16) or interlace:
        raise AppOutputError(f"{path}: colour type {colour}, depth {depth}, interlace {interlace} not supported "
                             "(grey or RGB, 8 or 16 bits, not interlaced)")
    bpp = channels * depth // 8
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as e:
        raise AppOutputError(f"{path}: damaged image data ({e})") from e
    rows = _unfilter(raw, width, height, bpp)
    if depth == 16:
        rows = rows.reshape(height, width * channels, 2)
        values = (rows[..., 0].astype(np.uint16) << 8) | rows[..., 1]
    else:
        values = rows
    return values.reshape(height, width) if channels == 1 else values.reshape(height, width, 3)


def read_normal_png(path: Path) -> np.ndarray:
    """A normal map of ``docs/face-normals.md`` (16-bit RGB, channel = round((n + 1) / 2 * 65535)) as (H, W, 3)
    float32; (0, 0, 0) codes (outside the face) become exactly 0."""
    codes = read_png(path)
    if codes.ndim != 3 or codes.dtype != np.uint16:
        raise AppOutputError(f"{path}: a normal map is a 16-bit RGB PNG")
    n = codes.astype(np.float32) / 65535.0 * 2.0 - 1.0
    return np.where((codes == 0).all(-1, keepdims=True), 0.0, n).astype(np.float32)


def read_app_output(normal_path: Path, mask_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The normals (H, W, 3) and mask (H, W) bool of one output pair, checked against each other: inside the
    mask unit vectors, outside exactly (0, 0, 0)."""
    n = read_normal_png(normal_path)
    m = read_png(mask_path)
    if m.ndim != 2 or m.dtype != np.uint8 or not np.isin(m, (0, 255)).all():
        raise AppOutputError(f"{mask_path}: a mask is an 8-bit grey PNG of 0 and 255")
    mask = m == 255
    if mask.shape != n.shape[:2]:
        raise AppOutputError(f"{mask_path}: size {mask.shape} differs from the normal map's {n.shape[:2]}")
    length = np.linalg.norm(n, axis=-1)
    if (length[~mask] != 0).any():
        raise AppOutputError(f"{normal_path}: {(length[~mask] != 0).sum()} pixels outside the mask are not (0, 0, 0)")
    if (np.abs(length[mask] - 1) > 1e-3).any():
        raise AppOutputError(f"{normal_path}: {(np.abs(length[mask] - 1) > 1e-3).sum()} pixels inside the mask "
                             "are not unit normals")
    return n, mask


# --- scoring -----------------------------------------------------------------------------------------------

@dataclass
class AppScore:
    """One configuration's figures: the Table 6.1 ``metrics`` (empty face pixels at 90 deg), ``coverage``
    (% of pooled ground-truth face pixels with a normal), the mean over images of the per-image mean over the
    covered face pixels only, the images without output (``missing``: counted as all empty) and the Table 6.1
    figures over the images with an output only (``with_output``; None if there is none)."""

    metrics: NormalMetrics
    with_output: NormalMetrics | None
    coverage_percent: float
    covered_mean_deg: float
    covered_std_deg: float
    missing: list[str] = field(default_factory=list)
    per_image: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {**self.metrics.as_dict(), "coverage_percent": self.coverage_percent,
                "with_output": None if self.with_output is None else self.with_output.as_dict(),
                "covered_mean_deg": self.covered_mean_deg, "covered_std_deg": self.covered_std_deg,
                "missing": self.missing, "per_image": self.per_image}


def score_outputs(items, outputs: Path) -> AppScore:
    """Scores the outputs in ``outputs`` (``<name>.png``, ``<name>_mask.png``) of ``items``: an iterable of
    (name, truth normals (H, W, 3), truth face mask (H, W) bool). A missing pair counts as an empty map."""
    acc, acc_out = NormalErrorAccumulator(), NormalErrorAccumulator()
    covered_px = face_px = 0
    covered_means, missing, per_image = [], [], []
    for name, truth, face in items:
        face = np.asarray(face, bool)
        normal_path, mask_path = outputs / f"{name}.png", outputs / f"{name}_mask.png"
        if normal_path.is_file() and mask_path.is_file():
            pred, pred_mask = read_app_output(normal_path, mask_path)
            if pred.shape != np.shape(truth):
                raise AppOutputError(f"{normal_path}: size {pred.shape[:2]}, the photo is {np.shape(truth)[:2]}")
        else:
            missing.append(name)
            pred, pred_mask = np.zeros(np.shape(truth), np.float32), np.zeros(face.shape, bool)
        e = acc.add(pred, truth, face, pred_mask=pred_mask)
        if name not in missing:
            acc_out.add(pred, truth, face, pred_mask=pred_mask)
        cov = face & pred_mask
        covered_px += int(cov.sum())
        face_px += int(face.sum())
        cm = float(angular_error_deg(pred, truth, pred_mask=pred_mask)[cov].mean()) if cov.any() else float("nan")
        if cov.any():
            covered_means.append(cm)
        per_image.append({"image": name, "mean_deg": e.mean_deg, "coverage_percent": 100.0 * cov.sum() / face.sum(),
                          "covered_mean_deg": cm})
    cm = np.array(covered_means) if covered_means else np.array([np.nan])
    return AppScore(metrics=acc.result(), with_output=acc_out.result() if acc_out.errors else None,
                    coverage_percent=100.0 * covered_px / max(face_px, 1),
                    covered_mean_deg=float(cm.mean()), covered_std_deg=float(cm.std()), missing=missing,
                    per_image=per_image)


# --- running the app -----------------------------------------------------------------------------------------

def write_inputs(dataset: YaleNormalsDataset, folder: Path) -> list[Path]:
    """Every image of ``dataset`` as ``folder/<file stem>.png`` (8-bit grey, the PGM's grey levels)."""
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for im in dataset.items:
        p = folder / f"{im.path.stem}.png"
        grey = np.round(load_image(im.path) * 255).astype(np.uint8)
        Image.fromarray(grey, mode="L").save(p)
        paths.append(p)
    return paths


def run_mien(mien: Path, images: list[Path], out: Path, *, model: Path | None = None) -> tuple[float, str]:
    """``mien normals IMAGES --out OUT [--model MODEL]``; (seconds, its stdout and stderr). Exit status 1
    (some images failed) is not an error here: their outputs are missing and score as empty."""
    cmd = [str(mien), "normals", *map(str, images), "--out", str(out)]
    if model is not None:
        cmd += ["--model", str(model)]
    t0 = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.time() - t0
    if proc.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(cmd[:2])} ... exited {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    return seconds, proc.stdout + proc.stderr


def parse_region(spec: str) -> dict:
    """``POLYGON:INSIDE:OUTSIDE`` (``face_oval:0:0.5``; ``-`` for never outside: ``face_oval:0:-``;
    ``none:0:0.5`` the network's mask alone) as a manifest ``face_region``."""
    parts = spec.split(":")
    try:
        polygon, inside, outside = parts
        region = {"polygon": polygon, "inside_min_probability": float(inside),
                  "outside_min_probability": None if outside == "-" else float(outside)}
    except ValueError:
        region = None
    probs = [] if region is None else [v for k, v in region.items() if k != "polygon" and v is not None]
    if region is None or polygon not in ("face_oval", "none") or not all(0 <= p <= 1 for p in probs):
        raise ValueError(f"--region {spec!r}: expected POLYGON:INSIDE:OUTSIDE, POLYGON face_oval or none, "
                         "INSIDE a probability, OUTSIDE a probability or - (never)")
    return region


_SUMMARY_ROW = re.compile(r"^(\S+)\s+\d+x\d+\s+(whole|\d+)\s+\d+\s")


_FAILED = re.compile(r"^mien: error: (\S+?): (.*)$")


def roi_sources(output: str) -> dict[str, str]:
    """Image stem -> how the app found its landmarks, from what ``mien normals`` prints (its summary table,
    and its error lines): ``"detector"`` (a BlazeFace detection's ROI), ``"whole"`` (no detection: the whole
    photo as the ROI, as ``LandmarkModel.run_tight_crop`` does), ``"failed: detection not confirmed"`` (the
    landmark model rejected every detection), ``"failed: low face score"`` (the whole photo's landmark face
    score under the threshold), ``"failed: other"``."""
    out = {}
    for line in output.splitlines():
        m = _SUMMARY_ROW.match(line)
        if m:
            out[Path(m.group(1)).stem] = "whole" if m.group(2) == "whole" else "detector"
            continue
        f = _FAILED.match(line)
        if f and f.group(1).endswith((".png", ".jpg", ".jpeg")):
            why = f.group(2)
            out[Path(f.group(1)).stem] = ("failed: detection not confirmed" if "did not confirm" in why
                                          else "failed: low face score" if "face score on the whole photo" in why
                                          else "failed: other")
    return out


def region_bundle(bundle: Path, region: str, folder: Path) -> Path:
    """A copy of ``bundle`` in ``folder`` whose manifest's ``face_region`` is ``parse_region(region)``."""
    face_region = parse_region(region)
    dest = folder / "face-normals"
    shutil.copytree(bundle, dest, dirs_exist_ok=True)
    manifest = json.loads((dest / "manifest.json").read_text())
    manifest["face_region"] = face_region
    (dest / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return dest


def _truth_items(dataset: YaleNormalsDataset):
    for im in dataset.items:
        gt = dataset.ground_truth(im.subject)
        yield im.path.stem, gt.normals, gt.mask


def compare_with_python(dataset: YaleNormalsDataset, outputs: Path, bundle: Path, sources: dict[str, str]) -> dict:
    """The Python twin (``normals.predict.BundlePredictor``: the bundle's face region, landmarks always on the
    whole picture) on every image, against the app's outputs in ``outputs``, split by how the app found the
    landmarks (``sources``, ``roi_sources``): per group the images, the twin's and the app's mean error over
    the ground-truth face (Table 6.1's per-image mean, 90 deg where empty), and the per-pixel angle between the
    two maps over the pixels both cover (median over images of the per-image median; pooled 90th percentile)."""
    from ..normals.predict import BundlePredictor

    twin = BundlePredictor(bundle)
    acc = NormalErrorAccumulator()
    cov_px = face_px = 0
    groups: dict[str, dict] = {}
    for k, im in enumerate(dataset.items):
        gt = dataset.ground_truth(im.subject)
        p = twin(dataset[k].image)
        e_twin = acc.add(p.normals, gt.normals, gt.mask, pred_mask=p.mask).mean_deg
        cov_px += int((p.mask & gt.mask).sum())
        face_px += int(gt.mask.sum())
        g = groups.setdefault(sources.get(im.path.stem, "failed: other"),
                              {"images": 0, "twin": [], "app": [], "medians": [], "pooled": []})
        g["images"] += 1
        g["twin"].append(e_twin)
        normal_path, mask_path = outputs / f"{im.path.stem}.png", outputs / f"{im.path.stem}_mask.png"
        if normal_path.is_file():
            app, app_mask = read_app_output(normal_path, mask_path)
            g["app"].append(float(np.mean(angular_error_deg(app, gt.normals, pred_mask=app_mask)[gt.mask])))
            both = app_mask & p.mask
            if both.any():
                d = angular_error_deg(p.normals, app)[both]
                g["medians"].append(float(np.median(d)))
                g["pooled"].append(d)
        else:
            g["app"].append(float(NO_PREDICTION_DEG))

    def summary(g: dict) -> dict:
        d = np.concatenate(g["pooled"]) if g["pooled"] else np.array([np.nan])
        return {"images": g["images"], "twin_mean_deg": float(np.mean(g["twin"])),
                "app_mean_deg": float(np.mean(g["app"])),
                "difference_median_deg": float(np.median(g["medians"])) if g["medians"] else float("nan"),
                "difference_p90_deg": float(np.percentile(d, 90))}

    return {"metrics": acc.result().as_dict(), "coverage_percent": 100.0 * cov_px / max(face_px, 1),
            "by_roi": {k: summary(g) for k, g in sorted(groups.items())}}


# --- report --------------------------------------------------------------------------------------------------

def _row(name: str, s: AppScore) -> str:
    m, o = s.metrics, s.with_output
    pct = " | ".join(f"{p:.1f} %" for p in m.percent_under)
    out = "–" if o is None else (f"{o.images}: {o.mean_deg:.1f} ± {o.std_deg:.1f}, "
                                 + ", ".join(f"{p:.1f} %" for p in o.percent_under))
    return (f"| {name} | {m.images} | {m.mean_deg:.1f} ± {m.std_deg:.1f} | {pct} | {s.coverage_percent:.1f} % | "
            f"{s.covered_mean_deg:.1f} ± {s.covered_std_deg:.1f} | {out} |")


def _num(v: float, digits: int) -> str:
    return "–" if not np.isfinite(v) else f"{v:.{digits}f}"


def render_report(scores: dict[str, AppScore], *, command: str, seconds: dict[str, float], images: int,
                  python: dict | None = None, total_seconds: float | None = None) -> str:
    lines = [
        "# What `mien normals` writes, against photometric stereo (Yale B validation subjects)",
        "",
        f"Generated by `{command}`" + (f" ({total_seconds:.0f} s)" if total_seconds is not None else "")
        + ". Issue 26 / thesis ch. 6, metrics of Table 6.1 "
        "(`mien_training.evaluation.normal_metrics`), the same as `reports/face_normals.md`.",
        "",
        f"**Data.** Every point-light image of the validation subjects ({', '.join(VALIDATION_SUBJECTS)}; "
        f"{images} images), given to the app as 8-bit grey PNGs; ground truth and its face mask are those of "
        "`reports/face_normals.md` (photometric stereo over all of a subject's lights).",
        "",
        "**Metrics.** Per image, the mean angular error over the ground truth's face pixels, a face pixel to "
        "which the app gave no normal (outside its mask) counting as 90°; mean ± std over images; % of pooled "
        "face pixels under 20°, 25°, 30°. **Coverage**: % of pooled ground-truth face pixels inside the app's "
        "mask. **Covered only**: the per-image mean over the covered face pixels, mean ± std over images (not "
        "comparable across rows of different coverage by itself: a smaller mask can drop hard pixels). "
        "**With output**: the images the app wrote a map for (it refuses a photo whose landmark face score "
        "stays under 0.5: no face), their count and their Table 6.1 figures (mean ± std, < 20/25/30°).",
        "",
        "**Rows.** The face region of the map (`docs/face-normals.md`, manifest `face_region`), as "
        "polygon: inside: outside. A pixel is face where the network's mask probability reaches *inside* within "
        "the polygon, *outside* elsewhere (`-`: never). `face_oval` is the filled polygon of MediaPipe's 36 "
        "face-oval landmarks; `none` no polygon, so `none: 0.5: 0.5` is the network's mask head alone, what the "
        "app wrote before the face oval.",
        "",
        "| face region (polygon: inside: outside) | images | mean ± std (°) | < 20° | < 25° | < 30° | coverage | "
        "covered only (°) | with output: images: mean ± std (°), < 20/25/30° |",
        "|---|---|---|---|---|---|---|---|---|",
        *(_row(name, s) for name, s in scores.items()),
        "",
        "Time of each `mien normals` run over all the images: "
        + "; ".join(f"{k} {v:.0f} s" for k, v in seconds.items()) + ".",
        "",
    ]
    missing: dict[tuple, list[str]] = {}
    for name, s in scores.items():
        if s.missing:
            missing.setdefault(tuple(s.missing), []).append(f"`{name}`")
    for names, rows in missing.items():
        lines += [f"No output for {len(names)} image(s) with {', '.join(rows)} (scored as empty): "
                  + ", ".join(names[:12]) + (" ..." if len(names) > 12 else "") + ".", ""]
    if python is not None:
        pm = python["metrics"]
        pct = ", ".join(f"{pm[f'percent_under_{t:g}']:.1f} % < {t:g}°" for t in THRESHOLDS_DEG)
        lines += [
            "**The Python twin** (`normals.predict.BundlePredictor`: the same ONNX graph, MediaPipe's landmarks "
            "on the whole picture refined once, the same crop and face region): "
            f"{pm['mean_deg']:.1f} ± {pm['std_deg']:.1f}°, {pct}, coverage {python['coverage_percent']:.1f} %. "
            "Against the app's maps (first row), by how the app found the landmarks (`detector`: a BlazeFace "
            "detection's ROI; `whole`: none, the whole photo as the ROI, as the twin always does; `failed`: no "
            "output, because the landmark model confirmed none of the detections (the whole photo is then not "
            "tried) or because the whole photo's landmark face score stayed under 0.5):",
            "",
            "| app's ROI | images | twin mean (°) | app mean (°) | app vs twin per pixel: median of medians (°) "
            "| 90th pct (°) |",
            "|---|---|---|---|---|---|",
            *(f"| {k} | {g['images']} | {g['twin_mean_deg']:.1f} | {g['app_mean_deg']:.1f} | "
              f"{_num(g['difference_median_deg'], 3)} | {_num(g['difference_p90_deg'], 2)} |"
              for k, g in python["by_roi"].items()),
            "",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mien_training.evaluation.app_normals",
                                 description="mien normals on the Yale B validation images, against photometric stereo.")
    ap.add_argument("--mien", type=Path, required=True, help="the mien binary (e.g. ../target/debug/mien)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="report markdown (JSON next to it)")
    ap.add_argument("--data", type=Path, default=None, help="cropped Yale B folder (default ../shared/data/yaleb-cropped)")
    ap.add_argument("--cache-dir", type=Path, default=DEFAULT_PS_CACHE, help="photometric-stereo cache")
    ap.add_argument("--model", type=Path, default=DEFAULT_BUNDLE, help="the face-normal bundle folder")
    ap.add_argument("--region", action="append", default=[],
                    help="also score the bundle with this face_region, POLYGON:INSIDE:OUTSIDE (e.g. none:0.5:0.5, "
                         "face_oval:0:-, face_oval:0:0.5); repeatable. Without it, only the bundle as it is")
    ap.add_argument("--python", action="store_true", help="also run the Python twin and compare its maps")
    ap.add_argument("--keep", type=Path, default=None, help="keep the inputs and outputs in this folder")
    args = ap.parse_args(argv)
    root = args.data or default_yaleb_path()
    if not root.is_dir():
        print(f"error: Yale B data not found at {root}", file=sys.stderr)
        return 2
    if not Path(args.mien).is_file():
        print(f"error: no mien binary at {args.mien} (cargo build -p mien-app --bin mien)", file=sys.stderr)
        return 2
    t0 = time.time()
    dataset = YaleNormalsDataset(VALIDATION_SUBJECTS, root=root, cache_dir=args.cache_dir)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="mien-app-normals-"))
    try:
        images = write_inputs(dataset, work / "inputs")
        shipped = json.loads((Path(args.model) / "manifest.json").read_text()).get("face_region")
        configs: dict[str, Path] = {f"as shipped ({_region_text(shipped)})": args.model}
        for region in args.region:
            folder = work / f"bundle-{region.replace(':', '_')}"
            configs[_region_text(parse_region(region))] = region_bundle(args.model, region, folder)
        scores, seconds, first_out, sources = {}, {}, None, {}
        for name, model in configs.items():
            out = work / f"out-{len(scores)}"
            out.mkdir(parents=True, exist_ok=True)
            seconds[name], stdout = run_mien(Path(args.mien), images, out, model=model)
            scores[name] = score_outputs(_truth_items(dataset), out)
            if first_out is None:
                first_out, sources = out, roi_sources(stdout)
            print(_row(name, scores[name]), flush=True)
        python = compare_with_python(dataset, first_out, args.model, sources) if args.python else None
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    command = ("python -m mien_training.evaluation.app_normals --mien " + shown_path(args.mien)
               + "".join(f" --region {r}" for r in args.region) + (" --python" if args.python else "")
               + ("" if args.out.resolve() == DEFAULT_OUT.resolve() else f" --out {args.out}"))
    md = render_report(scores, command=command, seconds=seconds, images=len(dataset), python=python,
                       total_seconds=time.time() - t0)
    first = next(iter(scores))
    results = {k: {**v.as_dict(), "per_image": v.per_image if k == first else None} for k, v in scores.items()}
    data = {"validation_subjects": list(VALIDATION_SUBJECTS), "images": len(dataset),
            "thresholds_deg": list(THRESHOLDS_DEG), "seconds": seconds, "roi_sources": sources, "results": results,
            "python_twin": python}
    write_markdown_and_json(args.out, markdown=md, data=data)
    print(md)
    print(f"wrote {shown_path(args.out)}")
    return 0


def _region_text(region: dict | None) -> str:
    if region is None:
        return "no face_region: the app's default"
    out = region.get("outside_min_probability", "default")
    return (f"{region.get('polygon', 'face_oval')}: {region.get('inside_min_probability', 'default')}: "
            f"{'-' if out is None else out}")


if __name__ == "__main__":
    raise SystemExit(main())
