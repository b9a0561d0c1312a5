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

This module writes; its parts live beside it: ``gan_checks`` (ONNX Runtime vs PyTorch, cast folding,
latency, preset effects), ``gan_parity`` (the fixture), ``model_card`` (the card). Reading a bundle
back is ``mien_training.bundles.gan``.
"""

from __future__ import annotations

import argparse
import copy
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import onnx
import torch
from onnx import TensorProto, numpy_helper
from torch import nn

from .. import REPO_ROOT, TRAINING_ROOT
from ..bundles.gan import BUNDLE_FILES, FACTOR_DESCRIPTIONS, FACTORS, GanTemplate
from ..gan.checkpoint import generator_from_payload, history_path, load_checkpoint, run_history
from ..gan.weight_average import AVERAGED_FROM
from ..report_files import shown_path
from .bundle import MAX_FILE_BYTES, _io_entries, write_obj
from .gan_checks import (as_numpy, batch_shapes_ok, compare_outputs, ort_cast_folding, ort_latency, preset_effects,
                         run_torch, sample_prior)
from .gan_parity import parity_cases, write_parity_fixture
from .model_card import gan_model_card, run_checks
from .onnx_export import FP16_MIN_ELEMENTS, OPSET, _export, _name_outputs, _to_fp16_initializers, graph_io

__all__ = ["corpus_template", "round_generator_fp16", "export_generator", "label_presets", "factor_priors",
           "write_gan_bundle", "check_sizes", "export_run", "main"]

FIXTURE = TRAINING_ROOT / "tests" / "fixtures" / "gan_reference.json"
DEFAULT_RUN = TRAINING_ROOT / "runs" / "gan" / "full"
DEFAULT_OUT = REPO_ROOT / "assets" / "models" / "ict-gan"
DEFAULT_METRICS = TRAINING_ROOT / "reports" / "gan.json"
DEFAULT_REPORT = TRAINING_ROOT / "reports" / "gan_export.json"
N_IDENTITY_PRESETS = 6

IO_MEANINGS = {
    "identity": "identity code", "expression": "expression (emotion) code", "viseme": "viseme code",
    "noise": "noise code", "vertices": "vertex positions in mm, template order",
}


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
        codes = as_numpy(fixed_codes[factor])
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
        code = np.asarray(as_numpy(p["code"]), np.float32).astype(np.float64)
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


def check_sizes(out: Path) -> dict[str, int]:
    """File sizes of the bundle; ``ValueError`` if one is ``MAX_FILE_BYTES`` (32 MiB) or more."""
    sizes = {f.name: f.stat().st_size for f in sorted(out.iterdir()) if f.is_file()}
    for name, size in sizes.items():
        if size >= MAX_FILE_BYTES:
            raise ValueError(f"{out / name} is {size} bytes (limit {MAX_FILE_BYTES})")
    return sizes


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
    as a bundle, ``gan.evaluate --bundle``); without it the row is the one of ``run``. Returns the report."""
    t0 = time.time()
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
        c[pr["factor"]] = np.asarray(as_numpy(pr["code"]), np.float32)[None]
        codes = {f: np.concatenate([codes[f], c[f]]) for f in FACTORS}
    checks: dict[str, Any] = {"conversion": conv, "kept_fp32_tensors": kept}
    if subspace_rank is not None:
        checks["output_subspace_rank"] = subspace_rank
    checks["compare"] = compare_outputs(path=out / "decoder.onnx", generator16=gen16, generator32=gen32, codes=codes)
    checks["batch_shapes_ok"] = batch_shapes_ok(out / "decoder.onnx", factor_dims=dims, n_vertices=n)
    checks["cast_folding"] = ort_cast_folding(out / "decoder.onnx")
    checks["latency"] = ort_latency(out / "decoder.onnx", factor_dims=dims)
    mean_face = run_torch(gen16, {f: np.asarray(priors[f][0], np.float32)[None] for f in FACTORS})[0]
    d = np.linalg.norm(mean_face - template.positions, axis=-1)
    checks["prior_mean_face_vs_template_mm"] = {"median": float(np.median(d)), "max": float(d.max())}
    mae_tpl = REPO_ROOT / "assets" / "models" / "ict-mae" / "template.obj"
    checks["template_identical_to_ict_mae"] = (mae_tpl.is_file() and
                                               mae_tpl.read_bytes() == (out / "template.obj").read_bytes())
    effects = preset_effects(generator=gen16, priors=priors, presets=presets, region=template.eval_vertex_count)
    cases = parity_cases(priors=priors, presets=presets)
    fx = write_parity_fixture(path=fixture, bundle=out, generator16=gen16, generator32=gen32, cases=cases,
                              bundle_label=shown_path(out))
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
        "run": shown_path(run), "step": _meta_get(meta, "step"), "ablation": _meta_get(meta, "ablation"),
        "averaged_from": averaged,
        "corpus_cache_key": want_key, "bundle": shown_path(out),
        "metrics_source": shown_path(metrics_path) if metrics else None,
        "factor_dims": dims, "presets": {g: sum(p["group"] == g for p in presets) for g in ("emotion", "viseme",
                                                                                                 "identity")},
        "checks": checks, "parity_tolerance_mm": tol, "preset_effects": effects, "sizes": sizes,
        "export_seconds": round(time.time() - t0, 1),
    }
    report_path.parent.mkdir(parents=True, exist_ok=True)
    report_path.write_text(json.dumps(_jsonable(report), indent=2) + "\n")
    return report


def main(argv: list[str] | None = None) -> int:
    """CLI: export ``--run`` into ``--out``, write the fixture and the export report."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, default=DEFAULT_RUN)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.add_argument("--fixture", type=Path, default=FIXTURE)
    p.add_argument("--metrics", type=Path, default=DEFAULT_METRICS)
    p.add_argument("--report", type=Path, default=DEFAULT_REPORT)
    p.add_argument("--check-codes", type=int, default=256, help="prior samples for the ORT/PyTorch comparison")
    p.add_argument("--metrics-row", help="the --metrics row of this bundle (a candidate evaluated with gan.evaluate "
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
