"""The GAN export's checks of a written ``decoder.onnx`` against the PyTorch generator it came from.

``compare_outputs`` (ONNX Runtime vs PyTorch with the fp16-rounded and with the fp32 weights, mm),
``batch_shapes_ok``, ``ort_cast_folding`` (the fp16 weights' Casts are folded by ONNX Runtime),
``ort_latency`` (batch-1 decode, ms), ``preset_effects`` (what each preset does to the prior-mean face,
mm), and the helpers they share: ``run_torch`` (codes -> vertices (B, n, 3) float32 mm),
``sample_prior``, ``as_numpy``.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import onnx
import torch
from onnx import TensorProto
from torch import nn

from ..bundles.gan import FACTORS
from ..bundles.ort import ort_session

__all__ = ["as_numpy", "run_torch", "compare_outputs", "sample_prior", "preset_effects", "ort_cast_folding",
           "ort_latency", "batch_shapes_ok"]


def as_numpy(x: Any) -> np.ndarray:
    """A tensor or array-like as a float64 numpy array."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().double().numpy()
    return np.asarray(x, np.float64)


def run_torch(generator: nn.Module, codes: Mapping[str, np.ndarray]) -> np.ndarray:
    """(B, n, 3) float32 mm vertices of ``generator`` for per-factor codes (B, d)."""
    with torch.no_grad():
        y = generator(*(torch.as_tensor(np.asarray(codes[f], np.float32)) for f in FACTORS))
    return y.float().numpy()


def compare_outputs(*, path: Path, generator16: nn.Module, generator32: nn.Module,
                    codes: Mapping[str, np.ndarray], chunk: int = 64) -> dict:
    """ONNX Runtime vs PyTorch (fp16-rounded weights and original fp32) on a batch of codes.

    Max abs coordinate errors (mm) and, for fp16 vs fp32, the max / mean vertex distance."""
    s = ort_session(path)
    b = int(np.asarray(codes[FACTORS[0]]).shape[0])
    e16, e32, w_max, w_mean, fin = 0.0, 0.0, 0.0, [], True
    for a in range(0, b, chunk):
        part = {f: np.asarray(codes[f][a:a + chunk], np.float32) for f in FACTORS}
        y = s.run(None, part)[0]
        t16 = run_torch(generator16, part)
        t32 = run_torch(generator32, part)
        fin &= bool(np.all(np.isfinite(y)))
        e16 = max(e16, float(np.abs(y - t16).max()))
        e32 = max(e32, float(np.abs(y - t32).max()))
        d = np.linalg.norm(t16.astype(np.float64) - t32, axis=-1)
        w_max = max(w_max, float(d.max()))
        w_mean.append(float(d.mean()))
    return {"codes": b, "ort_vs_torch_fp16_weights_max_abs_mm": e16, "ort_vs_torch_fp32_max_abs_mm": e32,
            "torch_fp16_vs_fp32_max_vertex_mm": w_max, "torch_fp16_vs_fp32_mean_vertex_mm": float(np.mean(w_mean)),
            "ort_finite": fin}


def sample_prior(*, priors: Mapping[str, tuple[np.ndarray, np.ndarray]], count: int, seed: int) -> dict:
    """``count`` codes per factor drawn from the diagonal Gaussian priors."""
    rng = np.random.default_rng(seed)
    return {f: (priors[f][0] + rng.standard_normal((count, len(priors[f][0]))) * priors[f][1]).astype(np.float32)
            for f in FACTORS}


def preset_effects(*, generator: nn.Module, priors: Mapping[str, tuple[np.ndarray, np.ndarray]],
                   presets: Sequence[dict], region: int) -> dict[str, dict]:
    """Per preset: mean / max vertex displacement (mm, evaluation region) of the prior-mean face
    with that preset applied (t = 1) against the prior-mean face (neutral preset for emotions
    and ``viseme_sil`` for visemes, when present)."""
    mean = {f: np.asarray(priors[f][0], np.float32)[None] for f in FACTORS}
    base = run_torch(generator, mean)[0][:region]
    names = {p["name"]: p for p in presets}
    refs = {}
    for group, ref in (("emotion", "neutral"), ("viseme", "viseme_sil")):
        if ref in names:
            c = {f: v.copy() for f, v in mean.items()}
            c[names[ref]["factor"]] = np.asarray(as_numpy(names[ref]["code"]), np.float32)[None]
            refs[group] = (ref, run_torch(generator, c)[0][:region])
    out = {}
    for p in presets:
        c = {f: v.copy() for f, v in mean.items()}
        c[p["factor"]] = np.asarray(as_numpy(p["code"]), np.float32)[None]
        x = run_torch(generator, c)[0][:region]
        d0 = np.linalg.norm(x - base, axis=-1)
        e = {"vs_prior_mean_mean_mm": float(d0.mean()), "vs_prior_mean_max_mm": float(d0.max())}
        if p["group"] in refs and refs[p["group"]][0] != p["name"]:
            d1 = np.linalg.norm(x - refs[p["group"]][1], axis=-1)
            e.update({"vs": refs[p["group"]][0], "vs_ref_mean_mm": float(d1.mean()), "vs_ref_max_mm": float(d1.max())})
        out[p["name"]] = e
    return out


def ort_cast_folding(path: Path) -> dict:
    """Weight casts (``Cast`` nodes fed by an initializer) and fp16 initializers before / after
    ONNX Runtime's constant folding (basic level, a subset of what the runtime applies):
    proves the casts are folded and inference runs on float32 weights."""

    def weight_casts(m: onnx.ModelProto) -> int:
        inits = {i.name for i in m.graph.initializer}
        return sum(n.op_type == "Cast" and n.input[0] in inits for n in m.graph.node)

    m = onnx.load(str(path))
    with tempfile.TemporaryDirectory() as d:
        opt = Path(d) / "optimized.onnx"
        ort_session(path, optimized_path=opt, level="basic")
        o = onnx.load(str(opt))
    return {"cast_nodes": weight_casts(m), "cast_nodes_after_ort_folding": weight_casts(o),
            "fp16_initializers_after_ort_folding": sum(i.data_type == TensorProto.FLOAT16 for i in o.graph.initializer),
            "nodes": len(m.graph.node), "nodes_after_ort_folding": len(o.graph.node),
            "ops_after_ort_folding": sorted({n.op_type for n in o.graph.node})}


def ort_latency(path: Path, *, factor_dims: Mapping[str, int], runs: int = 100, threads: int = 1) -> dict:
    """Batch-1 decode time of ONNX Runtime (Python, ``threads`` threads): median and p90, ms."""
    s = ort_session(path, threads=threads)
    rng = np.random.default_rng(1)
    feeds = {f: rng.standard_normal((1, int(factor_dims[f]))).astype(np.float32) for f in FACTORS}
    for _ in range(5):
        s.run(None, feeds)
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        s.run(None, feeds)
        ts.append(1e3 * (time.perf_counter() - t0))
    ts.sort()
    return {"threads": threads, "runs": runs, "median_ms": statistics.median(ts), "p90_ms": ts[int(0.9 * len(ts))],
            "min_ms": ts[0]}


def batch_shapes_ok(path: Path, *, factor_dims: Mapping[str, int], n_vertices: int) -> bool:
    """Whether the graph decodes batches of 1 and 3 to (B, n_vertices, 3) float32."""
    s = ort_session(path)
    for b in (1, 3):
        y = s.run(None, {f: np.zeros((b, int(factor_dims[f])), np.float32) for f in FACTORS})[0]
        if y.shape != (b, n_vertices, 3) or y.dtype != np.float32:
            return False
    return True
