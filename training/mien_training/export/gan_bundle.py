"""Export a trained label-conditioned GAN (``mien_training.gan``) into the bundle
``assets/models/ict-gan/`` (docs/bundle-format.md, format v1, ``kind: "gan"``).

    cd training
    python -m mien_training.export.gan_bundle --run runs/gan/full --out ../assets/models/ict-gan

What it writes:

- ``decoder.onnx``: the generator ``(identity, expression, viseme, noise) -> vertices``,
  opset 17, inputs ``[-1, d]`` float32, output ``vertices [-1, 9409, 3]`` float32 mm. Every
  float initializer with >= ``FP16_MIN_ELEMENTS`` entries is stored as float16 and followed
  by a ``Cast`` to float32 (ONNX Runtime folds the casts when the session is created; the
  export checks that no ``Cast`` survives its constant folding), except the generator's
  reference mesh, which stays float32 (mm-sized values, fp16 would cost ~0.03 mm). The
  graph is traced without constant folding, so each fp16 initializer is exactly one of the
  generator's fp16-rounded tensors (``round_generator_fp16``): PyTorch with rounded weights
  and the ONNX graph describe the same model; the export measures both that and the
  fp16-vs-fp32 vertex error.
- ``manifest.json``: factors identity/expression/viseme/noise with their priors (N(0, I)
  unless the run's config says otherwise), the template, the fixed label codes as presets
  (each emotion: group ``emotion``, factor ``expression``; each viseme: group ``viseme``,
  factor ``viseme``; a few training identities: group ``identity``). No encoder.
- ``template.obj``: the corpus template (the same mesh as ``ict-mae``).
- ``MODEL_CARD.md``: data, architecture and settings (from the checkpoint's config), label
  design, steps, metrics of ``training/reports/gan.json`` ("not yet evaluated" without it),
  export checks, weaknesses.

Also writes the Rust cross-check fixture ``training/tests/fixtures/gan_reference.json``
(PyTorch vertices, fp16-rounded weights, at a vertex subset + whole-mesh checksums) and the
export figures ``training/reports/gan_export.json``.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import statistics
import shlex
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import onnx
import torch
from onnx import TensorProto, numpy_helper
from torch import nn

from .. import REPO_ROOT, TRAINING_ROOT
from ..gan.checkpoint import history_path, load_checkpoint, run_dir_of, run_history, sanity_path
from ..gan.weight_average import AVERAGED_FROM
from .bundle import MAX_FILE_BYTES, _io_entries, write_obj
from .onnx_export import FP16_MIN_ELEMENTS, OPSET, _export, _name_outputs, _to_fp16_initializers, graph_io

__all__ = [
    "FACTORS", "GanTemplate", "corpus_template", "round_generator_fp16", "export_generator",
    "label_presets", "factor_priors", "write_gan_bundle", "ort_cast_folding", "ort_latency",
    "compare_outputs", "run_checks", "run_history", "parity_cases", "parity_tolerance", "write_parity_fixture", "gan_model_card", "export_run",
    "BundleGenerator", "read_gan_manifest", "load_bundle_generator", "main",
]

FACTORS = ("identity", "expression", "viseme", "noise")
FIXTURE = TRAINING_ROOT / "tests" / "fixtures" / "gan_reference.json"
DEFAULT_RUN = TRAINING_ROOT / "runs" / "gan" / "full"
DEFAULT_OUT = REPO_ROOT / "assets" / "models" / "ict-gan"
DEFAULT_METRICS = TRAINING_ROOT / "reports" / "gan.json"
DEFAULT_REPORT = TRAINING_ROOT / "reports" / "gan_export.json"
N_IDENTITY_PRESETS = 6
FIXTURE_VERTEX_STEP = 61
FIXTURE_TOLERANCE_MM = 1e-3
BUNDLE_FILES = ("manifest.json", "MODEL_CARD.md", "template.obj", "decoder.onnx")

FACTOR_DESCRIPTIONS = {
    "identity": "identity latent of the generator (who the face is); prior N(0, I)",
    "expression": "emotion code: 7 fixed label codes, one per emotion (the 'emotion' presets); prior N(0, I)",
    "viseme": "viseme code: 15 fixed label codes, silence + 14 visemes (the 'viseme' presets); prior N(0, I)",
    "noise": "unlabelled noise input of the generator (variation the labels do not explain); prior N(0, I)",
}
IO_MEANINGS = {
    "identity": "identity code", "expression": "expression (emotion) code", "viseme": "viseme code",
    "noise": "noise code", "vertices": "vertex positions in mm, template order",
}


# ------------------------------------------------------------------------------ template
@dataclass(frozen=True, kw_only=True)
class GanTemplate:
    """The bundle's reference mesh: positions (n, 3) mm, triangles (m, 3), one UV per vertex,
    68 landmark vertex indices, evaluation region = vertices ``0..eval_vertex_count-1``."""

    positions: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray
    landmarks: np.ndarray
    eval_vertex_count: int
    source: str = ""

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])


def corpus_template(*, config: Any | None = None) -> tuple[GanTemplate, str]:
    """The corpus template (the one ``ict-mae`` ships) and the corpus cache folder name.

    Loads the cached corpus of ``config`` (default ``CorpusConfig()``, the full corpus the
    GAN is trained on; a cached corpus loads in ~2 s)."""
    from ..config import CorpusConfig
    from ..corpus import build_corpus

    c = build_corpus(config=config if config is not None else CorpusConfig())
    t = c.template
    tpl = GanTemplate(positions=np.asarray(t.positions, np.float64), triangles=np.asarray(t.triangles, np.int64),
                      uvs=np.asarray(t.uvs, np.float64), landmarks=np.asarray(t.landmarks, np.int64),
                      eval_vertex_count=int(t.eval_vertex_count), source="mien_training.corpus template")
    return tpl, (c.cache_path.name if c.cache_path is not None else "")


# ------------------------------------------------------------------------------ fp16 + ONNX
def _reference_buffers(module: nn.Module, *, n_vertices: int) -> dict[str, torch.Tensor]:
    """Float buffers with 3 n entries (the reference mesh): kept in float32."""
    return {name: b for name, b in module.named_buffers()
            if b.is_floating_point() and b.numel() == 3 * n_vertices}


def round_generator_fp16(*, generator: nn.Module, n_vertices: int,
                         min_elements: int = FP16_MIN_ELEMENTS) -> tuple[nn.Module, list[str]]:
    """A copy of ``generator`` whose float parameters/buffers with >= ``min_elements`` entries
    are rounded to fp16 precision (the reference-mesh buffers excepted, they stay float32).

    Returns (rounded copy in eval mode, names of the tensors kept in float32)."""
    g = copy.deepcopy(generator).eval()
    keep = set(_reference_buffers(g, n_vertices=n_vertices))
    with torch.no_grad():
        for name, t in list(g.named_parameters()) + list(g.named_buffers()):
            if t.is_floating_point() and t.numel() >= min_elements and name not in keep:
                t.copy_(t.half().float())
    return g, sorted(keep)


class _GeneratorGraph(nn.Module):
    """Export wrapper: (identity, expression, viseme, noise) -> vertices (B, n, 3) float32 mm."""

    def __init__(self, generator: nn.Module) -> None:
        super().__init__()
        self.generator = generator

    def forward(self, identity: torch.Tensor, expression: torch.Tensor, viseme: torch.Tensor,
                noise: torch.Tensor) -> torch.Tensor:
        return self.generator(identity, expression, viseme, noise)


def export_generator(*, generator: nn.Module, path: Path, factor_dims: Mapping[str, int], n_vertices: int,
                     fp16: bool = True, min_elements: int = FP16_MIN_ELEMENTS) -> dict:
    """Write ``generator`` (already fp16-rounded for ``fp16=True``) as ONNX to ``path``.

    Returns conversion figures: how many initializers/elements are fp16 and fp32, which were
    kept in fp32, and the largest change the fp16 conversion made (0 when the generator was
    rounded with ``round_generator_fp16``: the graph is then exactly the rounded model)."""
    dims = [int(factor_dims[f]) for f in FACTORS]
    graph = _GeneratorGraph(generator).eval()
    args = tuple(torch.zeros(2, d) for d in dims)
    dyn = {name: {0: "batch"} for name in (*FACTORS, "vertices")}
    model = _export(graph, args, input_names=list(FACTORS), output_names=["vertices"], dynamic_axes=dyn,
                    constant_folding=False)
    _name_outputs(model, {**{f: [-1, d] for f, d in zip(FACTORS, dims)}, "vertices": [-1, n_vertices, 3]})
    refs = [b.detach().cpu().numpy().astype(np.float32).ravel()
            for b in _reference_buffers(generator, n_vertices=n_vertices).values()]
    keep, conv_err, n16, e16, n32, e32 = [], 0.0, 0, 0, 0, 0
    for init in model.graph.initializer:
        arr = numpy_helper.to_array(init)
        is_ref = init.data_type == TensorProto.FLOAT and arr.size == 3 * n_vertices and any(
            np.array_equal(arr.ravel(), r) for r in refs)
        if init.data_type == TensorProto.FLOAT and arr.size >= min_elements and not is_ref and fp16:
            conv_err = max(conv_err, float(np.abs(arr.astype(np.float16).astype(np.float32) - arr).max()))
            n16, e16 = n16 + 1, e16 + int(arr.size)
        else:
            if is_ref:
                keep.append(init.name)
            n32, e32 = n32 + 1, e32 + int(arr.size)
    if not np.isfinite(conv_err):
        raise ValueError("a weight exceeds the float16 range (|w| > 65504): export with fp16=False")
    if fp16:
        model = _to_fp16_initializers(model, min_elements=min_elements, keep=tuple(keep))
    model.producer_name = "mien_training"
    model.doc_string = "mien GAN generator: (identity, expression, viseme, noise) -> vertices (mm)"
    onnx.checker.check_model(model)
    onnx.save(model, path)
    return {"opset": OPSET, "fp16_initializers": n16, "fp16_elements": e16, "fp32_initializers": n32,
            "fp32_elements": e32, "kept_fp32": keep, "fp16_conversion_max_change": conv_err,
            "bytes": path.stat().st_size}


def ort_session(path: Path, *, threads: int = 1, optimized_path: Path | None = None,
                level: str = "all"):
    """An ONNX Runtime CPU session (``threads`` intra-op threads, like the Rust runtime's 1)."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.graph_optimization_level = {"basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
                                   "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL}[level]
    if optimized_path is not None:
        so.optimized_model_filepath = str(optimized_path)
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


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


# ------------------------------------------------------------------------------ manifest content
def _as_numpy(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().double().numpy()
    return np.asarray(x, np.float64)


def _preset_name(prefix: str, raw: str) -> str:
    raw = str(raw)
    return raw if raw.startswith(prefix) else f"{prefix}{raw}"


def label_presets(*, label_names: Mapping[str, Sequence[str]], fixed_codes: Mapping[str, Any],
                  factor_dims: Mapping[str, int], n_identities: int = N_IDENTITY_PRESETS) -> list[dict]:
    """The fixed label codes as manifest presets: every emotion (group ``emotion``, factor
    ``expression``, named like the emotion), every viseme (group ``viseme``, factor
    ``viseme``, named ``viseme_<name>``) and the first ``n_identities`` training identities
    (group ``identity``, ``identity_<name>``). Raises ``ValueError`` on a shape mismatch or a
    duplicate name."""
    out: list[dict] = []
    specs = (("expression", "emotion", "", "fixed training code of the emotion label {!r} (conditional GAN"
              " label); intensity t scales it"),
             ("viseme", "viseme", "viseme_", "fixed training code of the viseme label {!r} (conditional GAN"
              " label)"),
             ("identity", "identity", "identity_", "code of training identity {!r} (fixed identity code of the"
              " GAN training)"))
    for factor, group, prefix, desc in specs:
        if factor not in fixed_codes:
            continue
        codes = _as_numpy(fixed_codes[factor])
        names = list(label_names.get(factor, []))
        if factor == "identity":
            k = min(n_identities, codes.shape[0])
            codes = codes[:k]
            names = names[:k] if len(names) >= k else [f"{i:03d}" for i in range(k)]
        if codes.ndim != 2 or codes.shape[1] != int(factor_dims[factor]) or len(names) != codes.shape[0]:
            raise ValueError(f"fixed codes of {factor}: shape {codes.shape}, {len(names)} names, "
                             f"dim {factor_dims[factor]}")
        for name, code in zip(names, codes):
            if not np.all(np.isfinite(code)):
                raise ValueError(f"fixed code of {factor} {name!r} is not finite")
            out.append({"name": _preset_name(prefix, name), "group": group, "factor": factor,
                        "code": code, "description": desc.format(str(name))})
    seen: set[str] = set()
    for p in out:
        if p["name"] in seen:
            raise ValueError(f"duplicate preset name {p['name']!r}")
        seen.add(p["name"])
    return out


def factor_priors(*, factor_dims: Mapping[str, int], config: Mapping[str, Any] | None = None
                  ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """N(0, I) per factor, or the per-factor std of ``config["prior_std"]`` (a number or a
    mapping factor -> number) when the run's config sets one."""
    ps = (config or {}).get("prior_std", 1.0)
    out = {}
    for f in FACTORS:
        s = float(ps.get(f, 1.0)) if isinstance(ps, Mapping) else float(ps)
        d = int(factor_dims[f])
        out[f] = (np.zeros(d), np.full(d, s))
    return out


def write_gan_bundle(*, out: Path, generator: nn.Module, factor_dims: Mapping[str, int], template: GanTemplate,
                     priors: Mapping[str, tuple[np.ndarray, np.ndarray]], presets: Sequence[dict],
                     bundle_id: str = "ict-gan", display_name: str = "ICT label-conditioned GAN",
                     model_card: str = "", factor_descriptions: Mapping[str, str] = FACTOR_DESCRIPTIONS,
                     fp16: bool = True) -> tuple[dict, dict]:
    """Write the bundle folder ``out`` (template.obj, decoder.onnx, manifest.json, MODEL_CARD.md).

    ``generator`` is exported as is (round it first with ``round_generator_fp16``). Returns
    (manifest, ONNX conversion figures). Raises ``ValueError`` on inconsistent content or a
    file of ``MAX_FILE_BYTES`` or more."""
    out.mkdir(parents=True, exist_ok=True)
    stray = sorted(f.name for f in out.iterdir() if f.name not in BUNDLE_FILES)
    if stray:
        raise ValueError(f"{out} holds {stray}, which a GAN bundle does not have: export into an empty folder")
    n = template.vertex_count
    if template.uvs.shape != (n, 2) or template.triangles.ndim != 2 or template.triangles.shape[1] != 3:
        raise ValueError("template: positions, uvs and triangles disagree")
    if template.triangles.size and (template.triangles.min() < 0 or template.triangles.max() >= n):
        raise ValueError("template: triangle index out of range")
    if len(template.landmarks) and int(np.max(template.landmarks)) >= n:
        raise ValueError("template: landmark out of range")
    write_obj(out / "template.obj", template.positions, template.triangles, template.uvs)
    conv = export_generator(generator=generator, path=out / "decoder.onnx", factor_dims=factor_dims, n_vertices=n,
                            fp16=fp16)
    io = graph_io(out / "decoder.onnx")
    want_in = [(f, "float", [-1, int(factor_dims[f])]) for f in FACTORS]
    if io["inputs"] != want_in or io["outputs"] != [("vertices", "float", [-1, n, 3])]:
        raise ValueError(f"decoder.onnx I/O {io} differs from the bundle contract")
    meanings = {k: (f"{v} ({factor_dims[k]})" if k in factor_dims else v) for k, v in IO_MEANINGS.items()}
    factors = []
    for f in FACTORS:
        mu, sd = (np.asarray(a, np.float64) for a in priors[f])
        d = int(factor_dims[f])
        if mu.shape != (d,) or sd.shape != (d,) or not np.all(np.isfinite(mu)) or not np.all(sd > 0):
            raise ValueError(f"bad prior for {f}")
        factors.append({"name": f, "dim": d, "description": factor_descriptions[f],
                        "prior": {"mean": [float(x) for x in mu], "std": [float(x) for x in sd]}})
    dims = {f["name"]: f["dim"] for f in factors}
    mpresets = []
    for p in presets:
        code = np.asarray(_as_numpy(p["code"]), np.float32).astype(np.float64)
        if p["factor"] not in dims or code.shape != (dims[p["factor"]],) or not np.all(np.isfinite(code)):
            raise ValueError(f"bad preset {p['name']}")
        mpresets.append({"name": p["name"], "group": p["group"], "factor": p["factor"],
                         "code": [float(x) for x in code], "description": p.get("description", "")})
    manifest = {
        "format": "mien-bundle",
        "format_version": 1,
        "id": bundle_id,
        "display_name": display_name,
        "kind": "gan",
        "units": "mm",
        "model_card": "MODEL_CARD.md",
        "template": {
            "mesh": "template.obj",
            "vertex_count": int(n),
            "triangle_count": int(len(template.triangles)),
            "landmarks": [int(i) for i in template.landmarks],
            "evaluation_region": {"name": "narrow_face", "vertex_count": int(template.eval_vertex_count)},
        },
        "factors": factors,
        "presets": mpresets,
        "graphs": {"decoder": {"file": "decoder.onnx", "inputs": _io_entries(io["inputs"], meanings),
                               "outputs": _io_entries(io["outputs"], meanings)}},
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2, allow_nan=False) + "\n")
    (out / "MODEL_CARD.md").write_text(model_card)
    check_sizes(out)
    return manifest, conv


def read_gan_manifest(bundle: Path) -> tuple[dict, Path]:
    """(manifest, decoder.onnx path) of a GAN bundle folder; ``ValueError`` for a missing or damaged
    manifest, another kind of bundle, or no decoder graph (the file itself is not opened)."""
    try:
        man = json.loads((bundle / "manifest.json").read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{bundle}/manifest.json: cannot be read ({e})") from e
    if not isinstance(man, dict) or man.get("kind") != "gan":
        raise ValueError(f"{bundle}: kind {man.get('kind') if isinstance(man, dict) else None!r} is not gan")
    try:
        decoder = bundle / man["graphs"]["decoder"]["file"]
        man["factors"]
    except (KeyError, TypeError) as e:
        raise ValueError(f"{bundle}/manifest.json: no decoder graph or factors ({e!r})") from e
    if not decoder.is_file():
        raise ValueError(f"{bundle}: decoder {decoder.name} is missing")
    return man, decoder


@dataclass(frozen=True, kw_only=True)
class BundleGenerator:
    """The generator a GAN bundle ships, as a PyTorch module, with what the bundle says about it."""

    generator: nn.Module                          # mien_training.gan.generator.Generator, eval mode, float32
    priors: dict[str, tuple[np.ndarray, np.ndarray]]   # factor -> (mean, std) of the manifest
    presets: list[dict]                           # the manifest's presets (name, group, factor, code, description)
    manifest: dict


def load_bundle_generator(bundle: Path) -> BundleGenerator:
    """Rebuild the generator of a GAN bundle (``kind: gan``) from its ``decoder.onnx``.

    The graph ``write_gan_bundle`` writes is z = concat(factors) -> Gemm -> LeakyRelu -> Gemm -> Mul(scale)
    -> Reshape -> Add(reference); its initializers (float16 behind a Cast, or float32) are read back into a
    :class:`~mien_training.gan.generator.Generator` in float32, so the module computes what ONNX Runtime
    computes (up to summation order). For a shipped model whose training checkpoint is not at hand.
    Raises ``ValueError`` for a bundle that is not such a graph."""
    from ..gan.config import GeneratorConfig
    from ..gan.generator import Generator

    man, path = read_gan_manifest(bundle)
    try:
        factors = {f["name"]: f for f in man["factors"]}
    except (KeyError, TypeError) as e:
        raise ValueError(f"{bundle}/manifest.json: malformed factors ({e!r})") from e
    if tuple(factors) != FACTORS:
        raise ValueError(f"{bundle}: factors {list(factors)} are not {list(FACTORS)}")
    try:
        model = onnx.load(str(path))
    except Exception as e:  # noqa: BLE001 - protobuf's DecodeError and friends: a damaged file
        raise ValueError(f"{path}: not a readable ONNX model ({type(e).__name__}: {e})") from e
    inits = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    consts = {}
    for node in model.graph.node:
        if node.op_type == "Constant":
            for a in node.attribute:
                if a.name == "value":
                    consts[node.output[0]] = numpy_helper.to_array(a.t)
    produced = {o: n for n in model.graph.node for o in n.output}

    def value(name: str) -> np.ndarray:
        """An initializer, through the Cast that follows an fp16 one, as float32."""
        if name in inits:
            return inits[name].astype(np.float32)
        n = produced.get(name)
        if n is not None and n.op_type == "Cast" and n.input[0] in inits:
            return inits[n.input[0]].astype(np.float32)
        if name in consts:
            return consts[name].astype(np.float32)
        raise ValueError(f"{path}: {name} is not a constant of the graph")

    ops = [n for n in model.graph.node if n.op_type in ("Gemm", "LeakyRelu", "Mul", "Add")]
    gemms = [n for n in ops if n.op_type == "Gemm"]
    leaky = [n for n in ops if n.op_type == "LeakyRelu"]
    muls = [n for n in ops if n.op_type == "Mul"]
    adds = [n for n in ops if n.op_type == "Add" and n.output[0] == "vertices"]
    if len(gemms) != 2 or len(leaky) != 1 or len(muls) != 1 or len(adds) != 1:
        raise ValueError(f"{path}: not the two-layer generator graph of write_gan_bundle")
    for g in gemms:
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in g.attribute}
        if attrs.get("transB", 0) != 1 or attrs.get("alpha", 1.0) != 1.0 or attrs.get("beta", 1.0) != 1.0:
            raise ValueError(f"{path}: unexpected Gemm attributes {attrs}")
    w1, b1 = value(gemms[0].input[1]), value(gemms[0].input[2])
    w2, b2 = value(gemms[1].input[1]), value(gemms[1].input[2])
    slope = float(onnx.helper.get_attribute_value(next(a for a in leaky[0].attribute if a.name == "alpha")))
    scale_in = [i for i in muls[0].input if i != gemms[1].output[0]]
    scale = value(scale_in[0]).reshape(-1)
    ref_name = [i for i in adds[0].input if i in inits]
    if len(scale) != 1 or len(ref_name) != 1:
        raise ValueError(f"{path}: no scalar displacement scale or reference mesh")
    ref = value(ref_name[0]).reshape(-1, 3)
    dims = tuple((f, int(factors[f]["dim"])) for f in FACTORS)
    cfg = GeneratorConfig(factor_dims=dims, hidden=int(w1.shape[0]), leaky_slope=round(slope, 6),
                          displacement_scale_mm=float(scale[0]))
    if w1.shape[1] != sum(d for _, d in dims) or w2.shape != (3 * len(ref), w1.shape[0]):
        raise ValueError(f"{path}: weight shapes {w1.shape} / {w2.shape} do not fit {dims} and {len(ref)} vertices")
    gen = Generator(reference=ref, config=cfg)
    with torch.no_grad():
        for t, v in ((gen.fc1.weight, w1), (gen.fc1.bias, b1), (gen.fc2.weight, w2), (gen.fc2.bias, b2)):
            t.copy_(torch.from_numpy(np.ascontiguousarray(v)))
    priors = {f: (np.asarray(factors[f]["prior"]["mean"], np.float64), np.asarray(factors[f]["prior"]["std"], np.float64))
              for f in FACTORS}
    return BundleGenerator(generator=gen.eval(), priors=priors, presets=list(man.get("presets", [])), manifest=man)


def check_sizes(out: Path) -> dict[str, int]:
    """File sizes of the bundle; ``ValueError`` if one is ``MAX_FILE_BYTES`` (32 MiB) or more."""
    sizes = {f.name: f.stat().st_size for f in sorted(out.iterdir()) if f.is_file()}
    for name, size in sizes.items():
        if size >= MAX_FILE_BYTES:
            raise ValueError(f"{out / name} is {size} bytes (limit {MAX_FILE_BYTES})")
    return sizes


# ------------------------------------------------------------------------------ checks + fixture
def _run_torch(generator: nn.Module, codes: Mapping[str, np.ndarray]) -> np.ndarray:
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
        t16 = _run_torch(generator16, part)
        t32 = _run_torch(generator32, part)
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
            codes[p["factor"]] = _as_numpy(p["code"])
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
        x16 = _run_torch(generator16, codes)[0].astype(np.float64)
        x32 = _run_torch(generator32, codes)[0].astype(np.float64)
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
    return {"path": _rel(path), "bytes": path.stat().st_size, "cases": len(out_cases), "vertices": int(len(idx)),
            "ort_python_batch1_max_abs_mm": ort_err, "tolerance_mm": tolerance_mm}


def preset_effects(*, generator: nn.Module, priors: Mapping[str, tuple[np.ndarray, np.ndarray]],
                   presets: Sequence[dict], region: int) -> dict[str, dict]:
    """Per preset: mean / max vertex displacement (mm, evaluation region) of the prior-mean face
    with that preset applied (t = 1) against the prior-mean face (neutral preset for emotions
    and ``viseme_sil`` for visemes, when present)."""
    mean = {f: np.asarray(priors[f][0], np.float32)[None] for f in FACTORS}
    base = _run_torch(generator, mean)[0][:region]
    names = {p["name"]: p for p in presets}
    refs = {}
    for group, ref in (("emotion", "neutral"), ("viseme", "viseme_sil")):
        if ref in names:
            c = {f: v.copy() for f, v in mean.items()}
            c[names[ref]["factor"]] = np.asarray(_as_numpy(names[ref]["code"]), np.float32)[None]
            refs[group] = (ref, _run_torch(generator, c)[0][:region])
    out = {}
    for p in presets:
        c = {f: v.copy() for f, v in mean.items()}
        c[p["factor"]] = np.asarray(_as_numpy(p["code"]), np.float32)[None]
        x = _run_torch(generator, c)[0][:region]
        d0 = np.linalg.norm(x - base, axis=-1)
        e = {"vs_prior_mean_mean_mm": float(d0.mean()), "vs_prior_mean_max_mm": float(d0.max())}
        if p["group"] in refs and refs[p["group"]][0] != p["name"]:
            d1 = np.linalg.norm(x - refs[p["group"]][1], axis=-1)
            e.update({"vs": refs[p["group"]][0], "vs_ref_mean_mm": float(d1.mean()), "vs_ref_max_mm": float(d1.max())})
        out[p["name"]] = e
    return out


# ------------------------------------------------------------------------------ model card
def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        if len(v) > 8:
            return f"[{len(v)} values]"
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _flatten(d: Any, prefix: str = "", depth: int = 0, limit: int = 4) -> list[tuple[str, Any]]:
    if isinstance(d, Mapping) and depth < limit:
        out = []
        for k, v in d.items():
            out += _flatten(v, f"{prefix}.{k}" if prefix else str(k), depth + 1, limit)
        return out
    return [(prefix, d)]


def _metrics_section(metrics: Mapping[str, Any] | None, metrics_path: Path, *, run_dir: Path | None = None,
                     step: int | None = None, row: str | None = None, bundle_dir: Path | None = None) -> list[str]:
    """The card's metrics: the evaluation table of ``training/reports/gan.json`` (schema of
    ``mien_training.evaluate_gan``; any other JSON is listed key by key), with a warning when the
    evaluated checkpoint is not the exported one. ``row`` names the bundle's row directly (a bundle
    evaluated as a bundle, ``evaluate_gan --bundle``); otherwise it is the row of ``run_dir``."""
    rel = _rel(metrics_path)
    if not metrics:
        return [f"**Not yet evaluated**: `{rel}` did not exist when this bundle was exported; re-export after"
                " the evaluation to fill this section.", ""]
    try:
        return _evaluation_table(metrics, rel=rel, run_dir=run_dir, step=step, row=row, bundle_dir=bundle_dir)
    except (KeyError, TypeError, ValueError, AttributeError):
        pass
    lines = [f"From `{rel}`:", ""]
    rows = [(k, v) for k, v in _flatten(metrics) if isinstance(v, (int, float, str, bool)) or
            (isinstance(v, list) and len(v) <= 8 and all(isinstance(x, (int, float, str)) for x in v))]
    lines += ["| metric | value |", "|---|---|"] + [f"| {k} | {_fmt(v)} |" for k, v in rows[:80]]
    if len(rows) > 80:
        lines.append(f"| ... | {len(rows) - 80} more in `{rel}` |")
    return lines + [""]


def _evaluation_table(m: Mapping[str, Any], *, rel: str, run_dir: Path | None, step: int | None,
                      row: str | None = None, bundle_dir: Path | None = None) -> list[str]:
    res, data = m["results"], m["data"]
    this = None
    for name, info in (m.get("gan_runs") or {}).items():
        if row is not None and name == row:
            this = (name, info)
        elif row is None and run_dir is not None and Path(str(info["run"])).name == Path(run_dir).name:
            this = (name, info)
    lines = [f"From `{rel}` (`{str(m.get('command', 'python -m mien_training.evaluate_gan')).strip()}`, finished"
             f" {m.get('finished_utc', '?')} UTC; the report with the protocol: `{Path(rel).with_suffix('.md')}`).", ""]
    if this is None:
        lines += ["**The evaluation does not list this run**: the numbers below describe other models.", ""]
    else:
        name, info = this
        same = step is None or info.get("step") is None or int(info["step"]) == int(step)
        if info.get("bundle"):
            lines += [f"This bundle is the row **{name}** (evaluated as the bundle `{info['bundle']}`, decoder.onnx"
                      f" sha256 {str(info.get('decoder_sha256', '?'))[:12]}…).", ""]
        else:
            lines += [f"This bundle is the row **{name}** (`{info['run']}`, evaluated at step {info['step']}"
                      + ("" if same else f"; **the exported checkpoint is at step {step}: re-run the evaluation**")
                      + ").", ""]
    lines += ["| model | Dec-Id % | Dec-Exp % | GT exp. spread ratio | Div / Div-Id / Div-Exp (mm) | Sp. (mm) |"
              " landmark RMSE λ=0 / 0.01 / 10 (mm) |", "|---|---|---|---|---|---|---|"]
    dv, gt = data["diversity"], data["ground_truth"]
    lines.append(f"| training data (corpus) | – | – | {gt['expression_ratio']:.2f} | {dv['global']:.2f} /"
                 f" {dv['identity']:.2f} / {dv['expression']:.2f} | – | – |")
    for name, r in res.items():
        g, v, lm = r["ground_truth"], r["diversity"], r["landmarks"]
        bold = "**" if this is not None and name == this[0] else ""
        lines.append(f"| {bold}{name}{bold} | {r['decoupling']['identity']['percent_same']:.1f} |"
                     f" {r['decoupling']['expression']['percent_same']:.1f} | {g['expression_ratio']:.2f} |"
                     f" {v['global']:.2f} / {v['identity']:.2f} / {v['expression']:.2f} |"
                     f" {r['specificity']['mean_mm']:.2f} | {lm['0']['rmse_mm']:.2f} / {lm['0.01']['rmse_mm']:.2f} /"
                     f" {lm['10']['rmse_mm']:.2f} |")
    if this is not None and "viseme_only" in res[this[0]]["decoupling"]:
        dd = res[this[0]]["decoupling"]
        lines += ["", f"Expression decoupling with only the expression code fixed:"
                      f" {dd['expression_only']['percent_same']:.1f}%, only the viseme code fixed:"
                      f" {dd['viseme_only']['percent_same']:.1f}%."]
    lines += ["", "Dec-Id / Dec-Exp: % of face pairs sharing the identity (expression) code judged the same by"
              " embedding networks (thesis section 5.4.3); GT spread ratio: spread of the ground-truth ICT expression"
              " weights read out of faces that share the expression code, relative to all faces (lower = better"
              " decoupled); Div: mean vertex distance of random pairs / pairs sharing identity / sharing expression;"
              " Sp.: specificity (distance of samples to the closest training face); landmark RMSE: sparse-landmark"
              " fitting (eq. 5.13) at three regularisation weights. Thesis' own numbers and the protocol's differences:"
              f" `{Path(rel).with_suffix('.md')}`.", ""]
    missing = m.get("missing") or []
    if missing:
        lines += ["Not evaluated: " + "; ".join(f"{x['name']} ({x['why']})" for x in missing) + ".", ""]
    if bundle_dir is not None and (Path(bundle_dir) / "decoder.onnx").is_file():
        # rows evaluated from this very folder before this export wrote another decoder into it
        sha = hashlib.sha256((Path(bundle_dir) / "decoder.onnx").read_bytes()).hexdigest()
        prev = [f"{n} (decoder.onnx sha256 {str(i.get('decoder_sha256'))[:12]}…)"
                for n, i in (m.get("gan_runs") or {}).items()
                if i.get("bundle") and str(i["bundle"]) == _rel(Path(bundle_dir))
                and i.get("decoder_sha256") not in (None, sha)]
        if prev:
            lines += ["Evaluated from this folder before this export replaced its decoder (so not this bundle: its"
                      " previous version, kept in the repository's history): " + "; ".join(prev) + ".", ""]
    goals: list[str] = []
    if this is not None and this[1].get("bundle"):
        from ..evaluate_gan import goal_lines   # lazy: evaluate_gan imports this module
        try:
            goals = goal_lines(m, primary=this[0])
        except (KeyError, TypeError, ValueError, AttributeError):
            goals = []
    if goals:
        lines += [f"Against the evaluation's goals (this bundle's row of `{rel}`):", "", *goals, ""]
    else:
        goals = _report_section(REPO_ROOT / Path(rel).with_suffix(".md"), "## Against the goals")
        if goals:
            lines += [f"Against the evaluation's goals (from `{Path(rel).with_suffix('.md')}`):", "", *goals, ""]
    return lines


def _metric_weaknesses(metrics: Mapping[str, Any] | None, *, run_dir: Path | None, step: int | None,
                       rel: str = "training/reports/gan.json", row: str | None = None) -> list[str]:
    """Weakness bullets comparing this run's evaluation row (or the row named ``row``) with the MAE row of
    the evaluation ``rel``."""
    try:
        res = metrics["results"]  # type: ignore[index]
        name = row if row is not None else next(
            n for n, i in metrics["gan_runs"].items()  # type: ignore[index]
            if run_dir is not None and Path(str(i["run"])).name == Path(run_dir).name)
        g, m = res[name], res["MAE"]
        worse = []
        for label, a, b, higher in (
                ("identity decoupling", g["decoupling"]["identity"]["percent_same"],
                 m["decoupling"]["identity"]["percent_same"], True),
                ("expression decoupling", g["decoupling"]["expression"]["percent_same"],
                 m["decoupling"]["expression"]["percent_same"], True),
                ("specificity", g["specificity"]["mean_mm"], m["specificity"]["mean_mm"], False),
                ("landmark fitting (λ=0)", g["landmarks"]["0"]["rmse_mm"], m["landmarks"]["0"]["rmse_mm"], False)):
            if (a < b) if higher else (a > b):
                worse.append(f"{label} {a:.1f}% vs {b:.1f}%" if higher else f"{label} {a:.2f} mm vs {b:.2f} mm")
    except (KeyError, TypeError, StopIteration, AttributeError):
        return []
    if not worse:
        return []
    at = f"At {step} steps this GAN" if step is not None else "This GAN"
    return [f"{at} is behind ict-mae on " + "; ".join(worse) + f" ({rel}):"
            " prefer ict-mae for fitting and identity work; this bundle is for exploring the label-conditioned"
            " factors and presets."]


def _report_section(path: Path, heading: str) -> list[str]:
    """The non-empty lines under ``heading`` of a markdown report, up to the next ``## ``."""
    if not path.is_file():
        return []
    out, inside = [], False
    for line in path.read_text().splitlines():
        if line.strip() == heading:
            inside = True
            continue
        if inside and line.startswith("## "):
            break
        if inside and line.strip():
            out.append(line)
    return out


def _rel(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(p)


def run_checks(run: Path, *, step: int | None, training_eval: bool = True) -> dict:
    """The training run's own checks of the exported step: the last ``"eval"`` record of that
    step in ``metrics.jsonl`` (critic classifier accuracies on real and generated faces) and the
    sanity file of ``python -m mien_training.gan.sanity`` (``sanity.json`` for the run's
    ``checkpoint.pt``, ``sanity_<stem>.json`` for a kept checkpoint file), each only if it is of
    ``step``. ``run``: a run directory or one of its checkpoint files. ``training_eval=False``: no
    ``metrics.jsonl`` record is read (a weight average has none of its own: a record of its step in the
    folder would be another generator's)."""
    out: dict[str, Any] = {}
    mj = run_dir_of(run) / "metrics.jsonl"
    if training_eval and mj.is_file():
        evals = []
        for line in mj.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue
            if r.get("kind") == "eval" and (step is None or int(r.get("step", -1)) == int(step)):
                evals.append(r)
        if evals:
            out["eval"] = evals[-1]
    sj = sanity_path(run)
    if sj.is_file():
        try:
            sd = json.loads(sj.read_text())
        except json.JSONDecodeError:
            sd = {}
        if sd and (step is None or int(sd.get("step", -1)) == int(step)):
            out["sanity"] = sd
            out["sanity_file"] = sj.name
    return out


def _config_changes(before: Mapping[str, Any], after: Mapping[str, Any]) -> list[str]:
    """``key: old -> new`` for every flattened setting that differs (the optimiser's bookkeeping excluded)."""
    skip = ("optim.steps", "optim.threads", "optim.keep_steps", "optim.checkpoint_every_s", "optim.log_every",
            "optim.eval_every")
    norm = lambda d: json.loads(json.dumps(dict(d), default=str))   # noqa: E731  (tuples vs lists, as stored)
    a, b = dict(_flatten(norm(before))), dict(_flatten(norm(after)))
    return [f"{k}: {_fmt(a.get(k))} -> {_fmt(b.get(k))}" for k in sorted(set(a) | set(b))
            if k not in skip and a.get(k) != b.get(k)]


def _history_lines(history: Sequence[Mapping[str, Any]], *, step: int | None, config: Mapping[str, Any],
                   rel: str) -> list[str]:
    """The card's "Training history" from ``run_history``: one bullet per record; the settings of each start
    that differ from the exported checkpoint's."""
    if not history:
        return []
    lines = [f"Training history (`{rel}`; each start or resume of the run up to the exported step {step}):", ""]
    for r in history:
        if r.get("kind") == "origin":
            lines.append(f"- step {r.get('step')}: {r.get('note', '')}")
            continue
        sub = r.get("output_subspace")
        said = ("no output subspace" if not sub else
                f"output subspace rank {sub.get('rank')} " + ("fitted at this start" if sub.get("fitted_here")
                                                             else "read from the checkpoint"))
        diff = _config_changes(r.get("config") or {}, config)
        lines.append(f"- from step {r.get('step')} ({'resumed' if r.get('resumed') else 'new run'},"
                     f" {r.get('utc', '?')}, {r.get('threads', '?')} thread(s)"
                     + (f" on {r['device']}" if r.get("device", "cpu") != "cpu" else "") + f"): {said}"
                     + (f"; settings then, changed by the exported step: {'; '.join(diff)}" if diff else "")
                     + (f"; {r['note']}" if r.get("note") else "") + ".")
    return lines + [""]


def _run_checks_lines(rc: Mapping[str, Any], run_rel: str) -> tuple[list[str], list[str]]:
    """(card section, weakness bullets) from ``run_checks``."""
    lines, weak = [], []
    ev, sa = rc.get("eval"), rc.get("sanity")
    if not ev and not sa:
        return lines, weak
    # name only the files the checks were read from (a weight average has a sanity file, no eval record)
    sources = ([f"`{run_rel}/metrics.jsonl`"] if ev else []) + (
        [f"`{run_rel}/{rc.get('sanity_file', 'sanity*.json')}` of `gan.sanity`"] if sa else [])
    lines += [f"Quick checks of the training run at the exported step ({', '.join(sources)};"
              " not the evaluation protocol):", ""]
    if ev:
        facs = [f for f in ("identity", "expression", "viseme") if f"acc_fake_{f}" in ev]
        lines += ["| critic classifier accuracy | " + " | ".join(facs) + " |", "|---" * (len(facs) + 1) + "|"]
        for key, label in (("acc_real_train_{}", "real train faces"), ("acc_real_heldout_{}", "real held-out faces"),
                           ("acc_fake_{}", "G(fixed label code)")):
            vals = [ev.get(key.format(f)) for f in facs]
            lines.append(f"| {label} | " + " | ".join("–" if v is None else f"{100 * v:.1f}%" for v in vals) + " |")
        lines.append("")
        for f in facs:
            a = ev.get(f"acc_fake_{f}")
            if a is not None and a < 0.5:
                weak.append(f"The critic recognises the {f} label in only {100 * a:.0f}% of generated faces"
                            f" (fixed {f} codes): the `{'emotion' if f == 'expression' else f}` presets do not"
                            " reliably reproduce their training label.")
    if sa:
        diag = sa.get("expression_diag_cosine") or {}
        if diag:
            lines.append("Emotion fields (mean G(T^id, T^exp_e) - G(T^id, T^exp_neutral) over training identities) vs the"
                         " corpus' apex-minus-neutral fields: cosine " + ", ".join(f"{k} {v:.2f}" for k, v in diag.items())
                         + f"; {sa.get('expression_argmax_matches', '?')} of {len(diag)} emotions point most towards"
                         " their own real field.")
            m = sa.get("expression_argmax_matches")
            if isinstance(m, int) and m < len(diag):
                weak.append(f"Emotion presets do not look like their emotion yet: only {m} of {len(diag)} generated"
                            " emotion fields are closest (cosine) to the real field of the same emotion"
                            + (f"; happiness moves the mouth corners {sa['happiness_mouth_corners_fake']['dy_mm']:+.1f}"
                               f" mm vertically (real smile {sa['happiness_mouth_corners_real']['dy_mm']:+.1f} mm)"
                               if "happiness_mouth_corners_fake" in sa and "happiness_mouth_corners_real" in sa else "")
                            + ". The presets are the model's label codes, not the corpus recipes.")
        if "specificity_mm_samples" in sa:
            lines.append(f"Specificity (mean distance of prior samples to the nearest training face):"
                         f" {sa['specificity_mm_samples']:.2f} mm, real held-out faces"
                         f" {sa.get('specificity_mm_heldout_real', float('nan')):.2f} mm, the mean face alone"
                         f" {sa.get('specificity_mm_reference_face', float('nan')):.2f} mm. Diversity of samples"
                         f" {sa.get('diversity_mm_samples', float('nan')):.2f} mm vs real train pairs"
                         f" {sa.get('diversity_mm_real_train', float('nan')):.2f} mm.")
            if sa["specificity_mm_samples"] > sa.get("specificity_mm_heldout_real", float("inf")):
                weak.append(f"Samples lie farther from the training faces ({sa['specificity_mm_samples']:.1f} mm) than"
                            f" real unseen faces do ({sa['specificity_mm_heldout_real']:.1f} mm): not every prior"
                            " sample is a plausible face.")
        lines.append("")
    return lines, weak


def gan_model_card(*, config: Mapping[str, Any], step: int | None, label_names: Mapping[str, Sequence[str]],
                   factor_dims: Mapping[str, int], ablation: Any, corpus_key: str, metrics: Mapping[str, Any] | None,
                   metrics_path: Path, checks: Mapping[str, Any], sizes: Mapping[str, int], template: GanTemplate,
                   presets: Sequence[dict], effects: Mapping[str, dict] | None = None,
                   run_dir: Path | None = None, run_check: Mapping[str, Any] | None = None,
                   metrics_row: str | None = None, bundle_dir: Path | None = None,
                   history: Sequence[Mapping[str, Any]] | None = None, history_file: Path | None = None,
                   averaged_from: Sequence[Mapping[str, Any]] | None = None) -> str:
    """MODEL_CARD.md of the GAN bundle (the folder ``bundle_dir``, once its decoder is written): every number
    comes from the checkpoint, the evaluation report or the export checks passed in. ``history``: the records
    of ``history_file`` (``run_history``). ``averaged_from``: the sources (path, step) of a weight-averaged
    generator (``gan.weight_average``)."""
    emo = list(label_names.get("expression", []))
    vis = list(label_names.get("viseme", []))
    n_id_presets = sum(p["group"] == "identity" for p in presets)
    cmp = checks.get("compare", {})
    fold = checks.get("cast_folding", {})
    conv = checks.get("conversion", {})
    lat = checks.get("latency", {})
    cfg_rows = [f"| {k} | {_fmt(v)} |" for k, v in _flatten(dict(config))]
    lab = dict(config.get("labels", {}) or {})
    gcfg = dict(config.get("generator", {}) or {})
    loss = dict(config.get("loss", {}) or {})
    opt = dict(config.get("optim", {}) or {})
    dcfg = dict(config.get("discriminator", {}) or {})
    lines = [
        "# ICT label-conditioned GAN (ict-gan)",
        "",
        "A decoupled 3D face model learned by adversarial training (Fernandez-Abrevaya 2020, ch. 5; Fernandez Abrevaya"
        " et al., 'A decoupled 3D facial shape model by adversarial training', ICCV 2019), extended with a viseme"
        " factor: a generator G(identity, expression, viseme, noise) -> 9409 vertices (mm). Each labelled factor"
        " has one fixed code per label class (T^id, T^exp, T^vis); the emotion and viseme codes are this bundle's"
        " presets. There is no encoder.",
        "",
        "## Training data",
        "",
        "Synthesized from the **ICT Face Model** (ICT-FaceKit, USC Institute for Creative Technologies, MIT license;"
        " https://github.com/ICT-VGL/ICT-FaceKit). No scans of real people were used; the ICT model itself was built"
        " from scans by USC ICT. The corpus (`mien_training.corpus`, described in `training/reports/corpus.md`):"
        " ICT identity weights ~ N(0, I) over the 100 ICT identity modes (230 identities: 200 train, 10 val, 20 test,"
        " split by identity), the 25 labelled tensor expressions (neutral + 6 EMFACS emotions x 4 intensities),"
        " single ARKit units, the 14 visemes and unlabelled random mixtures, transferred to each identity by"
        " deformation transfer; the ICT full face area (9409 vertices, 18461 triangles) in mm, rigidly aligned"
        " (generalized Procrustes)." + (f" Corpus cache key of the training run: `{corpus_key}`." if corpus_key else ""),
        "",
        "## Factors and labels",
        "",
        "| factor | dim | prior | meaning |",
        "|---|---|---|---|",
        *[f"| {f} | {factor_dims[f]} | N(0, I) | {FACTOR_DESCRIPTIONS[f]} |" for f in FACTORS],
        "",
        f"- emotion labels ({len(emo)}): {', '.join(emo)}; each owns one fixed expression code T^exp[c], shipped"
        " as the `emotion` presets (factor `expression`). Labelled samples: neutral and the emotion samples of"
        f" intensity >= {lab.get('expression_min_intensity', '?')} (of 1..4), a random"
        f" {100 * float(lab.get('expression_label_fraction', float('nan'))):.0f}% of the train samples (the thesis"
        " labels ~7%); intensity is not a label, so a preset is the label's one code and t scales it;",
        f"- viseme labels ({len(vis)}): {', '.join(vis)} (`sil` on the neutral samples); each owns one fixed code"
        " T^vis[c], shipped as the `viseme` presets (factor `viseme`, named `viseme_<label>`);"
        + (" every viseme sample is labelled;" if lab.get("viseme_label_fraction") is None else
           f" a random {100 * float(lab['viseme_label_fraction']):.0f}% of the viseme samples are labelled;"),
        f"- identity: {len(label_names.get('identity', []))} training identities own fixed codes T^id[c] (the"
        f" first {n_id_presets} are shipped as `identity` presets); new identities come from the N(0, I) prior;",
        "- training (thesis section 5.3.3, extended to three factors): per generator step one labelled factor f"
        " (cycling identity -> expression -> viseme) takes fixed codes T^f[c], the others prior codes N(0, I); the"
        " critic's classifier heads C_f must recognise c in G's output (classification + feature losses), meant to tie"
        " each factor to its labels and decouple it from the others (how far it does: the metrics below). Codes between the fixed ones are the prior's"
        " territory; the editor applies a preset with intensity t as `prior_mean + t (preset - prior_mean)` ="
        " `t * preset`.",
        "",
        "## Architecture and training settings",
        "",
        f"Read from the checkpoint (`{_rel(run_dir) if run_dir else 'run directory'}`): {step} generator steps"
        f" (each after {opt.get('d_steps_per_g_step', '?')} critic steps), batch {opt.get('batch_size', '?')},"
        f" Adam lr {opt.get('lr', '?')}, betas {_fmt(opt.get('betas'))}; ablation: {_fmt(ablation)}.",
        "",
        *([f"Generator weights: the element-wise mean of the {len(averaged_from)} generators of steps"
           f" {', '.join(str(a.get('step')) for a in averaged_from)} of"
           f" `{_rel(Path(str(averaged_from[-1].get('path'))).parent)}` (`training/mien_training/gan/weight_average.py`;"
           " averaging the late iterates of GAN training, Yazıcı et al., ICLR 2019); the settings and step count"
           " above are the last one's, and the training history below is that run's.", ""]
          if averaged_from else []),
        f"- generator (thesis Appendix A.1 (a)): z = concat(identity, expression, viseme, noise)"
        f" ({sum(int(v) for v in factor_dims.values())}) -> Linear({gcfg.get('hidden', '?')}) ->"
        f" LeakyReLU({gcfg.get('leaky_slope', '?')}) -> Linear(3 x {template.vertex_count}) x"
        f" {gcfg.get('displacement_scale_mm', '?')} mm, added to a reference mesh (the mean training face,"
        " a buffer of the network);",
        f"- critic (Appendix A.1 (b)): the {dcfg.get('image_size', '?')}^2 geometry image of the mesh (harmonic UV"
        " map of the template), conv blocks"
        f" {_fmt(dcfg.get('shared_channels'))} shared, {_fmt(dcfg.get('branch_channels'))} per branch (real/fake and"
        " one classifier per labelled factor), instance noise"
        f" {dcfg.get('instance_noise', '?')}; WGAN-GP (gradient penalty {loss.get('gp_weight', '?')});",
        f"- generator loss (eq. 5.8): lambda_1 {loss.get('lambda_1', '?')} adversarial + lambda_2"
        f" {loss.get('lambda_2', '?')} classification + lambda_3 {loss.get('lambda_3', '?')} feature loss + lambda_4"
        f" {loss.get('lambda_4', '?')} {loss.get('laplacian', '')} Laplacian regulariser"
        f" ({loss.get('laplacian_weighting', 'vertex')}-weighted over the vertices, displacements in units of"
        f" {loss.get('laplacian_unit_mm', '?')} mm); critic classification"
        f" lambda_C {loss.get('lambda_c', '?')} (King & Zeng class weights).",
        *([f"- same-identity pair critic (ours, not in the thesis; `training/mien_training/gan/pair_critic.py`):"
           f" a WGAN-GP critic on the concatenated geometry images of two faces sharing an identity (real: two"
           f" samples of one training identity; generated: a shared prior identity code, every other code"
           f" independent), {loss.get('pair_count', '?')} pairs per step, weight lambda_pair"
           f" {loss.get('lambda_pair')} in the generator loss."] if float(loss.get("lambda_pair", 0) or 0) > 0 else []),
        *([f"- same-expression pair critic (ours, not in the thesis; same file): the same kind of critic on two"
           f" faces sharing an expression (real: two training identities with one corpus expression label, i.e."
           f" 25 tensor expressions, 53 single ARKit units and 14 visemes on the 80% non-mixture training samples;"
           f" generated: shared prior expression and viseme codes, identity and noise independent),"
           f" {loss.get('pair_count', '?')} pairs per step, weight {loss.get('lambda_pair_expression')} in the"
           f" generator loss."] if float(loss.get("lambda_pair_expression", 0) or 0) > 0 else []),
        *([f"- identity-phase classification weight (ours, not in the thesis): {loss.get('lambda_2_identity')}"
           f" instead of lambda_2 in the generator steps whose labelled factor is the identity."]
          if loss.get("lambda_2_identity") is not None else []),
        *([f"- critic-only expression class `other` (ours, not in the thesis; `training/mien_training/gan/labels.py`):"
           f" the critic's expression head also learns the corpus kinds {', '.join(lab.get('expression_other_kinds'))}"
           f" ({lab.get('expression_other_fraction', '?')} of the training samples labelled), which have no label"
           f" code and are never a generator target."] if lab.get("expression_other_kinds") else []),
        *([f"- neutral anchor critic (ours, not in the thesis; `training/mien_training/gan/neutral_critic.py`):"
           f" a WGAN-GP critic on single geometry images (real: the labelled neutral training faces; generated:"
           f" the neutral expression and silence viseme label codes on prior identity and noise codes),"
           f" {loss.get('neutral_count', '?')} faces per step, weight lambda_neutral {loss.get('lambda_neutral')}"
           f" in the generator loss."] if float(loss.get("lambda_neutral", 0) or 0) > 0 else []),
        *([f"- output subspace in training (ours, not in the thesis; `training/mien_training/gan/output_subspace.py`):"
           f" every face G makes is projected, inside the network and during training, onto the principal subspace"
           f" of the training faces (rank {checks.get('output_subspace_rank', '?')}, the smallest that reconstructs the"
           f" validation faces to {gcfg.get('output_subspace_tolerance_mm')} mm rms), so the critic, its classifiers"
           " and the Laplacian term only see faces in it; the projection is folded into the last linear layer at"
           " export (same graph and runtime)."] if gcfg.get("output_subspace_tolerance_mm") is not None else []),
        "",
        *_history_lines(history or [], step=step, config=config,
                        rel=_rel(history_file) if history_file is not None else "history.jsonl"),
        "All settings:",
        "",
        "| setting | value |",
        "|---|---|",
        *cfg_rows,
        "",
        "## Measured metrics",
        "",
        *_metrics_section(metrics, metrics_path, run_dir=run_dir, step=step, row=metrics_row, bundle_dir=bundle_dir),
    ]
    rc_lines, rc_weak = _run_checks_lines(run_check or {}, _rel(run_dir_of(run_dir)) if run_dir else "run")
    lines += rc_lines
    if effects:
        emo_fx = [(k, v) for k, v in effects.items() if "vs" in v and v["vs"] == "neutral"]
        vis_fx = [(k, v) for k, v in effects.items() if "vs" in v and v["vs"] == "viseme_sil"]
        if emo_fx or vis_fx:
            lines += ["Preset displacement on the prior-mean identity (evaluation region; mean / max vertex distance"
                      " to the neutral, resp. viseme_sil, preset; measured at export):", ""]
            lines += ["| preset | mean (mm) | max (mm) |", "|---|---|---|"]
            lines += [f"| {k} | {v['vs_ref_mean_mm']:.2f} | {v['vs_ref_max_mm']:.2f} |" for k, v in emo_fx + vis_fx]
            lines.append("")
    lines += [
        "## Export checks",
        "",
        f"- decoder.onnx: opset {conv.get('opset', OPSET)}, {conv.get('fp16_initializers', '?')} float16 initializers"
        f" ({conv.get('fp16_elements', 0) / 1e6:.2f} M weights) each followed by a Cast to float32,"
        f" {conv.get('fp32_initializers', '?')} small/reference tensors in float32 (reference mesh kept exact);"
        f" ONNX Runtime's constant folding leaves {fold.get('cast_nodes_after_ort_folding', '?')} of"
        f" {fold.get('cast_nodes', '?')} Casts and {fold.get('fp16_initializers_after_ort_folding', '?')} fp16"
        " tensors, i.e. inference runs in float32 on the rounded weights;",
        f"- fp16 weights vs the trained fp32 weights ({cmp.get('codes', '?')} codes: prior samples and presets):"
        f" max vertex error {cmp.get('torch_fp16_vs_fp32_max_vertex_mm', float('nan')):.4f} mm, mean"
        f" {cmp.get('torch_fp16_vs_fp32_mean_vertex_mm', float('nan')):.4f} mm;",
        f"- ONNX Runtime vs PyTorch with the same fp16-rounded weights: max abs error"
        f" {cmp.get('ort_vs_torch_fp16_weights_max_abs_mm', float('nan')):.2e} mm (vs the fp32 weights:"
        f" {cmp.get('ort_vs_torch_fp32_max_abs_mm', float('nan')):.2e} mm); at batch 1 (as the editor runs it)"
        f" {checks.get('parity', {}).get('ort_python_batch1_max_abs_mm', float('nan')):.2e} mm; the Rust parity test"
        " (`crates/mien-model/tests/gan_bundle.rs`, fixture `training/tests/fixtures/gan_reference.json`) allows"
        f" {checks.get('parity', {}).get('tolerance_mm', float('nan')):.0e} mm;",
        f"- ONNX Runtime decode, batch 1, {lat.get('threads', 1)} thread (Python, export machine, shared CPU):"
        f" median {lat.get('median_ms', float('nan')):.2f} ms;",
        "- files: " + ", ".join(f"{k} {v / 1048576:.2f} MiB" for k, v in sizes.items()) + ";",
        f"- template: the corpus template ({template.vertex_count} vertices, {len(template.triangles)} triangles,"
        f" evaluation region {template.eval_vertex_count} vertices, {len(template.landmarks)} landmarks)"
        + (", byte-identical to ict-mae's template.obj." if checks.get("template_identical_to_ict_mae") else "."),
        "",
        "## Limitations",
        "",
        "- Trained and evaluated on synthetic ICT faces only: the identity space is bounded by the 100 ICT identity"
        " modes and expressions by the 53 ICT blendshapes; no eyes, teeth or mouth interior (face area only).",
        f"- Short CPU training ({step} generator steps on 2 shared cores; the thesis trains 200 epochs on a GPU):"
        " compare the metrics above with ict-mae before relying on fine detail or rare label combinations.",
        "- A GAN has no encoder: this bundle cannot turn a heightmap or scan into codes (fit by optimisation).",
        "- Labels are classes without intensity: one code per emotion / viseme; intensity comes from the preset"
        " slider t (a scaled code is not a trained point, large t extrapolates) and the prior codes.",
        "- Decoupling is learned through the critic's classifiers, not enforced (see the decoupling scores above):"
        " moving one factor can change what the others show; the noise factor can carry identity or expression"
        " detail.",
        "- Identity presets are the fixed codes that training identities had in the identity phases; by ground truth"
        " they do not reproduce those corpus faces (\"Measured presets\", `gan.label_code_report`), and their codes"
        " are not ICT identity weights.",
        *[f"- {w}" for w in _metric_weaknesses(metrics, run_dir=run_dir, step=step, rel=_rel(metrics_path),
                                               row=metrics_row)],
        *[f"- {w}" for w in rc_weak],
        "- fp16 weights: the shipped graph differs from the trained fp32 generator by the error above.",
        *([f"- Every face lies in the rank-{checks.get('output_subspace_rank', '?')} principal subspace of the synthetic"
           " corpus' training faces: the model cannot make a face that subspace lacks."]
          if gcfg.get("output_subspace_tolerance_mm") is not None else []),
    ]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ CLI
def _meta_get(meta: Any, name: str, default: Any = None) -> Any:
    if isinstance(meta, Mapping):
        return meta.get(name, default)
    return getattr(meta, name, default)


def _config_dict(cfg: Any) -> dict:
    if cfg is None:
        return {}
    if isinstance(cfg, Mapping):
        return dict(cfg)
    import dataclasses

    if dataclasses.is_dataclass(cfg):
        return dataclasses.asdict(cfg)
    return dict(vars(cfg))


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def export_run(*, run: Path, out: Path, fixture: Path = FIXTURE, metrics_path: Path = DEFAULT_METRICS,
               report_path: Path = DEFAULT_REPORT, check_codes: int = 256, template: GanTemplate | None = None,
               command: str = "", metrics_row: str | None = None) -> dict:
    """Export the generator of the GAN run ``run`` into the bundle ``out``; write the parity
    ``fixture`` and the export report ``report_path``. ``template`` defaults to the corpus
    template (``corpus_template``). ``metrics_row`` names the bundle's row of the evaluation (a candidate evaluated
    as a bundle, ``evaluate_gan --bundle``); without it the row is the one of ``run``. Returns the report."""
    t0 = time.time()
    from ..gan.checkpoint import generator_from_payload

    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else None
    if metrics_row is not None and metrics_row not in ((metrics or {}).get("results") or {}):
        raise ValueError(f"{metrics_path} has no row {metrics_row!r}")   # before anything is written
    payload, meta = load_checkpoint(run)     # read once: the generator and its averaged_from
    trained = generator_from_payload(payload, meta)
    averaged = payload.get(AVERAGED_FROM)
    subspace_rank = int(trained.output_basis.shape[1]) if trained.has_output_subspace else None
    gen32 = trained.folded().eval()   # an output subspace (if any) folded into fc2: the bundle is the plain MLP
    dims = {f: int(gen32.factor_dims[f]) for f in FACTORS}
    config = _config_dict(_meta_get(meta, "config"))
    label_names = {k: [str(x) for x in v] for k, v in (_meta_get(meta, "label_names") or {}).items()}
    fixed = _meta_get(meta, "fixed_codes") or {}
    want_key = str(_meta_get(meta, "corpus_cache_key", "") or "")
    if template is None:
        template, corpus_key = corpus_template()
        if want_key and corpus_key and want_key not in corpus_key and corpus_key not in want_key:
            print(f"warning: run trained on corpus {want_key}, template taken from {corpus_key}", file=sys.stderr)
    n = template.vertex_count
    gen16, kept = round_generator_fp16(generator=gen32, n_vertices=n)
    priors = factor_priors(factor_dims=dims, config=config)
    presets = label_presets(label_names=label_names, fixed_codes=fixed, factor_dims=dims)
    _, conv = write_gan_bundle(out=out, generator=gen16, factor_dims=dims, template=template, priors=priors,
                               presets=presets, bundle_id=out.name)
    # checks: prior samples + every preset on the prior mean
    codes = sample_prior(priors=priors, count=check_codes, seed=0)
    for pr in presets:
        c = {f: np.asarray(priors[f][0], np.float32)[None] for f in FACTORS}
        c[pr["factor"]] = np.asarray(_as_numpy(pr["code"]), np.float32)[None]
        codes = {f: np.concatenate([codes[f], c[f]]) for f in FACTORS}
    checks: dict[str, Any] = {"conversion": conv, "kept_fp32_tensors": kept}
    if subspace_rank is not None:
        checks["output_subspace_rank"] = subspace_rank
    checks["compare"] = compare_outputs(path=out / "decoder.onnx", generator16=gen16, generator32=gen32, codes=codes)
    checks["batch_shapes_ok"] = _batch_shapes_ok(out / "decoder.onnx", factor_dims=dims, n_vertices=n)
    checks["cast_folding"] = ort_cast_folding(out / "decoder.onnx")
    checks["latency"] = ort_latency(out / "decoder.onnx", factor_dims=dims)
    mean_face = _run_torch(gen16, {f: np.asarray(priors[f][0], np.float32)[None] for f in FACTORS})[0]
    d = np.linalg.norm(mean_face - template.positions, axis=-1)
    checks["prior_mean_face_vs_template_mm"] = {"median": float(np.median(d)), "max": float(d.max())}
    mae_tpl = REPO_ROOT / "assets" / "models" / "ict-mae" / "template.obj"
    checks["template_identical_to_ict_mae"] = (mae_tpl.is_file() and
                                               mae_tpl.read_bytes() == (out / "template.obj").read_bytes())
    effects = preset_effects(generator=gen16, priors=priors, presets=presets, region=template.eval_vertex_count)
    cases = parity_cases(priors=priors, presets=presets)
    fx = write_parity_fixture(path=fixture, bundle=out, generator16=gen16, generator32=gen32, cases=cases,
                              bundle_label=_rel(out))
    tol = fx["tolerance_mm"]
    checks["parity"] = fx
    # a weight average has its own sanity file but no eval record (run_checks' training_eval); its history is
    # the sources' run's
    history_run = Path(str(averaged[-1]["path"])) if averaged else run
    rc = run_checks(run, step=_meta_get(meta, "step"), training_eval=not averaged)
    checks["training_run"] = rc
    card_args = dict(config=config, step=_meta_get(meta, "step"), label_names=label_names, factor_dims=dims,
                     ablation=_meta_get(meta, "ablation"), corpus_key=want_key, metrics=metrics,
                     metrics_path=metrics_path, checks=checks, template=template, presets=presets, effects=effects,
                     run_dir=run, run_check=rc, metrics_row=metrics_row, bundle_dir=out,
                     history=run_history(history_run, step=_meta_get(meta, "step")),
                     history_file=history_path(history_run), averaged_from=averaged)
    (out / "MODEL_CARD.md").write_text(gan_model_card(sizes=check_sizes(out), **card_args))
    # the card's own size is part of the listing: write it once more with the final sizes
    (out / "MODEL_CARD.md").write_text(gan_model_card(sizes=check_sizes(out), **card_args))
    sizes = check_sizes(out)
    if fx["bytes"] >= 200 * 1024:
        raise ValueError(f"fixture {fixture} is {fx['bytes']} bytes (limit 200 KB)")
    report = {
        "command": command, "generated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "run": _rel(run), "step": _meta_get(meta, "step"), "ablation": _meta_get(meta, "ablation"),
        "averaged_from": averaged,
        "corpus_cache_key": want_key, "bundle": _rel(out),
        "metrics_source": _rel(metrics_path) if metrics else None,
        "factor_dims": dims, "presets": {g: sum(p["group"] == g for p in presets) for g in ("emotion", "viseme",
                                                                                                 "identity")},
        "checks": checks, "parity_tolerance_mm": tol, "preset_effects": effects, "sizes": sizes,
        "export_seconds": round(time.time() - t0, 1),
    }
    report_path.parent.mkdir(parents=True, exist_ok=True)
    report_path.write_text(json.dumps(_jsonable(report), indent=2) + "\n")
    return report


def parity_tolerance(measured_mm: float) -> float:
    """Tolerance of the Rust parity test: 10x the ORT-vs-PyTorch error measured at export
    (same fp16-rounded weights, float32 arithmetic: summation order only), at least 1e-4 mm
    (~13 float32 ulps of a 100 mm coordinate) and at most ``FIXTURE_TOLERANCE_MM`` (1e-3 mm)."""
    return float(min(FIXTURE_TOLERANCE_MM, max(1e-4, 10.0 * measured_mm)))


def _batch_shapes_ok(path: Path, *, factor_dims: Mapping[str, int], n_vertices: int) -> bool:
    s = ort_session(path)
    for b in (1, 3):
        y = s.run(None, {f: np.zeros((b, int(factor_dims[f])), np.float32) for f in FACTORS})[0]
        if y.shape != (b, n_vertices, 3) or y.dtype != np.float32:
            return False
    return True


def main(argv: list[str] | None = None) -> int:
    """CLI: export ``--run`` into ``--out``, write the fixture and the export report."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, default=DEFAULT_RUN)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.add_argument("--fixture", type=Path, default=FIXTURE)
    p.add_argument("--metrics", type=Path, default=DEFAULT_METRICS)
    p.add_argument("--report", type=Path, default=DEFAULT_REPORT)
    p.add_argument("--check-codes", type=int, default=256, help="prior samples for the ORT/PyTorch comparison")
    p.add_argument("--metrics-row", help="the --metrics row of this bundle (a candidate evaluated with evaluate_gan "
                                         "--bundle); default: the row of --run")
    args = list(argv) if argv is not None else sys.argv[1:]
    a = p.parse_args(args)
    torch.set_num_threads(1)
    try:
        r = export_run(run=a.run, out=a.out, fixture=a.fixture, metrics_path=a.metrics, report_path=a.report,
                       check_codes=a.check_codes, command="python -m mien_training.export.gan_bundle " + shlex.join(args),
                       metrics_row=a.metrics_row)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    cm, ck = r["checks"]["compare"], r["checks"]
    print(f"wrote {a.out}: " + ", ".join(f"{k} {v / 1048576:.2f} MiB" for k, v in r["sizes"].items()))
    print(f"ORT vs torch fp16 weights {cm['ort_vs_torch_fp16_weights_max_abs_mm']:.2e} mm, vs fp32"
          f" {cm['ort_vs_torch_fp32_max_abs_mm']:.2e} mm; fp16 vs fp32 weights max vertex"
          f" {cm['torch_fp16_vs_fp32_max_vertex_mm']:.4f} mm; casts after ORT folding"
          f" {ck['cast_folding']['cast_nodes_after_ort_folding']}; decode {ck['latency']['median_ms']:.2f} ms;"
          f" metrics: {r['metrics_source'] or 'not yet evaluated'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
