"""The Rust cross-check fixture of a GAN bundle (``training/tests/fixtures/gan_reference.json``).

``parity_cases``: the codes it checks (prior mean, every emotion preset, a few visemes on preset
identities, random prior samples); ``write_parity_fixture``: PyTorch vertices (fp16-rounded weights,
float32 arithmetic, mm) of those cases at every ``FIXTURE_VERTEX_STEP``-th vertex plus whole-mesh
checksums, which ``crates/mien-model/tests/gan_bundle.rs`` compares with the Rust runtime within
``parity_tolerance`` of the error ONNX Runtime (Python) shows at export.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from torch import nn

from ..bundles.gan import FACTORS
from ..bundles.ort import ort_session
from ..report_files import shown_path
from .gan_checks import as_numpy, run_torch, sample_prior

__all__ = ["FIXTURE_VERTEX_STEP", "FIXTURE_TOLERANCE_MM", "parity_cases", "write_parity_fixture", "parity_tolerance"]

FIXTURE_VERTEX_STEP = 61
FIXTURE_TOLERANCE_MM = 1e-3


def parity_cases(*, priors: Mapping[str, tuple[np.ndarray, np.ndarray]], presets: Sequence[dict],
                 n_random: int = 2, seed: int = 7) -> list[dict]:
    """The fixture's cases: the prior mean, every emotion preset, a few visemes (on a preset
    identity, with an emotion), and random prior samples. Each case names the presets it uses
    (applied at t = 1: the preset code itself) and holds the full codes."""
    mean = {f: np.asarray(priors[f][0], np.float64) for f in FACTORS}
    by_group: dict[str, list[dict]] = {}
    for p in presets:
        by_group.setdefault(p["group"], []).append(p)

    def case(name: str, use: Sequence[dict]) -> dict:
        codes = {f: mean[f].copy() for f in FACTORS}
        for p in use:
            codes[p["factor"]] = as_numpy(p["code"])
        return {"name": name, "presets": {p["factor"]: p["name"] for p in use}, "codes": codes}

    cases = [case("prior_mean", [])]
    for p in by_group.get("emotion", []):
        cases.append(case(p["name"], [p]))
    ids = by_group.get("identity", [])
    vis = by_group.get("viseme", [])
    emo = [p for p in by_group.get("emotion", []) if p["name"] != "neutral"]
    pick = [v for v in vis if v["name"] in ("viseme_PP", "viseme_aa", "viseme_oh", "viseme_O")] or vis[:3]
    for k, v in enumerate(pick[:3]):
        use = ([ids[k % len(ids)]] if ids else []) + [v]
        cases.append(case(f"{use[0]['name']}+{v['name']}" if ids else v["name"], use))
    if ids and emo and vis:
        use = [ids[-1], emo[0], vis[-1]]
        cases.append(case("+".join(p["name"] for p in use), use))
    rnd = sample_prior(priors=priors, count=n_random, seed=seed)
    for k in range(n_random):
        cases.append({"name": f"random_{k}", "presets": {}, "codes": {f: rnd[f][k].astype(np.float64) for f in FACTORS}})
    for c in cases:  # the runtime feeds float32
        c["codes"] = {f: np.asarray(v, np.float32).astype(np.float64) for f, v in c["codes"].items()}
    return cases


def write_parity_fixture(*, path: Path, bundle: Path, generator16: nn.Module, generator32: nn.Module,
                         cases: Sequence[dict], tolerance_mm: float | None = None,
                         step: int = FIXTURE_VERTEX_STEP, bundle_label: str = "assets/models/ict-gan") -> dict:
    """Write the Rust cross-check fixture: PyTorch vertices (fp16-rounded weights, float32
    arithmetic) of ``cases`` at every ``step``-th vertex, whole-mesh checksums, and per case the
    fp16-vs-fp32 weight effect (so a reader sees the tolerance is well below it).

    Each case is also run through ONNX Runtime (Python) at batch 1, as the Rust runtime runs it;
    ``tolerance_mm`` None derives the tolerance from that error (``parity_tolerance``)."""
    n = None
    out_cases = []
    sess = ort_session(bundle / "decoder.onnx")
    ort_err = 0.0
    for c in cases:
        codes = {f: c["codes"][f][None] for f in FACTORS}
        x16 = run_torch(generator16, codes)[0].astype(np.float64)
        x32 = run_torch(generator32, codes)[0].astype(np.float64)
        y = sess.run(None, {f: np.asarray(v, np.float32) for f, v in codes.items()})[0][0]
        ort_err = max(ort_err, float(np.abs(y - x16).max()))
        n = x16.shape[0]
        idx = np.unique(np.concatenate([np.arange(0, n, step), [n - 1]]))
        flat = x16.reshape(-1)
        out_cases.append({
            "name": c["name"], "presets": dict(c["presets"]),
            "codes": {f: [float(v) for v in c["codes"][f]] for f in FACTORS},
            "vertices": [[round(float(v), 6) for v in x16[i]] for i in idx],
            "checksum_sum": float(flat.sum()), "checksum_abs_sum": float(np.abs(flat).sum()),
            "checksum_weighted": float((flat * np.arange(1, flat.size + 1) / flat.size).sum()),
            "fp16_vs_fp32_weights_max_abs_mm": float(np.abs(x16 - x32).max()),
        })
    files = {f: hashlib.sha256((bundle / f).read_bytes()).hexdigest() for f in ("decoder.onnx", "manifest.json")}
    if tolerance_mm is None:
        tolerance_mm = parity_tolerance(ort_err)
    doc = {
        "description": "GAN generator reference: PyTorch forward (CPU, float32 arithmetic) of the fp16-rounded"
                       " weights that decoder.onnx stores, for the codes of each case; vertices in mm at"
                       " vertex_indices (rounded to 1e-6 mm). checksum_weighted = sum_k x_flat[k] * (k + 1) / (3 n)."
                       " Rust ORT must agree within tolerance_mm; fp16_vs_fp32_weights_max_abs_mm shows how far the"
                       " unrounded fp32 generator lies.",
        "bundle": bundle_label, "vertex_count": int(n), "factors": list(FACTORS), "tolerance_mm": tolerance_mm,
        "vertex_indices": [int(i) for i in idx], "sha256": files, "cases": out_cases,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, separators=(",", ":")) + "\n")
    return {"path": shown_path(path), "bytes": path.stat().st_size, "cases": len(out_cases), "vertices": int(len(idx)),
            "ort_python_batch1_max_abs_mm": ort_err, "tolerance_mm": tolerance_mm}


def parity_tolerance(measured_mm: float) -> float:
    """Tolerance of the Rust parity test: 10x the ORT-vs-PyTorch error measured at export
    (same fp16-rounded weights, float32 arithmetic: summation order only), at least 1e-4 mm
    (~13 float32 ulps of a 100 mm coordinate) and at most ``FIXTURE_TOLERANCE_MM`` (1e-3 mm)."""
    return float(min(FIXTURE_TOLERANCE_MM, max(1e-4, 10.0 * measured_mm)))
