"""Which latent code moves which ground-truth factor: the shipped GAN next to the MAE and the linear model.

    python -m mien_training.gan.code_leakage_report [--gan-bundle ../assets/models/ict-gan]
        [--checkpoint runs/gan/<run>[/checkpoint_step<k>.pt] ...] [--out reports/gan_leakage.md] [--threads 1]
        [--card ../assets/models/ict-gan/MODEL_CARD.md]

For every model and every latent code, the share of the ICT identity / expression weight variance
that resampling that code alone produces (``evaluation.code_leakage``), with the corpus tensor's
floor. The GAN is read from its bundle (``decoder.onnx`` through ONNX Runtime, what the app runs),
so the report needs no training run; ``--checkpoint`` adds GAN runs or checkpoints. About a minute
on one core. ``--card`` writes the bundle's figures into that model card as its "Measured code
leakage" section (replaced in place on a rerun; the export writes the card without it, so run this
after every export).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from ..report_files import TRAINING_ROOT, cli_command, shown_path, update_card_section, write_markdown_and_json

__all__ = ["leakage", "neutral_label_codes", "render", "card_section", "update_card", "main"]

CARD_BEGIN = "<!-- code_leakage_report: begin -->"
CARD_END = "<!-- code_leakage_report: end -->"

DEFAULT_BUNDLE = TRAINING_ROOT.parent / "assets" / "models" / "ict-gan"


def leakage(*, gan_bundle: Path | None, checkpoints: list[Path], log=print) -> dict:
    from ..evaluation.code_leakage import CodeLeakageConfig, data_code_leakage, model_code_leakage
    from ..evaluation.data import load_eval_corpus
    from ..evaluation.decoupling_ground_truth import fit_readout
    from ..evaluation.face_models import (GanFaceModel, OnnxGanFaceModel, fit_linear_from_corpus, load_gan_bundle,
                                          load_mae_bundle)
    from .checkpoint import require_same_corpus

    corpus = load_eval_corpus()
    tr = np.nonzero(corpus.split == "train")[0]
    readout = fit_readout(corpus.vertices, tr, identity_weights=corpus.identity_weights[tr],
                          expression_weights=corpus.expression_weights[tr], region=corpus.region)
    models = []
    if gan_bundle is not None:
        models.append((load_gan_bundle(gan_bundle, name=f"GAN bundle `{shown_path(gan_bundle)}`"), None))
    for ck in checkpoints:
        m = GanFaceModel.from_run(ck, name=f"GAN `{shown_path(ck)}`")
        require_same_corpus(m.meta, corpus.key, what=shown_path(ck))
        models.append((m, int(m.meta.step)))
    models.append((load_mae_bundle(name="MAE bundle `assets/models/ict-mae`"), None))
    models.append((fit_linear_from_corpus(corpus, name="Linear (additive, fitted on the corpus)"), None))
    cfg = CodeLeakageConfig()
    neutral = _neutral_faces(corpus=corpus, readout=readout,
                             gan_models=[m for m, _ in models if isinstance(m, (OnnxGanFaceModel, GanFaceModel))],
                             seed=cfg.seed)
    rows = [{"model": "Training data (corpus tensor)", "step": None,
             **data_code_leakage(corpus.vertices, tensor_shape=corpus.tensor_shape, readout=readout)}]
    for m, step in models:
        t0 = time.time()
        r = {"model": m.name, "step": step, **model_code_leakage(m, readout, config=cfg), "seconds": time.time() - t0}
        log(f"{m.name}: {r['shares']} ({r['seconds']:.0f}s)")
        rows.append(r)
    return {"rows": rows, "neutral": neutral, "config": {"anchors": cfg.anchors, "partners": cfg.partners, "seed": cfg.seed},
            "corpus": corpus.key, "threads": torch.get_num_threads(),
            "finished_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())}


COLUMNS = (("identity_mm", "identity part"), ("expression_mm", "expression part"), ("residual_mm", "off-span residual"),
           ("identity_weights", "identity weights"), ("expression_weights", "expression weights"))


def neutral_label_codes(model) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(expression code, viseme code, where from) of a GAN's neutral face: the bundle's ``neutral`` and
    ``viseme_sil`` presets, or a checkpoint's fixed label codes T^exp[neutral], T^vis[sil]; None where it
    has neither."""
    presets = {p["name"]: np.asarray(p["code"], np.float32) for p in getattr(model, "presets", [])}
    if "neutral" in presets and "viseme_sil" in presets:
        return presets["neutral"], presets["viseme_sil"], "presets neutral + viseme_sil"
    from .labels import NEUTRAL_CODES

    meta = getattr(model, "meta", None)
    try:
        names, fixed = meta.label_names, meta.fixed_codes
        exp, vis = (np.asarray(fixed[f][list(names[f]).index(NEUTRAL_CODES[f])], np.float32)
                    for f in ("expression", "viseme"))
        return exp, vis, "label codes T^exp[neutral] + T^vis[sil]"
    except (AttributeError, KeyError, ValueError, IndexError):
        return None


def _neutral_faces(*, corpus, readout, gan_models: list, seed: int, identities: int = 300) -> list[dict]:
    """How neutral "neutral" is: the read-out's expression part of the corpus' neutral faces (all 53
    expression weights 0) and of each GAN's neutral emotion + silence viseme label codes (bundle presets
    or a checkpoint's fixed codes) on random identity codes (noise code 0)."""
    from ..evaluation.code_leakage import part_rms
    from ..evaluation.face_models import decode_numpy

    idx = np.nonzero(np.abs(corpus.expression_weights).sum(axis=1) == 0)[0]
    out = [{"model": "Training data (corpus neutral faces)", **part_rms(readout, np.asarray(corpus.vertices[idx]))}]
    for m in gan_models:
        nc = neutral_label_codes(m)
        if nc is None:
            continue
        codes = m.sample_codes(identities, generator=torch.Generator().manual_seed(seed))
        codes["expression"] = torch.from_numpy(np.tile(nc[0], (identities, 1)))
        codes["viseme"] = torch.from_numpy(np.tile(nc[1], (identities, 1)))
        for k in m.nuisance_factors:
            codes[k] = torch.zeros_like(codes[k])
        faces = decode_numpy(m, codes, vertex_count=readout.region)
        out.append({"model": f"{m.name}, {nc[2]}, random identities", **part_rms(readout, faces)})
    return out


def render(d: dict, *, command: str) -> str:
    c = d["config"]
    L = ["# Which code moves which face factor (ground truth)\n",
         f"Generated by `{command}` (run from `training/`), finished {d['finished_utc']} UTC, {d['threads']} torch "
         f"thread(s), corpus `{d['corpus']}`. For each model and latent code: {c['anchors']} anchor codes × "
         f"{c['partners']} partners in which only that code is resampled. Each face is read out with the least-squares "
         "ICT model of `evaluation.decoupling_ground_truth` (x − μ = A w_id + B w_exp + r: 100 identity and 53 "
         "expression weights). The table gives, per quantity, the within-anchor variance as a % of its variance over "
         "independent prior samples (`evaluation.code_leakage`): the identity part A w_id and the expression part "
         "B w_exp in mm (each mode weighted by how far it moves the face), the off-span residual r in mm, and the raw "
         "weights (every weight counted the same, as in the GT ratios of `evaluate_gan`); ± one standard error over "
         "the anchors. Decoupled: the identity code "
         "moves ~100% of the identity part and ~0% of the expression part, the expression codes the reverse. Codes "
         "that act additively and independently sum to 100% per column; interactions let the sum exceed it. Training "
         "data: the corpus tensor, identity row = across identities at one expression, expression row = across "
         "expressions for one identity (its off-diagonal is what the read-out adds).\n",
         "| model | code resampled | " + " | ".join(f"{t} %" for _, t in COLUMNS) + " |",
         "|---|---|" + "---|" * len(COLUMNS)]
    for r in d["rows"]:
        name = r["model"] + (f" (step {r['step']})" if r.get("step") is not None else "")
        for f, s in r["shares"].items():
            se = r["standard_errors"][f]
            L.append(f"| {name} | {f} | " + " | ".join(f"{100 * s[q]:.1f} ± {100 * se[q]:.1f}" for q, _ in COLUMNS) + " |")
    L += ["", "Rms per vertex of each part over independent samples (mm): how much of each kind of shape the model "
              "makes, next to the corpus'.", "",
          "| model | identity part mm | expression part mm | off-span residual mm |", "|---|---|---|---|"]
    for r in d["rows"]:
        v = r["rms_mm"]
        L.append(f"| {r['model']} | {v['identity_mm']:.2f} | {v['expression_mm']:.2f} | {v['residual_mm']:.2f} |")
    if d.get("neutral"):
        L += ["", "How neutral the neutral face is: rms per vertex (mm) of the read-out's expression part B w_exp (about "
                  "zero = away from the ICT neutral; about the faces' mean = how much it changes from face to face) and "
                  "of the off-span residual.", "",
              "| faces | count | expression part mm | its spread mm | off-span residual mm |", "|---|---|---|---|---|"]
        for r in d["neutral"]:
            L.append(f"| {r['model']} | {r['faces']} | {r['expression_mm']:.2f} | {r['expression_mm_spread']:.2f} | "
                     f"{r['residual_mm']:.2f} |")
    return "\n".join(L) + "\n"


def card_section(d: dict, *, command: str, report: str = "training/reports/gan_leakage.md") -> str:
    """The model card's "Measured code leakage" section: the bundle's row of ``d`` (``leakage``)."""
    rows = [r for r in d["rows"] if r["model"].startswith("GAN bundle")]
    if not rows:
        raise ValueError("the report has no GAN bundle row (run without --gan-bundle?)")
    r = rows[0]
    floor = next(x for x in d["rows"] if x["model"].startswith("Training data"))
    sh = r["shares"]

    def share(part: str) -> str:
        return ", ".join(f"{f} code {100 * sh[f][part]:.1f}%" for f in sh)

    L = [CARD_BEGIN, "## Measured code leakage", "",
         f"Measured on this bundle (decoder.onnx through ONNX Runtime) by `{command}` (run from `training/`; "
         f"`{report}`), finished {d['finished_utc']} UTC. Each face is read out with the "
         "least-squares ICT model; the figures are the share of the variance of one part of the face (mm) that "
         "resampling one code alone moves. A decoupled model's identity code moves ~100% of the identity part and "
         "~0% of the expression part, its expression and viseme codes the reverse.", "",
         f"- expression part: {share('expression_mm')} (the corpus tensor's identity → expression share: "
         f"{100 * floor['shares']['identity']['expression_mm']:.1f}%);",
         f"- identity part: {share('identity_mm')};"]
    neutral = [n for n in d.get("neutral", []) if n["model"].startswith(r["model"])]
    data_neutral = next((n for n in d.get("neutral", []) if n["model"].startswith("Training data")), None)
    if neutral and data_neutral:
        n = neutral[0]
        L.append(f"- the `neutral` + `viseme_sil` presets on {n['faces']} random identity codes (noise 0) carry an ICT "
                 f"expression part of {n['expression_mm']:.2f} mm rms per vertex (spread {n['expression_mm_spread']:.2f} "
                 f"mm); the corpus' {data_neutral['faces']} neutral faces carry {data_neutral['expression_mm']:.2f} mm "
                 "(a neutral preset that is neutral on every identity comes close to that figure; the difference is "
                 "the expression the identity code brings of its own).")
    L.append(CARD_END)
    return "\n".join(L) + "\n"


def update_card(card: Path, section: str) -> None:
    """Put ``section`` into the model card between this report's markers (``report_files.update_card_section``)."""
    update_card_section(card, section, begin=CARD_BEGIN, end=CARD_END)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gan-bundle", type=Path, default=DEFAULT_BUNDLE)
    ap.add_argument("--checkpoint", action="append", type=Path, default=[],
                    help="a GAN run directory or a checkpoint .pt file (repeatable)")
    ap.add_argument("--out", type=Path, default=TRAINING_ROOT / "reports" / "gan_leakage.md")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--card", type=Path, default=None,
                    help="model card (MODEL_CARD.md) of --gan-bundle to write the measured section into")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    d = leakage(gan_bundle=a.gan_bundle, checkpoints=a.checkpoint)
    cmd = cli_command("mien_training.gan.code_leakage_report", runs=a.checkpoint, out=a.out,
                      default_out=ap.get_default("out"), flag="--checkpoint").rstrip()
    if a.gan_bundle != ap.get_default("gan_bundle"):
        cmd += f" --gan-bundle {a.gan_bundle}"
    write_markdown_and_json(a.out, markdown=render(d, command=cmd), data={"command": cmd, **d})
    print(f"wrote {a.out}")
    if a.card is not None:
        update_card(a.card, card_section(d, command=cmd, report=shown_path(a.out)))
        print(f"wrote the measured section of {a.card}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
