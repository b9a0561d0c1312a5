"""An exported GAN bundle's generator projected onto the training faces' principal subspace (ours).

The after-training form of ``mien_training.gan.output_subspace`` (which the shipped ict-gan applies during
training instead): read the bundle's generator back (``bundles.gan.load_bundle_generator``), fold the
projection P(x) = mu + U U^T (x - mu) into its last layer (``gan.output_subspace.project_generator``),
write the projected bundle (same graph, fp16 weights), its card section, the Rust parity fixture and a
report of the residual outside the subspace and how far the faces moved (mm).

CLI (run from ``training/``)::

    python -m mien_training.export.output_subspace_bundle --bundle ../assets/models/ict-gan --out runs/bundles/ict-gan-subspace
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch

from ..bundles.gan import FACTORS, load_bundle_generator
from ..evaluation.data import load_eval_corpus
from ..gan.output_subspace import (OutputSubspace, OutputSubspaceConfig, fit_output_subspace, project_generator,
                                   subspace_residual_rms)
from ..report_files import shown_path
from .bundle import MAX_FILE_BYTES
from .gan_bundle import export_generator, round_generator_fp16
from .gan_checks import compare_outputs, ort_cast_folding, preset_effects, sample_prior
from .gan_parity import parity_cases, write_parity_fixture
from .model_card import metric_weaknesses, metrics_section

__all__ = ["CARD_SECTION", "project_bundle", "main"]

CARD_SECTION = "## Output subspace projection"


def _card_section(*, source: str, sub: OutputSubspace, before: dict, after: dict, checks: dict,
                  command: str, in_place: bool = False) -> list[str]:
    cmp = checks["compare"]
    ranks = ", ".join(f"{k}: {v:.3f}" for k, v in sub.val_rms_by_rank.items())
    return [
        CARD_SECTION, "",
        ("The generator of this bundle is the generator this folder held before (its previous export, kept in the "
         "repository's history)" if in_place else f"The generator of this bundle is the generator of `{source}`")
        + " with its faces projected onto the principal "
        f"subspace of the corpus' {sub.training_faces} training faces (`training/mien_training/gan/output_subspace.py`, "
        "ours, not in the thesis): P(x) = mu + U U^T (x - mu), folded into the last linear layer, so the graph, the "
        "inputs, the presets and the runtime are unchanged. Made by "
        f"`{command}` (run from `training/`).", "",
        f"- rank {sub.rank}: the smallest whose projection reconstructs the {sub.validation_faces} validation faces "
        f"to <= 0.1 mm rms ({sub.val_rms_mm:.3f} mm; training faces {sub.train_rms_mm:.3f} mm; "
        f"{100 * sub.variance_fraction:.4f}% of the training variance). Validation rms by rank (mm): {ranks};",
        f"- the source generator's prior samples lie {before['residual_rms_mm']:.2f} mm rms (evaluation region, "
        f"{before['samples']} samples) outside that subspace; after the projection {after['residual_rms_mm']:.4f} mm "
        "(what fp16 rounding of the folded weights puts back);",
        f"- the projection moves each prior sample by {after['moved_rms_mm']:.2f} mm rms; the emotion and viseme "
        "presets keep their codes (their faces change by the same projection);",
        f"- ONNX Runtime vs PyTorch (fp16-rounded folded weights): {cmp['ort_vs_torch_fp16_weights_max_abs_mm']:.1e} mm "
        f"max; fp16 vs float32 folded weights: {cmp['torch_fp16_vs_fp32_max_vertex_mm']:.4f} mm max vertex distance "
        f"({cmp['codes']} codes); Casts left after ONNX Runtime's folding: "
        f"{checks['cast_folding']['cast_nodes_after_ort_folding']}"
        + (f"; the Rust parity test (`crates/mien-model/tests/gan_bundle.rs`, fixture `{checks['parity']['path']}`, "
           f"{checks['parity']['cases']} cases) allows {checks['parity']['tolerance_mm']:.1e} mm (ONNX Runtime at batch 1: "
           f"{checks['parity']['ort_python_batch1_max_abs_mm']:.1e} mm)" if "parity" in checks else "") + ".", "",
        "The export checks below are those of the source bundle's export (before the projection).", "",
    ]


def _replace_section(card: str, heading: str, lines: list[str] | None, *, before: str | None = None) -> str:
    """``card`` with the section ``heading`` (up to the next ``## ``) replaced by ``lines``; a missing section
    is inserted before the heading ``before`` (or appended)."""
    parts = card.split("\n")
    start = next((i for i, ln in enumerate(parts) if ln.strip() == heading), None)
    new = lines if lines is not None else []
    if start is not None:
        end = next((i for i in range(start + 1, len(parts)) if parts[i].startswith("## ")), len(parts))
        parts = parts[:start] + new + parts[end:]
    else:
        at = next((i for i, ln in enumerate(parts) if before and ln.strip() == before), len(parts))
        parts = parts[:at] + new + parts[at:]
    return "\n".join(parts)


def _source_run_checks(card: str) -> list[str]:
    """The source card's quick checks of its training run (they describe the generator before the projection),
    up to its preset-displacement table, which is re-measured."""
    parts = card.split("\n")
    start = next((i for i, ln in enumerate(parts) if ln.startswith("Quick checks of the training run")), None)
    if start is None:
        return []
    end = next((i for i in range(start, len(parts)) if parts[i].startswith("Preset displacement")
                or parts[i].startswith("## ")), len(parts))
    body = parts[start:end]
    body[0] = "Of the source generator, before the projection: " + body[0][0].lower() + body[0][1:]
    return body


def _preset_effect_lines(effects: dict) -> list[str]:
    rows = [(k, v) for k, v in effects.items() if v.get("vs") in ("neutral", "viseme_sil")]
    if not rows:
        return []
    return ["Preset displacement on the prior-mean identity (evaluation region; mean / max vertex distance to the"
            " neutral, resp. viseme_sil, preset; measured on this bundle's generator):", "",
            "| preset | mean (mm) | max (mm) |", "|---|---|---|",
            *[f"| {k} | {v['vs_ref_mean_mm']:.2f} | {v['vs_ref_max_mm']:.2f} |" for k, v in rows], ""]


def _limitations(card: str, *, weak: list[str], rank: int) -> str:
    """The card's limitations for the projected bundle: the metric bullet from the new evaluation, the
    figures of the source's training run marked as such, and what the projection itself limits."""
    parts = card.split("\n")
    start = next((i for i, ln in enumerate(parts) if ln.strip() == "## Limitations"), None)
    if start is None:
        return card
    end = next((i for i in range(start + 1, len(parts)) if parts[i].startswith("## ")), len(parts))
    out = []
    for ln in parts[start:end]:
        if ln.startswith("- At ") or ln.startswith("- This GAN is behind"):
            out += [f"- {w}" for w in weak]
            continue
        if ln.startswith("- Samples lie farther") or ln.startswith("- Emotion presets do not look"):
            ln = ln + " (measured on the source generator, before the output subspace projection)"
        out.append(ln)
    while out and not out[-1].strip():
        out.pop()
    out += [f"- Every face lies in the rank-{rank} principal subspace of the synthetic corpus' training faces (output"
            " subspace projection): the model cannot make a face that subspace lacks, and the projection was applied"
            " after training (the critic never saw the projected generator).", ""]
    return "\n".join(parts[:start] + out + parts[end:])


def project_bundle(*, bundle: Path, out: Path, config: OutputSubspaceConfig = OutputSubspaceConfig(),
                   fixture: Path | None = None, metrics_path: Path | None = None, metrics_row: str | None = None,
                   samples: int = 300, command: str = "", log=print) -> dict:
    """Project the generator of the GAN bundle ``bundle`` and write the bundle ``out`` (may be ``bundle``).

    Writes ``decoder.onnx`` (same graph, folded fp16 weights), copies the manifest and template, adds the
    card section :data:`CARD_SECTION` (and, with ``metrics_path``, the measured-metrics section for the
    row ``metrics_row`` of that ``gan.evaluate`` JSON), and, with ``fixture``, the Rust parity fixture.
    Returns the figures (also what the card states)."""
    t0 = time.time()
    src = load_bundle_generator(bundle)
    card = (bundle / "MODEL_CARD.md").read_text()
    if CARD_SECTION in card:
        raise ValueError(f"{bundle} is already projected ({CARD_SECTION!r} in its card): project its source instead")
    metrics = None
    if metrics_path is not None:        # checked before anything is written (the bundle may be projected in place)
        metrics = json.loads(metrics_path.read_text())
        if metrics_row not in (metrics.get("results") or {}):
            raise ValueError(f"{metrics_path} has no row {metrics_row!r}")
    corpus = load_eval_corpus()
    tr, va = np.nonzero(corpus.split == "train")[0], np.nonzero(corpus.split == "val")[0]
    g0 = src.generator
    if corpus.vertices.shape[1] != g0.reference.shape[0]:
        raise ValueError(f"corpus has {corpus.vertices.shape[1]} vertices, the bundle's generator {g0.reference.shape[0]}")
    train = np.asarray(corpus.vertices[tr], np.float32)
    val = np.asarray(corpus.vertices[va], np.float32)
    sub = fit_output_subspace(train, val, config=config)
    del train
    log(f"subspace rank {sub.rank}: validation rms {sub.val_rms_mm:.3f} mm ({time.time() - t0:.0f}s)")
    g32 = project_generator(g0, sub)
    n = int(g0.reference.shape[0])
    g16, _ = round_generator_fp16(generator=g32, n_vertices=n)
    codes = sample_prior(priors=src.priors, count=samples, seed=0)
    with torch.no_grad():
        t = [torch.as_tensor(codes[f]) for f in FACTORS]
        x0, x16 = g0(*t), g16(*t)
    region = corpus.region
    before = {"residual_rms_mm": subspace_residual_rms(x0, sub, region=region), "samples": samples}
    after = {"residual_rms_mm": subspace_residual_rms(x16, sub, region=region), "samples": samples,
             "moved_rms_mm": float((x16 - x0)[:, :region].pow(2).sum(-1).mean().sqrt())}
    out.mkdir(parents=True, exist_ok=True)
    if out.resolve() != bundle.resolve():
        for f in ("manifest.json", "template.obj"):
            shutil.copyfile(bundle / f, out / f)
    dims = {f: int(g0.factor_dims[f]) for f in FACTORS}
    tmp = out / "decoder.onnx.tmp"
    conv = export_generator(generator=g16, path=tmp, factor_dims=dims, n_vertices=n)
    if conv["bytes"] >= MAX_FILE_BYTES:
        tmp.unlink()
        raise ValueError(f"the projected decoder.onnx would be {conv['bytes']} bytes (limit {MAX_FILE_BYTES})")
    tmp.replace(out / "decoder.onnx")
    check_codes = sample_prior(priors=src.priors, count=256, seed=1)
    checks = {"conversion": conv,
              "compare": compare_outputs(path=out / "decoder.onnx", generator16=g16, generator32=g32, codes=check_codes),
              "cast_folding": ort_cast_folding(out / "decoder.onnx")}
    effects = preset_effects(generator=g16, priors=src.priors, presets=src.presets, region=region)
    fx = None
    if fixture is not None:
        cases = parity_cases(priors=src.priors, presets=src.presets)
        fx = write_parity_fixture(path=fixture, bundle=out, generator16=g16, generator32=g32, cases=cases,
                                  bundle_label=shown_path(out))
        checks["parity"] = fx
    shown = command or "python -m mien_training.export.output_subspace_bundle"
    in_place = out.resolve() == bundle.resolve()
    card = _replace_section(card, CARD_SECTION, _card_section(source=shown_path(bundle), sub=sub, before=before, after=after,
                                                             checks=checks, command=shown, in_place=in_place),
                            before="## Measured metrics")
    if metrics is not None:
        lines = ["## Measured metrics", "", *metrics_section(metrics, metrics_path, row=metrics_row, bundle_dir=out),
                 *_source_run_checks(card), *_preset_effect_lines(effects)]
        card = _replace_section(card, "## Measured metrics", lines)
        card = _limitations(card, weak=metric_weaknesses(metrics, run_dir=None, step=None, rel=shown_path(metrics_path),
                                                          row=metrics_row), rank=sub.rank)
    (out / "MODEL_CARD.md").write_text(card)
    sha = hashlib.sha256((out / "decoder.onnx").read_bytes()).hexdigest()
    return {"command": shown, "generated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "source": shown_path(bundle), "out": shown_path(out), "corpus_cache_key": corpus.key,
            "subspace": {"rank": sub.rank, "tolerance_mm": config.tolerance_mm, "val_rms_mm": sub.val_rms_mm,
                         "train_rms_mm": sub.train_rms_mm, "variance_fraction": sub.variance_fraction,
                         "val_rms_by_rank": sub.val_rms_by_rank, "training_faces": sub.training_faces,
                         "validation_faces": sub.validation_faces},
            "before": before, "after": after, "checks": checks, "preset_effects": effects, "fixture": fx,
            "decoder_sha256": sha,
            "metrics_source": shown_path(metrics_path) if metrics_path is not None else None, "metrics_row": metrics_row,
            "seconds": round(time.time() - t0, 1)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bundle", type=Path, required=True, help="source GAN bundle (not already projected)")
    p.add_argument("--out", type=Path, required=True, help="bundle to write (may be --bundle)")
    p.add_argument("--tolerance-mm", type=float, default=OutputSubspaceConfig().tolerance_mm)
    p.add_argument("--fixture", type=Path, help="write the Rust parity fixture here (tests/fixtures/gan_reference.json)")
    p.add_argument("--metrics", type=Path, help="gan.evaluate JSON whose row --metrics-row the card's metrics show")
    p.add_argument("--metrics-row", help="the gan.evaluate row of this bundle")
    p.add_argument("--report", type=Path, help="write the figures as JSON here")
    args = list(argv) if argv is not None else sys.argv[1:]
    a = p.parse_args(args)
    if not a.tolerance_mm > 0:
        p.error("--tolerance-mm must be > 0")
    if (a.metrics is None) != (a.metrics_row is None):
        p.error("--metrics and --metrics-row go together")
    try:
        r = project_bundle(bundle=a.bundle, out=a.out, config=OutputSubspaceConfig(tolerance_mm=a.tolerance_mm),
                           fixture=a.fixture, metrics_path=a.metrics, metrics_row=a.metrics_row,
                           command="python -m mien_training.export.output_subspace_bundle " + shlex.join(args))
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if a.report is not None:
        a.report.parent.mkdir(parents=True, exist_ok=True)
        a.report.write_text(json.dumps(r, indent=2, default=float) + "\n")
    print(f"wrote {a.out}: rank {r['subspace']['rank']}, residual {r['before']['residual_rms_mm']:.2f} -> "
          f"{r['after']['residual_rms_mm']:.3f} mm, moved {r['after']['moved_rms_mm']:.2f} mm ({r['seconds']:.0f}s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
