"""Decoupling and diversity of GAN checkpoints, for comparing training variants at equal steps.

    python -m mien_training.gan.checkpoint_probe --checkpoint runs/gan/area_lap/checkpoint_step900.pt \
        --checkpoint runs/gan/pair_id/checkpoint_step900.pt [--gan-bundle ../assets/models/ict-gan] \
        [--out reports/gan_probe.md] [--threads 1]

The decoupling part of ``evaluate_gan`` (same functions, sizes and seeds, so a checkpoint's figures
equal its row there up to torch's thread count), without the MAE / linear rows, the specificity and
the landmark fits: one to two minutes per checkpoint on a quiet 2-core machine instead of the
whole evaluation. Per checkpoint:

* Dec-Id / Dec-Exp: % of pairs sharing the identity (resp. expression + viseme) codes that the
  triplet-loss judges call "same" (``evaluation.decoupling_embedding``, n = 100 anchors x m = 10);
* the judges' chance level on unrelated pairs (a score counts only above it);
* identity decoupling with only the expression (resp. viseme, noise) code resampled;
* the ground-truth spread ratios (``evaluation.decoupling_ground_truth``; 1 = the code says nothing);
* diversity (global / same identity / same expression, mm, ``evaluation.diversity``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from ..report_files import TRAINING_ROOT, cli_command, shown_path, write_markdown_and_json

__all__ = ["probe", "render", "main"]


def probe(checkpoints: list[Path], *, bundles: tuple[Path, ...] = (), log=print) -> dict:
    from ..evaluate_gan import EvalSizes, model_decoupling
    from ..evaluation.data import load_eval_corpus
    from ..evaluation.decoupling_embedding import EmbeddingDecouplingConfig
    from ..evaluation.decoupling_ground_truth import GroundTruthConfig, fit_readout, model_ground_truth_decoupling
    from ..evaluation.diversity import DiversityConfig, model_diversity
    from ..evaluation.embedding import DEFAULT_CACHE, load_or_train_embeddings
    from ..evaluation.face_models import load_gan_bundle

    sizes = EvalSizes()
    corpus = load_eval_corpus()
    emb = load_or_train_embeddings(corpus, cache=DEFAULT_CACHE)
    tr = np.nonzero(corpus.split == "train")[0]
    readout = fit_readout(corpus.vertices, tr, identity_weights=corpus.identity_weights[tr],
                          expression_weights=corpus.expression_weights[tr], region=corpus.region)
    dec = EmbeddingDecouplingConfig(n=sizes.decoupling_n, m=sizes.decoupling_m, seed=sizes.seed)
    gt = GroundTruthConfig(n_identity=sizes.gt_identities, n_expression=sizes.gt_expressions, seed=sizes.seed)
    div = DiversityConfig(pairs=sizes.diversity_pairs, seed=sizes.seed)
    rows = []
    # loaded one at a time, in the loop; a bundle has no training step (None)
    loaders = [lambda b=b: load_gan_bundle(b, name=shown_path(b), threads=torch.get_num_threads()) for b in bundles]
    loaders += [lambda ck=ck: _checked_run(ck, corpus_key=corpus.key) for ck in checkpoints]
    for load in loaders:
        t0 = time.time()
        m = load()
        dd = model_decoupling(m, emb, config=dec)
        meta = getattr(m, "meta", None)
        r = {"checkpoint": m.name, "step": None if meta is None else int(meta.step),
             "identity": dd["identity"]["percent_same"], "expression": dd["expression"]["percent_same"],
             **{k: v["percent_same"] for k, v in dd.items() if k.startswith("identity_resample_")},
             "chance": {j: dd["chance"][j]["percent_same"] for j in ("identity", "expression")}}
        r["ground_truth"] = model_ground_truth_decoupling(m, readout, config=gt)
        r["diversity"] = model_diversity(m, region=corpus.region, config=div)
        r["seconds"] = time.time() - t0
        log(f"{r['checkpoint']} ({_step_label(r['step'])}): dec-id {r['identity']:.1f} dec-exp {r['expression']:.1f} "
            f"chance {r['chance']} ({r['seconds']:.0f}s)")
        rows.append(r)
    return {"rows": rows, "sizes": {"decoupling_n": dec.n, "decoupling_m": dec.m, "seed": dec.seed,
                                    "gt_identities": gt.n_identity, "gt_expressions": gt.n_expression,
                                    "diversity_pairs": div.pairs},
            "threads": torch.get_num_threads(), "finished_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())}


def _checked_run(checkpoint: Path, *, corpus_key: str):
    """The checkpoint's generator as a face model, refused (``CorpusMismatchError``) when it was trained on
    another corpus than the one the judges are read from."""
    from ..evaluation.face_models import GanFaceModel
    from .checkpoint import require_same_corpus

    m = GanFaceModel.from_run(checkpoint, name=shown_path(checkpoint))
    require_same_corpus(m.meta, corpus_key, what=shown_path(checkpoint))
    return m


def _step_label(step: int | None) -> str:
    return "bundle" if step is None else str(step)


def render(d: dict, *, command: str) -> str:
    L = ["# GAN checkpoints: decoupling and diversity\n",
         f"Generated by `{command}` (run from `training/`), finished {d['finished_utc']} UTC, {d['threads']} torch "
         f"thread(s). Same functions, sizes and seeds as `evaluate_gan` (n = {d['sizes']['decoupling_n']} anchors × "
         f"m = {d['sizes']['decoupling_m']} partners). Dec-Id / Dec-Exp: % of pairs sharing the identity (expression + "
         "viseme) codes judged \"same\"; chance: the same judges on unrelated pairs. Id. with only exp. / vis. "
         "resampled: identity decoupling when only that code changes. GT ratio: spread of the ICT weights read out of "
         "faces sharing the code, over their spread across all faces (lower = better). Div: mean vertex distance, mm.\n",
         "| checkpoint (step) or bundle | Dec-Id % | Dec-Exp % | chance Id / Exp % | Id. with only exp. / vis. resampled % "
         "| GT exp. / id. ratio | Div / Div-Id / Div-Exp mm |",
         "|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        g, v = r["ground_truth"], r["diversity"]
        L.append(f"| `{r['checkpoint']}` ({_step_label(r['step'])}) | {r['identity']:.1f} | {r['expression']:.1f} | "
                 f"{r['chance']['identity']:.1f} / {r['chance']['expression']:.1f} | "
                 f"{r.get('identity_resample_expression', float('nan')):.1f} / "
                 f"{r.get('identity_resample_viseme', float('nan')):.1f} | "
                 f"{g['expression_ratio']:.2f} / {g['identity_ratio']:.2f} | "
                 f"{v['global']:.2f} / {v['identity']:.2f} / {v['expression']:.2f} |")
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", action="append", type=Path, default=[],
                    help="a run directory or a checkpoint .pt file (repeatable)")
    ap.add_argument("--gan-bundle", action="append", type=Path, default=[],
                    help="a shipped GAN bundle directory, e.g. ../assets/models/ict-gan (repeatable; listed first)")
    ap.add_argument("--out", type=Path, default=TRAINING_ROOT / "reports" / "gan_probe.md")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    if not a.checkpoint and not a.gan_bundle:
        ap.error("give at least one --checkpoint or --gan-bundle")
    torch.set_num_threads(a.threads)
    d = probe(a.checkpoint, bundles=tuple(a.gan_bundle))
    cmd = cli_command("mien_training.gan.checkpoint_probe", runs=a.checkpoint, out=a.out,
                      default_out=ap.get_default("out"), flag="--checkpoint")
    cmd = " ".join([cmd, *(f"--gan-bundle {b}" for b in a.gan_bundle)])
    write_markdown_and_json(a.out, markdown=render(d, command=cmd), data={"command": cmd, **d})
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
