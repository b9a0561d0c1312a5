#!/usr/bin/env python3
"""End-to-end slider benchmark of the real mien window (Xvfb + lavapipe + xdotool).

Starts a virtual X server, opens the editor on a bundle with ``MIEN_FRAME_LOG`` set
(crates/mien-app/src/ui/frame_log.rs), waits for the model face, then drags the component-0
slider of the ``expression`` factor (else the first factor) with the X pointer — press,
``--moves`` pointer moves at ``--rate`` Hz across the slider, release — and reads the
per-frame log back. Everything the user waits for is inside the figures: egui input,
the edit command, the model worker's decode (ONNX Runtime), the upload, the viewport
frame (the preview while dragging), egui's paint of the whole window and the present.

Reported (ms; min / median / p90 / mean):
- **slider -> frame**: per decode request made during the drag, from the start of the
  frame that sent it to the start of the frame after the first one that showed it (that
  frame has been painted and presented by then);
- **frame time**: intervals between frame starts while the pointer is held;
- the share of drag frames drawn as preview, and the face updates per second.

With ``--hover`` the pointer only moves over the viewport (no button held): egui repaints
every frame but nothing 3D changes, so the frame time is the window's floor (egui's paint
and the present alone).

Usage (after ``cargo build --release -p mien-app``; needs Xvfb and xdotool, which
``scripts/setup.sh --dev`` installs):

    python3 scripts/bench_window_drag.py --bundle ict-gan --bundle ict-mae [--size 1280x800]

Exits 2 with a message when a tool is missing or the window never shows the model.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True, kw_only=True)
class DragResult:
    bundle: str
    latency_ms: list[float]
    frame_ms: list[float]
    preview_share: float
    updates_per_s: float
    drag_s: float


def stats_line(values: list[float]) -> str:
    if not values:
        return "no samples"
    v = sorted(values)
    q = lambda p: v[round((len(v) - 1) * p)]  # noqa: E731
    return (f"min {v[0]:7.2f}  median {q(0.5):7.2f}  p90 {q(0.9):7.2f}  "
            f"mean {statistics.fmean(v):7.2f} ms  (n = {len(v)})")


def fail(message: str) -> "NoReturn":  # type: ignore[name-defined]
    print(f"bench_window_drag: {message}", file=sys.stderr)
    sys.exit(2)


def read_log(path: Path) -> list[dict]:
    rows = []
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            pass  # a line being written
    return rows


def xdotool(*args: str, env: dict) -> str:
    return subprocess.run(["xdotool", *args], env=env, check=True,
                          capture_output=True, text=True).stdout


def start_xvfb(*, size: tuple[int, int], work: Path) -> tuple[subprocess.Popen, str]:
    for n in range(90, 140):
        if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists():
            display = f":{n}"
            break
    else:
        fail("no free X display number")
    proc = subprocess.Popen(["Xvfb", display, "-screen", "0", f"{size[0]}x{size[1]}x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=open(work / "xvfb.log", "w"))
    for _ in range(100):
        if Path(f"/tmp/.X11-unix/X{display[1:]}").exists():
            return proc, display
        time.sleep(0.05)
    proc.kill()
    fail("Xvfb did not start")


def run_one(*, bundle: str, size: tuple[int, int], moves: int, rate: float, binary: Path, work: Path,
            hover: bool = False) -> DragResult:
    bundle_dir = (ROOT / "assets" / "models" / bundle) if not Path(bundle).is_dir() else Path(bundle)
    if not (bundle_dir / "manifest.json").is_file():
        fail(f"no bundle at {bundle_dir}")
    log_path = work / f"frames-{bundle_dir.name}.jsonl"
    xvfb, display = start_xvfb(size=size, work=work)
    env = dict(os.environ)
    env.update({
        "DISPLAY": display,
        "MIEN_FRAME_LOG": str(log_path),
        "MIEN_DEFAULT_MODEL": str(bundle_dir),
        "MIEN_AUTOSAVE": str(work / "autosave.mien.json"),
        "XDG_STATE_HOME": str(work / "state"),
        "ORT_DYLIB_PATH": env.get("ORT_DYLIB_PATH",
                                  str(ROOT / "third_party/onnxruntime/lib/libonnxruntime.so.1.31.1")),
    })
    env.pop("WAYLAND_DISPLAY", None)
    app = subprocess.Popen([str(binary), "--size", f"{size[0]}x{size[1]}"], env=env,
                           stdout=open(work / f"mien-{bundle_dir.name}.log", "w"), stderr=subprocess.STDOUT)
    try:
        # Wait for the model face and the slider layout.
        slider = None
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            rows = read_log(log_path)
            if rows and rows[-1]["shown"] > 0 and rows[-1]["requested"] == rows[-1]["shown"]:
                places = rows[-1].get("sliders", [])
                face_a = [p for p in places if p["face"] == 0]
                pick = [p for p in face_a if p["factor"] == "expression"] or face_a
                if pick:
                    slider = pick[0]
                    break
            if app.poll() is not None:
                fail(f"mien exited with {app.returncode}; see {work}")
            time.sleep(0.2)
        if slider is None:
            fail(f"the window never showed the model and its sliders within 120 s; see {work}")
        time.sleep(1.0)  # let the first full-quality frames settle

        wid = xdotool("search", "--sync", "--onlyvisible", "--name", "mien", env=env).split()[0]
        geo = xdotool("getwindowgeometry", "--shell", wid, env=env)
        g = dict(line.split("=", 1) for line in geo.split())
        wx, wy = int(g["X"]), int(g["Y"])
        left, top, right, bottom = slider["rect"]
        # egui points = pixels under Xvfb (pixels_per_point 1). Drag over the middle 60 %.
        cy = wy + (top + bottom) / 2
        x0, x1 = wx + left + 0.2 * (right - left), wx + left + 0.8 * (right - left)
        if hover:
            # Over the middle of the viewport (right of the side panel), no button held.
            vx0, vx1 = wx + right + 0.25 * (size[0] - right), wx + right + 0.75 * (size[0] - right)
            x0, x1, cy = vx0, vx1, wy + size[1] / 2
        rows_before = len(read_log(log_path))
        t_start = time.monotonic()
        xdotool("mousemove", str(round(x0)), str(round(cy)), env=env)
        time.sleep(0.1)
        if not hover:
            xdotool("mousedown", "1", env=env)
        for i in range(moves):
            phase = 0.5 - 0.5 * math.cos(2 * math.pi * i / max(moves / 2, 1))
            xdotool("mousemove", str(round(x0 + phase * (x1 - x0))), str(round(cy)), env=env)
            target = t_start + 0.1 + (i + 1) / rate
            time.sleep(max(0.0, target - time.monotonic()))
        rows_after = len(read_log(log_path))
        if not hover:
            xdotool("mouseup", "1", env=env)
        time.sleep(1.5)
    finally:
        app.terminate()
        try:
            app.wait(timeout=10)
        except subprocess.TimeoutExpired:
            app.kill()
        xvfb.terminate()
        xvfb.wait(timeout=10)

    rows = read_log(log_path)
    if hover:
        idx = list(range(rows_before, min(rows_after, len(rows))))
        if len(idx) < 10:
            fail(f"only {len(idx)} frames during the hover; see {work}")
        frame_ms = [rows[i + 1]["t_ms"] - rows[i]["t_ms"] for i in idx[:-1]]
        return DragResult(bundle=bundle_dir.name, latency_ms=[], frame_ms=frame_ms, preview_share=0.0,
                          updates_per_s=0.0, drag_s=(rows[idx[-1]]["t_ms"] - rows[idx[0]]["t_ms"]) / 1e3)
    drag = [i for i, r in enumerate(rows) if r["pointer_down"]]
    if len(drag) < 10:
        fail(f"only {len(drag)} frames saw the pointer held; the drag did not reach the window ({work})")
    first, last = drag[0], drag[-1]
    latencies = []
    for k in range(first, last + 1):
        req = rows[k]["requested"]
        if req <= rows[k - 1]["requested"]:
            continue
        for j in range(k, len(rows) - 1):
            if rows[j]["shown"] >= req:
                latencies.append(rows[j + 1]["t_ms"] - rows[k]["t_ms"])
                break
    frame_ms = [rows[i + 1]["t_ms"] - rows[i]["t_ms"] for i in range(first, last)]
    drag_s = (rows[last]["t_ms"] - rows[first]["t_ms"]) / 1e3
    shown = {rows[i]["shown"] for i in range(first, last + 1)}
    previews = sum(rows[i]["quality"] == "preview" for i in range(first, last + 1))
    if not latencies:
        fail(f"the drag made no decode request (is the slider at {slider['rect']}?); see {work}")
    return DragResult(bundle=bundle_dir.name, latency_ms=latencies, frame_ms=frame_ms,
                      preview_share=previews / (last - first + 1),
                      updates_per_s=(len(shown) - 1) / max(drag_s, 1e-9), drag_s=drag_s)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bundle", action="append", help="bundle id under assets/models or a folder (repeatable)")
    ap.add_argument("--size", default="1280x800", help="window size WxH")
    ap.add_argument("--moves", type=int, default=240, help="pointer moves during the drag")
    ap.add_argument("--rate", type=float, default=60.0, help="pointer moves per second")
    ap.add_argument("--binary", type=Path, default=ROOT / "target/release/mien")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument("--hover", action="store_true",
                    help="only move the pointer over the viewport: the window's frame floor")
    a = ap.parse_args(argv)
    for tool in ("Xvfb", "xdotool"):
        if shutil.which(tool) is None:
            fail(f"{tool} is not installed (scripts/setup.sh --dev installs it)")
    if not a.binary.is_file():
        fail(f"{a.binary} not found: build it with `cargo build --release -p mien-app`")
    w, h = (int(v) for v in a.size.split("x"))
    bundles = a.bundle or ["ict-gan", "ict-mae"]
    results = []
    keep = os.environ.get("MIEN_DRAG_KEEP")
    with (contextlib.nullcontext(keep) if keep else tempfile.TemporaryDirectory(prefix="mien-drag-")) as tmp:
        for b in bundles:
            work = Path(tmp) / Path(b).name
            work.mkdir()
            r = run_one(bundle=b, size=(w, h), moves=a.moves, rate=a.rate, binary=a.binary, work=work,
                        hover=a.hover)
            results.append(r)
            what = "hover" if a.hover else "drag"
            print(f"{r.bundle} ({w}x{h} window, {a.moves} pointer moves at {a.rate:g} Hz, {what} {r.drag_s:.1f} s):")
            if a.hover:
                print(f"  frame time        {stats_line(r.frame_ms)}")
                continue
            print(f"  slider -> frame   {stats_line(r.latency_ms)}")
            print(f"  frame time        {stats_line(r.frame_ms)}")
            print(f"  preview frames    {100 * r.preview_share:.0f} %   face updates {r.updates_per_s:.1f} /s")
    if a.json:
        a.json.write_text(json.dumps([r.__dict__ for r in results], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
