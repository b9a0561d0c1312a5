"""Registration benchmark: ``mien register`` on simulated scans with exact ground truth (issue 25, deliverable 5).

Generates -- or reuses, cached by its config's key under ``training/runs/scan_bench/set-<key>/`` -- a fixed
benchmark set (``scans.simulate.build_set``: 8 static scans and 4 sequences x 40 frames of test-split
identities in varied scanner frames, units and clutter, plus the bad inputs; ``--small``: 2 static scans and
one 12-frame sequence), runs ``mien register`` on every item with each method (``full``, ``static``: per-frame
registration without the temporal model, ``encoder``: the encoder's initialisation only, ``no-refine``:
without the final refinement), and writes ONE report, measured in that run, to
``training/reports/registration.md`` + ``.json``:

* per-vertex error against ground truth over the narrow face area (the bundle's ``evaluation_region``),
  median and mean over all vertices of all frames, in mm;
* median scan distance: from the registered narrow-face vertices to the scan surface (exact point-to-triangle
  distance, ``registration_metrics.point_to_mesh_distance``), next to the same figure for the ground truth
  itself (the floor the scan's noise and holes set);
* the 68 landmarks' error and the 11 stable landmarks' (``registration_metrics.STABLE_LANDMARKS``);
* jitter of sequences (mean |e(t+1) - 2e(t) + e(t-1)|);
* failed and interpolated frames, lost sequences; time per frame (the CLI's own per-frame seconds, and the
  wall time of the whole command divided by its frames);
* the bad inputs (no face, metres without ``--units``, empty, truncated, a frame with half the face
  missing): exit status, the message (the first line of stderr that says "error", else its first line),
  whether the result is flagged, and a verdict.

Everything is in the scan's frame converted to mm: the CLI writes ``OUT/<stem>.ply`` (9409 vertices in
template order) and the ground truth (``vertices_mm``) is in the same frame. The issue's goals are printed
next to the figures of the full method.

    python -m mien_training.evaluation.registration_benchmark --mien ../target/release/mien [--small]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..report_files import TRAINING_ROOT, shown_path, write_markdown_and_json
from ..scans.ply import PlyError, read_ply
from .registration_metrics import (STABLE_LANDMARKS, jitter, landmark_error, per_vertex_error,
                                   point_to_mesh_distance, summarize)

__all__ = ["METHODS", "GOALS", "BenchmarkConfig", "CliRun", "run_register", "ensure_set", "run_benchmark",
           "probe_cli", "main"]

METHODS = ("full", "static", "encoder", "no-refine")
DEFAULT_ROOT = TRAINING_ROOT / "runs" / "scan_bench"
DEFAULT_OUT = TRAINING_ROOT / "reports" / "registration.md"
DEFAULT_BUNDLES = TRAINING_ROOT.parent / "assets" / "models"
GOALS = {"median_vertex_error_mm": 1.0, "median_scan_distance_mm": 0.40, "stable_landmarks_mean_mm": 2.0,
         "seconds_per_frame": 0.150}
"""Issue 25's goals (plus: jitter of the full method below the static method's, no sequence lost)."""
CORRECT_MM = 2.0
"""A bad input's registration counts as correct (not silently wrong) when its median narrow-face error is
below this."""


@dataclass(frozen=True, kw_only=True)
class BenchmarkConfig:
    """``mien``: the binary; ``bundle``: the bundle id passed as ``--bundle`` (its manifest gives the landmarks
    and the evaluation region); ``root``: where sets and CLI outputs go; ``out``: the report (.md, .json next
    to it); ``timeout_s``: per ``mien register`` call."""

    mien: Path
    bundle: str = "ict-mae"
    bundles_dir: Path = DEFAULT_BUNDLES
    methods: tuple[str, ...] = METHODS
    small: bool = False
    seed: int = 0
    root: Path = DEFAULT_ROOT
    out: Path = DEFAULT_OUT
    timeout_s: float = 1800.0
    extra_args: tuple[str, ...] = ()
    set_config: object | None = None   # a scans.simulate.BenchmarkSetConfig replacing the default / small set


@dataclass
class CliRun:
    """One ``mien register`` call: exit status (negative: killed by that signal; None: timed out), the first
    non-empty line of stderr, wall seconds, its output folder and ``registration.json`` (None if absent or
    unreadable)."""

    args: list[str]
    returncode: int | None
    message: str
    seconds: float
    out_dir: Path
    result: dict | None = None
    stderr_tail: str = ""
    stderr_lines: tuple[str, ...] = ()


def run_register(mien: Path, inputs: list[Path], out_dir: Path, *, bundle: str, method: str | None = "full",
                 extra: tuple[str, ...] = (), timeout_s: float = 1800.0) -> CliRun:
    """``mien register INPUT... --out out_dir --bundle bundle [--method method] extra...`` (out_dir emptied first)."""
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    args = [str(mien), "register", *map(str, inputs), "--out", str(out_dir), "--bundle", bundle]
    if method:
        args += ["--method", method]
    args += list(extra)
    t0 = time.perf_counter()
    try:
        p = subprocess.run(args, capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL,
                           env={**os.environ, "NO_COLOR": "1"})
        rc, err = p.returncode, p.stderr
    except subprocess.TimeoutExpired as e:
        rc, err = None, (e.stderr.decode(errors="replace") if isinstance(e.stderr, bytes) else (e.stderr or ""))
        err = f"timed out after {timeout_s:.0f} s\n" + err
    secs = time.perf_counter() - t0
    lines = [ln.strip() for ln in err.replace("\r", "\n").splitlines() if ln.strip()]
    # the message: the first line that says "error" (the progress bar's lines come before it), else the first
    msg = next((ln for ln in lines if "error" in ln.lower()), lines[0] if lines else "")
    result = None
    rj = out_dir / "registration.json"
    if rj.is_file():
        try:
            result = json.loads(rj.read_text())
        except (ValueError, OSError):
            result = None
    return CliRun(args=args, returncode=rc, message=msg[:300], seconds=secs, out_dir=out_dir, result=result,
                  stderr_tail="\n".join(lines[-5:])[:1000], stderr_lines=tuple(lines[-2000:]))


def probe_cli(mien: Path, *, timeout_s: float = 60.0) -> tuple[bool, str]:
    """(usable, why): whether ``mien register --help`` answers with the register subcommand's usage
    (``Usage: mien register ...``), not the top-level help of a binary without it."""
    if not Path(mien).is_file():
        return False, f"no binary at {mien}"
    try:
        p = subprocess.run([str(mien), "register", "--help"], capture_output=True, text=True, timeout=timeout_s,
                           stdin=subprocess.DEVNULL)
    except (OSError, subprocess.TimeoutExpired) as e:
        return False, f"{mien} register --help failed: {e}"
    text = (p.stdout + p.stderr).strip()
    if p.returncode != 0 or "usage: mien register" not in text.lower() or "under construction" in text.lower():
        return False, f"`mien register` is not usable yet (exit {p.returncode}): {text.splitlines()[0] if text else ''}"
    return True, ""


# ------------------------------------------------------------------------------------------------ data


def ensure_set(config: BenchmarkConfig, *, log=print) -> tuple[Path, dict]:
    """The benchmark set's folder and manifest, built once per key (written to a temporary folder, then
    renamed, so an interrupted build is never reused)."""
    from ..scans.simulate import BenchmarkSetConfig, build_set, set_key

    set_cfg = config.set_config or (BenchmarkSetConfig.small(config.seed) if config.small
                                    else BenchmarkSetConfig(seed=config.seed))
    key = set_key(set_cfg)
    folder = Path(config.root) / f"set-{key}"
    if (folder / "manifest.json").is_file():
        return folder, json.loads((folder / "manifest.json").read_text())
    tmp = Path(config.root) / f".set-{key}.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    log(f"building the benchmark set {key} under {shown_path(folder)}")
    build_set(tmp, set_cfg, log=log)
    tmp.rename(folder)
    return folder, json.loads((folder / "manifest.json").read_text())


def _bundle_info(config: BenchmarkConfig) -> tuple[np.ndarray, int]:
    """(68 landmark vertex indices, narrow-face vertex count) from the bundle's manifest."""
    m = json.loads((Path(config.bundles_dir) / config.bundle / "manifest.json").read_text())
    tpl = m["template"]
    lm = np.asarray(tpl["landmarks"], np.int64)
    region = tpl.get("evaluation_region", {})
    n = int(region.get("vertex_count", 6706)) if isinstance(region, dict) else 6706
    return lm, n


@dataclass
class _Item:
    name: str
    kind: str                     # static | sequence
    inputs: list[Path]            # the PLY frames in order
    truth: dict                   # arrays with a leading frame axis
    mm_per_unit: float


def _load_items(folder: Path, manifest: dict) -> list[_Item]:
    out = []
    for it in manifest["items"]:
        if it["kind"] not in ("static", "sequence"):
            continue
        out.append(_load_item(folder, it))
    return out


def _load_item(folder: Path, it: dict) -> _Item:
    with np.load(folder / it["truth"]) as z:
        truth = {k: z[k] for k in z.files}
    if Path(it["path"]).suffix == ".ply":
        inputs = [folder / it["path"]]
        truth = {k: (v[None] if k in ("vertices_mm", "visible") else v) for k, v in truth.items()}
    else:
        inputs = sorted((folder / it["path"]).glob("*.ply"))
    return _Item(name=it["name"], kind="static" if len(inputs) == 1 and it["kind"] == "static" else "sequence",
                 inputs=inputs, truth=truth, mm_per_unit=float(truth["mm_per_unit"]))


def _frame_records(run: CliRun, inputs: list[Path]) -> list[dict]:
    """Per input frame: {name, vertices (9409, 3) or None, status, quality, seconds} from the CLI output,
    read defensively (a missing file or field is a failed frame / None)."""
    frames = []
    res = run.result if isinstance(run.result, dict) else {}
    listed = res.get("frames") if isinstance(res.get("frames"), list) else []
    by_name = {}
    for f in listed:
        if isinstance(f, dict) and "name" in f:
            by_name[Path(str(f["name"])).stem] = f
    for k, path in enumerate(inputs):
        rec = by_name.get(path.stem) or (listed[k] if k < len(listed) and isinstance(listed[k], dict)
                                          and "name" not in listed[k] else {})
        verts = None
        ply = run.out_dir / f"{path.stem}.ply"
        if ply.is_file():
            try:
                v, _ = read_ply(ply)
                verts = v
            except (PlyError, ValueError, OSError):
                verts = None
        q = rec.get("quality") if isinstance(rec.get("quality"), dict) else {}
        secs = rec.get("seconds")
        status = q.get("status", rec.get("status"))       # docs/registration-format.md: quality.status
        status = str(status) if status is not None else ("unreported" if verts is not None else "missing")
        frames.append({"name": path.stem, "vertices": verts, "status": status, "failure": q.get("failure"),
                       "unit": rec.get("source_unit"), "quality": q,
                       "seconds": float(secs) if isinstance(secs, (int, float)) else None})
    return frames


class _ScanCache:
    """Scan meshes (mm) by path, read once."""

    def __init__(self):
        self._m: dict[Path, tuple[np.ndarray, np.ndarray]] = {}

    def get(self, path: Path, mm_per_unit: float) -> tuple[np.ndarray, np.ndarray]:
        if path not in self._m:
            v, t = read_ply(path)
            self._m[path] = (v * mm_per_unit, t)
        return self._m[path]


# ------------------------------------------------------------------------------------------- evaluation


def _evaluate_item(item: _Item, run: CliRun, *, landmarks: np.ndarray, region: int, scans: _ScanCache,
                   n_template: int) -> dict:
    frames = _frame_records(run, item.inputs)
    gt = np.asarray(item.truth["vertices_mm"], np.float64)
    ok_shape = [f["vertices"] is not None and f["vertices"].shape == (n_template, 3)
                and np.isfinite(f["vertices"]).all() for f in frames]
    status = [f["status"] for f in frames]
    # a frame counts when its mesh is there and valid and the CLI did not call it failed (a missing status
    # is "unreported", kept); a non-zero exit loses the frames without a mesh only
    failed = [not ok or s not in ("ok", "interpolated", "unreported") for ok, s in zip(ok_shape, status)]
    err, lm68, lm11, sd = [], [], [], []
    for k, f in enumerate(frames):
        if not ok_shape[k]:
            continue
        r = f["vertices"]
        err.append(per_vertex_error(r, gt[k], region=region))
        lm68.append(landmark_error(r, gt[k], landmarks))
        lm11.append(landmark_error(r, gt[k], landmarks, subset=STABLE_LANDMARKS))
        v, t = scans.get(item.inputs[k], item.mm_per_unit)
        sd.append(point_to_mesh_distance(r[:region], v, t))
    jit = float("nan")
    if item.kind == "sequence" and all(ok_shape) and len(frames) >= 3:
        jit = jitter(np.stack([f["vertices"] for f in frames]), gt, region=region)
    secs = [f["seconds"] for f in frames if f["seconds"] is not None]
    cat = (lambda xs: np.concatenate(xs) if xs else np.zeros(0))
    return {
        "name": item.name, "kind": item.kind, "frames": len(frames), "exit": run.returncode,
        "message": run.message if (run.returncode != 0 and any(failed)) else "", "failed": int(sum(failed)),
        "interpolated": int(sum(s == "interpolated" for s in status)),
        "unreported_status": int(sum(s == "unreported" for s in status)),
        "wrong_unit": int(sum(f["unit"] is not None and f["unit"] != str(item.truth["unit"]) for f in frames)),
        "failures": sorted({str(f["failure"]) for f in frames if f["failure"]}
                           | {_why(run, f["name"]) for f, bad in zip(frames, failed) if bad} - {""}),
        "stage_seconds": (run.result or {}).get("times") if isinstance((run.result or {}).get("times"), dict) else {},
        "lost": bool(run.returncode != 0 or all(failed)),
        "_err": cat(err), "_lm68": cat(lm68), "_lm11": cat(lm11), "_sd": cat(sd),
        "median_vertex_error_mm": summarize(cat(err))["median"],
        "median_scan_distance_mm": summarize(cat(sd))["median"],
        "stable_landmarks_mean_mm": summarize(cat(lm11))["mean"],
        "jitter_mm": jit, "cli_seconds": secs, "wall_seconds": run.seconds,
        "reported_median_scan_distance_mm": [f["quality"].get("median_scan_distance_mm") for f in frames],
    }


def _why(run: CliRun, stem: str) -> str:
    """The CLI's reason for a failed frame: the first stderr line naming it with "failed" or "error" (from
    where its reason starts), else ""."""
    for ln in run.stderr_lines:
        low = ln.lower()
        if stem in ln and ("failed" in low or "error" in low or "unusable" in low):
            k = max(low.rfind("failed:"), low.rfind("unusable:"))
            return ln[k:].split(":", 1)[1].strip()[:200] if k >= 0 else ln[:200]
    return ""


def _truth_floor(item: _Item, *, region: int, scans: _ScanCache) -> np.ndarray:
    """Scan distance of the ground truth itself (narrow face, all frames): what noise and holes leave."""
    gt = np.asarray(item.truth["vertices_mm"], np.float64)
    out = []
    for k, path in enumerate(item.inputs):
        v, t = scans.get(path, item.mm_per_unit)
        out.append(point_to_mesh_distance(gt[k, :region], v, t))
    return np.concatenate(out)


def _aggregate(rows: list[dict], floor: np.ndarray | None = None) -> dict:
    cat = (lambda key: np.concatenate([r[key] for r in rows]) if rows else np.zeros(0))
    err, sd, lm68, lm11 = cat("_err"), cat("_sd"), cat("_lm68"), cat("_lm11")
    frames = sum(r["frames"] for r in rows)
    cli = [s for r in rows for s in r["cli_seconds"]]
    wall = sum(r["wall_seconds"] for r in rows)
    jit = [r["jitter_mm"] for r in rows if r["kind"] == "sequence" and np.isfinite(r["jitter_mm"])]
    seqs = [r for r in rows if r["kind"] == "sequence"]
    return {
        "frames": frames, "failed": sum(r["failed"] for r in rows),
        "interpolated": sum(r["interpolated"] for r in rows),
        "sequences": len(seqs), "lost_sequences": sum(r["lost"] for r in seqs),
        "vertex_error_mm": summarize(err), "scan_distance_mm": summarize(sd),
        "truth_scan_distance_mm": summarize(floor) if floor is not None else None,
        "landmarks68_mm": summarize(lm68), "stable_landmarks_mm": summarize(lm11),
        "jitter_mm": float(np.mean(jit)) if jit else float("nan"),
        "jitter_sequences": len(jit),
        "wrong_unit_frames": sum(r.get("wrong_unit", 0) for r in rows),
        "stage_seconds_per_frame": _stage_times(rows),
        "seconds_per_frame_cli": float(np.median(cli)) if cli else float("nan"),
        "seconds_per_frame_wall": wall / frames if frames else float("nan"),
    }


def _stage_times(rows: list[dict]) -> dict:
    """Per-stage wall time (registration.json ``times``) summed over the calls, per frame; a call shared by
    several items (the static scans) is counted once."""
    seen, tot, frames = set(), {}, 0
    for r in rows:
        key = r.get("_call")
        st = r.get("stage_seconds") or {}
        if key in seen:
            continue
        seen.add(key)
        frames += r.get("_call_frames", r["frames"])
        for k, v in st.items():
            if isinstance(v, (int, float)):
                tot[k] = tot.get(k, 0.0) + float(v)
    return {k: v / frames for k, v in tot.items()} if frames else {}


def _bad_inputs(config: BenchmarkConfig, folder: Path, manifest: dict, *, landmarks, region, scans, n_template,
                log=print) -> list[dict]:
    rows = []
    for it in manifest["items"]:
        if it["kind"] != "bad":
            continue
        cases = [(it["name"], ())]
        if it["case"] == "metres":
            cases.append((it["name"] + " (--units m)", ("--units", "m")))
        for label, extra in cases:
            out_dir = Path(config.root) / "results" / manifest["key"] / "bad" / label.replace(" ", "_").replace("-", "")
            run = run_register(config.mien, [folder / it["path"]], out_dir, bundle=config.bundle, method="full",
                               extra=config.extra_args + extra, timeout_s=config.timeout_s)
            crashed = run.returncode is None or run.returncode not in (0, 1, 2)
            written = sorted(p.name for p in out_dir.glob("*.ply")) if out_dir.is_dir() else []
            row = {"case": label, "kind": it["case"], "exit": run.returncode,
                   "message": run.message.replace(str(folder) + "/", "").replace(str(TRAINING_ROOT.parent) + "/", ""),
                   "seconds": round(run.seconds, 2), "meshes_written": len(written), "crashed": crashed}
            flagged, correct, detail = False, None, ""
            if "truth" in it:
                item = _load_item(folder, it)
                ev = _evaluate_item(item, run, landmarks=landmarks, region=region, scans=scans, n_template=n_template)
                recs = _frame_records(run, item.inputs)
                statuses = [r["status"] for r in recs]
                flagged = any(s != "ok" for s in statuses) or run.returncode != 0
                if it["case"] == "half_face":
                    k = int(it["half_missing_frame"])
                    hk = recs[k]
                    err_k = (float(np.median(per_vertex_error(hk["vertices"], item.truth["vertices_mm"][k], region=region)))
                             if hk["vertices"] is not None and hk["vertices"].shape == (n_template, 3) else float("nan"))
                    row["half_frame_status"] = hk["status"]
                    row["half_frame_median_error_mm"] = err_k
                    flagged = hk["status"] != "ok"
                    correct = bool(np.isfinite(err_k) and err_k <= CORRECT_MM)
                    others = [s for j, s in enumerate(statuses) if j != k]
                    detail = (f"frame {k}: {hk['status']}, median error {err_k:.2f} mm; other frames "
                              f"{sum(s == 'ok' for s in others)}/{len(others)} ok; sequence median "
                              f"{ev['median_vertex_error_mm']:.2f} mm")
                    verdict = run.returncode == 0 and (flagged or correct)
                else:
                    med = ev["median_vertex_error_mm"]
                    correct = bool(run.returncode == 0 and np.isfinite(med) and med <= CORRECT_MM)
                    units = sorted({str(r["unit"]) for r in recs if r["unit"]})
                    detail = (f"median error {med:.2f} mm" if np.isfinite(med) else "no registration") + \
                        (f"; unit read as {', '.join(units)}" if units else "")
                    verdict = (run.returncode in (1, 2) and bool(run.message)) or correct
            else:
                flagged = run.returncode in (1, 2) and bool(run.message)
                verdict = flagged and not written
                detail = "no mesh written" if not written else f"wrote {len(written)} mesh(es)"
            row.update({"flagged": bool(flagged), "correct": correct, "detail": detail,
                        "verdict": "pass" if (verdict and not crashed) else "FAIL"})
            rows.append(row)
            log(f"  bad {label}: exit {run.returncode}, {row['verdict']}: {run.message[:100]}")
    return rows


def run_benchmark(config: BenchmarkConfig, *, log=print) -> dict:
    """Run the whole benchmark and write the report; returns the report's data."""
    t0 = time.time()
    ok, why = probe_cli(config.mien)
    if not ok:
        raise RuntimeError(why)
    original = config.mien
    load_start = os.getloadavg()
    binary_sha = _sha256(config.mien)
    # run a copy: the checkout's binary may be rebuilt while the benchmark runs, and one report is one binary
    snap = Path(config.root) / "bin" / f"mien-{binary_sha[:12]}"
    if not snap.is_file():
        snap.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(config.mien, snap.with_suffix(".tmp"))
        snap.with_suffix(".tmp").replace(snap)
    config = replace(config, mien=snap)
    binary_shown = shown_path(config.mien)
    shown_original = os.path.relpath(original, TRAINING_ROOT)
    folder, manifest = ensure_set(config, log=log)
    landmarks, region = _bundle_info(config)
    items = _load_items(folder, manifest)
    n_template = int(items[0].truth["vertices_mm"].shape[1])
    scans = _ScanCache()
    floor_file = folder / f"truth_scan_distance_{region}.npz"      # the set's own figure: computed once
    if floor_file.is_file():
        with np.load(floor_file) as z:
            floors = {k: z[k] for k in z.files}
    else:
        floors = {it.name: _truth_floor(it, region=region, scans=scans) for it in items}
        np.savez_compressed(floor_file, **floors)
    per_method: dict[str, dict] = {}
    per_item: dict[str, list[dict]] = {}
    for method in config.methods:
        rows = []
        statics = [it for it in items if it.kind == "static"]
        runs: list[tuple[list[_Item], CliRun]] = []
        res_root = Path(config.root) / "results" / manifest["key"] / method
        if statics:   # the static scans in one call (several files: independent scans)
            runs.append((statics, run_register(config.mien, [it.inputs[0] for it in statics], res_root / "static",
                                               bundle=config.bundle, method=method, extra=config.extra_args,
                                               timeout_s=config.timeout_s)))
        for it in items:
            if it.kind == "sequence":
                runs.append(([it], run_register(config.mien, [it.inputs[0].parent], res_root / it.name,
                                                bundle=config.bundle, method=method, extra=config.extra_args,
                                                timeout_s=config.timeout_s)))
        for group, run in runs:
            share = run.seconds / max(1, sum(len(g.inputs) for g in group))
            for it in group:
                one = replace(run, seconds=share * len(it.inputs))
                row = _evaluate_item(it, one, landmarks=landmarks, region=region, scans=scans, n_template=n_template)
                row["_call"] = str(run.out_dir)
                row["_call_frames"] = sum(len(g.inputs) for g in group)
                rows.append(row)
            log(f"  {method}: {', '.join(g.name for g in group)}: exit {run.returncode} in {run.seconds:.1f} s"
                + (f" ({run.message[:120]})" if run.returncode else ""))
        floor_all = np.concatenate([floors[r["name"]] for r in rows])
        per_method[method] = {
            "all": _aggregate(rows, floor_all),
            "static": _aggregate([r for r in rows if r["kind"] == "static"],
                                 np.concatenate([floors[r["name"]] for r in rows if r["kind"] == "static"] or [np.zeros(0)])),
            "sequences": _aggregate([r for r in rows if r["kind"] == "sequence"],
                                    np.concatenate([floors[r["name"]] for r in rows if r["kind"] == "sequence"] or [np.zeros(0)])),
        }
        per_item[method] = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    bad = _bad_inputs(config, folder, manifest, landmarks=landmarks, region=region, scans=scans,
                      n_template=n_template, log=log)
    data = {
        "command": _command(replace(config, mien=Path(shown_original))), "binary": binary_shown,
        "binary_sha256": binary_sha, "bundle": config.bundle,
        "set": {"key": manifest["key"], "folder": shown_path(folder), "small": config.small,
                "config": manifest["config"], "items": manifest["items"]},
        "region_vertices": region, "goals": GOALS, "methods": per_method, "items": per_item, "bad_inputs": bad,
        "goal_check": _goal_check(per_method, bad), "seconds": round(time.time() - t0, 1),
        "load_average": {"start": [round(x, 2) for x in load_start], "end": [round(x, 2) for x in os.getloadavg()],
                         "cpus": os.cpu_count()},
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cli_version": _cli_version(config.mien),
    }
    write_markdown_and_json(Path(config.out), markdown=_markdown(data), data=_jsonable(data))
    return data


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _cli_version(mien: Path) -> str:
    try:
        p = subprocess.run([str(mien), "--version"], capture_output=True, text=True, timeout=30)
        return (p.stdout or p.stderr).strip().splitlines()[0] if (p.stdout or p.stderr).strip() else ""
    except (OSError, subprocess.TimeoutExpired):
        return ""


def _goal_check(per_method: dict, bad: list[dict]) -> dict:
    full = per_method.get("full", {}).get("all")
    if not full:
        return {}
    st = per_method.get("static", {}).get("all")
    j_full, j_static = full["jitter_mm"], (st or {}).get("jitter_mm", float("nan"))
    return {
        "median_vertex_error": full["vertex_error_mm"]["median"] <= GOALS["median_vertex_error_mm"],
        "median_scan_distance": full["scan_distance_mm"]["median"] <= GOALS["median_scan_distance_mm"],
        "stable_landmarks": full["stable_landmarks_mm"]["mean"] <= GOALS["stable_landmarks_mean_mm"],
        "jitter_below_static": bool(np.isfinite(j_full) and np.isfinite(j_static) and j_full < j_static),
        "no_sequence_lost": full["lost_sequences"] == 0,
        "seconds_per_frame": full["seconds_per_frame_cli"] <= GOALS["seconds_per_frame"],
        "bad_inputs": all(b["verdict"] == "pass" for b in bad),
    }


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, Path):
        return str(x)
    return x


def _command(config: BenchmarkConfig) -> str:
    parts = ["python -m mien_training.evaluation.registration_benchmark", f"--mien {config.mien}"]
    if config.small:
        parts.append("--small")
    if config.bundle != "ict-mae":
        parts.append(f"--bundle {config.bundle}")
    if config.seed:
        parts.append(f"--seed {config.seed}")
    if Path(config.out) != DEFAULT_OUT:
        parts.append(f"--out {shown_path(config.out)}")
    return " ".join(parts)


def _f(x, nd=2) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.{nd}f}"


def _markdown(d: dict) -> str:
    g = d["goals"]
    s = d["set"]
    cfg = s["config"]
    good = [it for it in s["items"] if it["kind"] in ("static", "sequence")]
    counts = [it.get("vertex_count", it.get("vertex_count_median", 0)) for it in good] or [0]
    lines = [
        "# Registration benchmark (`mien register` on simulated scans)", "",
        f"Written by `{d['command']}` on {d['date']} ({d['seconds']:.0f} s), binary `{d['binary']}` (a copy "
        f"of the one named, sha256 {d['binary_sha256'][:12]})"
        + (f" ({d['cli_version']})" if d["cli_version"] else "") + f", bundle `{d['bundle']}`. "
        "Every figure below was measured in that one run."
        + (f" Load average (1 min) {d['load_average']['start'][0]:.1f} at the start and "
           f"{d['load_average']['end'][0]:.1f} at the end on {d['load_average']['cpus']} CPUs (times are wall "
           "times on a shared machine)." if d.get("load_average") else ""), "",
        f"**Data**: the simulator `mien_training.scans` (set `{s['key']}`, seed {cfg['seed']}): "
        f"{cfg['n_static']} static scans and {cfg['n_sequences']} sequences of {cfg['n_frames']} frames "
        f"({', '.join(f'{x} fps' for x in cfg['fps'][:cfg['n_sequences']])}; trajectories "
        f"{', '.join(cfg['trajectories'][:cfg['n_sequences']])}) of test-split identities never trained on: "
        "full ICT heads (ears, neck, back of the head, eyes, mouth interior), depth noise, holes, grazing-angle "
        f"and eye dropouts, head poses up to {cfg['max_yaw_deg']:.0f}° yaw / {cfg['max_pitch_deg']:.0f}° pitch / "
        f"{cfg['max_roll_deg']:.0f}° roll, scanner frames {', '.join(sorted(set(it['frame'] for it in good)))}, "
        f"units {', '.join(sorted(set(it['unit'] for it in good)))}; clutter (items of {len(good)}): hair "
        f"{sum(it['settings']['hair'] != 'none' for it in good)}, shoulders {sum(it['settings']['shoulders'] for it in good)}, "
        f"collar {sum(it['settings']['collar'] for it in good)}, occluder {sum(it['settings']['occluder'] for it in good)}; "
        f"{min(counts)}–{max(counts)} scan vertices (median per item).",
        "",
        f"**Metrics** (mm, scan frame): per-vertex error over the narrow face area ({d['region_vertices']} vertices, "
        "pooled over all vertices of all frames); scan distance = exact distance from the registered narrow-face "
        "vertices to the scan surface (median; *truth floor*: the same for the ground truth, set by the noise and "
        "the holes: a registration below it follows the scan's noise); landmarks: 68 Multi-PIE and the 11 stable ones (eye corners, nose root / tip / base / wings, "
        "mouth corners), per-landmark error, median and mean; jitter: mean |e(t+1) − 2e(t) + e(t−1)| over vertices "
        "and frames of the sequences; time per frame: the CLI's own per-frame seconds (median) and the wall time "
        "of its calls per frame (process start and bundle loading included).", "",
        "## Methods", "",
        "| method | frames | failed | interp. | lost seq. | vertex error median (mean) | scan distance median "
        "(truth floor) | 68 landmarks median (mean) | 11 stable landmarks median (mean) | jitter | s/frame CLI (wall) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m, r in d["methods"].items():
        a = r["all"]
        fl = a["truth_scan_distance_mm"] or {}
        lines.append(
            f"| {m} | {a['frames']} | {a['failed']} | {a['interpolated']} | {a['lost_sequences']}/{a['sequences']} | "
            f"{_f(a['vertex_error_mm']['median'])} ({_f(a['vertex_error_mm']['mean'])}) | "
            f"{_f(a['scan_distance_mm']['median'], 3)} ({_f(fl.get('median'), 3)}) | "
            f"{_f(a['landmarks68_mm']['median'])} ({_f(a['landmarks68_mm']['mean'])}) | "
            f"{_f(a['stable_landmarks_mm']['median'])} ({_f(a['stable_landmarks_mm']['mean'])}) | "
            f"{_f(a['jitter_mm'], 3)} | {_f(a['seconds_per_frame_cli'], 3)} ({_f(a['seconds_per_frame_wall'], 3)}) |")
    gc = d["goal_check"]
    mark = (lambda k: "" if k not in gc else (" ✅" if gc[k] else " ❌"))
    lines += [
        f"| **goal** (full) | | | | 0{mark('no_sequence_lost')} | ≤ {g['median_vertex_error_mm']:.1f}"
        f"{mark('median_vertex_error')} | ≤ {g['median_scan_distance_mm']:.2f}{mark('median_scan_distance')} | | "
        f"mean ≤ {g['stable_landmarks_mean_mm']:.1f}{mark('stable_landmarks')} | < static's{mark('jitter_below_static')} | "
        f"≤ {g['seconds_per_frame']:.3f}{mark('seconds_per_frame')} |", "",
        "Stage times of the full method per frame (registration.json `times`): "
        + (", ".join(f"{k} {v * 1000:.0f} ms" for k, v in d["methods"].get("full", {}).get("all", {})
                     .get("stage_seconds_per_frame", {}).items()) or "not reported") + ". Frames whose unit was "
        "read wrong (full): " + str(d["methods"].get("full", {}).get("all", {}).get("wrong_unit_frames", "–")) + ".", "",
        "## Static scans and sequences separately", "",
        "| method | part | frames | failed | vertex error median | scan distance median | 11 landmarks mean | jitter |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m, r in d["methods"].items():
        for part in ("static", "sequences"):
            a = r[part]
            if a["frames"]:
                lines.append(f"| {m} | {part} | {a['frames']} | {a['failed']} | {_f(a['vertex_error_mm']['median'])} | "
                             f"{_f(a['scan_distance_mm']['median'], 3)} | {_f(a['stable_landmarks_mm']['mean'])} | "
                             f"{_f(a['jitter_mm'], 3)} |")
    lines += ["", "## Per item (full method)", "",
              "| item | kind | frame, unit | pose / expression | clutter | frames | exit | failed | interp. | vertex error "
              "median | scan distance median | 11 landmarks mean | jitter | s/frame CLI |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    meta = {it["name"]: it for it in s["items"]}
    for r in d["items"].get("full", []):
        cli = r["cli_seconds"]
        it = meta.get(r["name"], {})
        st = it.get("settings", {})
        clutter = ", ".join(k for k in ("shoulders", "collar", "occluder", "hair_strands") if st.get(k))
        clutter = (f"hair {st['hair']}" + (", " if clutter else "") + clutter) if st.get("hair", "none") != "none" else clutter
        pose = (f"{'/'.join(f'{a:.0f}' for a in it['angles_deg'])}°, {it.get('expression', '')}" if "angles_deg" in it
                else f"{it.get('fps', '')} fps {it.get('trajectory', '')}")
        why = "; ".join(r.get("failures") or []) or (r.get("message") or "")
        why = why.split(": registration failed: ")[-1]
        fail = f" ({why[:160].replace('|', '/')})" if r["failed"] and why else ""
        lines.append(f"| {r['name']} | {r['kind']} | {it.get('frame', '')}, {it.get('unit', '')} | {pose} | "
                     f"{clutter or '–'} | {r['frames']} | {r['exit']} | {r['failed']}{fail} | {r['interpolated']} | "
                     f"{_f(r['median_vertex_error_mm'])} | {_f(r['median_scan_distance_mm'], 3)} | "
                     f"{_f(r['stable_landmarks_mean_mm'])} | {_f(r['jitter_mm'], 3)} | "
                     f"{_f(float(np.median(cli)) if cli else float('nan'), 3)} |")
    lines += ["", "## Bad inputs (full method)", "",
              "A case passes when it ends in a clear message (exit 1 or 2, no mesh written) or in a flagged / "
              f"correct result (median narrow-face error ≤ {CORRECT_MM:.0f} mm), and never in a crash.", "",
              "| case | exit | message (first stderr line with \"error\", else the first) | flagged | result | verdict |", "|---|---|---|---|---|---|"]
    for b in d["bad_inputs"]:
        msg = (b["message"] or "").replace("|", "\\|")
        if b["exit"] == 0 and not any(w in msg.lower() for w in ("error", "warn", "interpolat", "fail")):
            msg = "– (exit 0: progress output only)"
        lines.append(f"| {b['case']} | {b['exit']} | {msg} | {'yes' if b['flagged'] else 'no'} | {b['detail']} | "
                     f"{b['verdict']} |")
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mien_training.evaluation.registration_benchmark",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--mien", type=Path, default=TRAINING_ROOT.parent / "target" / "release" / "mien")
    ap.add_argument("--bundle", default="ict-mae")
    ap.add_argument("--small", action="store_true", help="2 static scans, one 12-frame sequence (a few minutes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ",".join(METHODS))
    ap.add_argument("--root", type=Path, default=DEFAULT_ROOT)
    ap.add_argument("--out", type=Path, default=None, help="report .md (default reports/registration.md; "
                    "with --small runs/scan_bench/registration_small.md)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per mien register call")
    ap.add_argument("--markdown-from", type=Path, default=None, metavar="REPORT.json",
                    help="only re-render REPORT.md from its REPORT.json (no measurement)")
    a = ap.parse_args(argv)
    if a.markdown_from:
        a.markdown_from.with_suffix(".md").write_text(_markdown(json.loads(a.markdown_from.read_text())))
        return 0
    out = a.out or (DEFAULT_ROOT / "registration_small.md" if a.small else DEFAULT_OUT)
    cfg = BenchmarkConfig(mien=a.mien.resolve(), bundle=a.bundle, small=a.small, seed=a.seed,
                          methods=tuple(m for m in a.methods.split(",") if m), root=a.root, out=out, timeout_s=a.timeout)
    try:
        data = run_benchmark(cfg)
    except RuntimeError as e:
        print(f"registration benchmark: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"report": shown_path(out), "goal_check": data["goal_check"], "seconds": data["seconds"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
