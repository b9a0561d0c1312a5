"""What a GAN checkpoint's critic calls "neutral": the expression head's blind spot.

    python -m mien_training.gan.expression_head_report --checkpoint runs/gan/pair_id_fp32/checkpoint_step900.pt \
        [--checkpoint ...] [--per-group 300] [--out reports/gan_expression_head.md] [--threads 1]

The critic's expression head C_exp is trained on the labelled samples only (thesis §5.3.3: the
seven basic emotions, neutral included); everything else in the corpus is unlabelled and ignored
by it. Whatever C_exp does not tell apart from neutral, the generator is free to put anywhere, the
identity code included. This report measures, per checkpoint,

* on corpus faces of the held-out identities (val + test), grouped by what they show (neutral;
  emotions at intensity >= 3, which carry the labels; emotions at intensity 1-2; and each
  unlabelled kind: single ARKit units, visemes, mixtures): the size of their expression (rms per
  vertex, mm, of the ICT read-out's expression part B w_exp, ``evaluation.code_leakage.readout_parts``),
  the share of them that C_exp classifies ``neutral``, the share that the viseme head
  classifies ``sil`` (silence, the viseme of the neutral face), and the share that both do (for
  those faces no head sees an expression), and in runs with the critic-only class ``other``
  (``LabelConfig.expression_other_kinds``) the share C_exp assigns to it;
* on generated faces at each expression label code T^exp[c] with prior identity, viseme and noise
  codes (as the expression phases of training draw them): the same figures, and the share
  C_exp assigns to c (their prior viseme codes may rightly show a viseme).

A head that calls faces with a large expression part neutral does not constrain that part.
Needs a checkpoint (the critic is not in the exported bundle).
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from ..report_files import TRAINING_ROOT
from .labels import OTHER_EXPRESSION
from .neutral_critic import NEUTRAL_CODES
from .train import Trainer
from .trainer_reports import checkpoint_arguments, measure_checkpoints, write_checkpoint_report

__all__ = ["HeadRow", "corpus_groups", "head_on_corpus", "head_at_label_codes", "render", "main"]

DEFAULT_OUT = TRAINING_ROOT / "reports" / "gan_expression_head.md"


@dataclass(frozen=True, kw_only=True)
class HeadRow:
    """One group of faces: how large their expression is and what the critic's heads call them."""

    faces: str
    count: int
    expression_part_mm: float      # mean over faces of the per-face rms of B w_exp (mm)
    neutral_percent: float         # C_exp argmax = neutral
    silence_percent: float         # viseme head argmax = sil
    both_percent: float            # both at once: neither head sees an expression
    # C_exp argmax = the critic-only class ``other`` (runs with ``LabelConfig.expression_other_kinds``)
    other_percent: float | None = None
    own_class_percent: float | None = None   # generated rows: C_exp argmax = the code's class


def corpus_groups(*, split: np.ndarray, emotion: np.ndarray, intensity: np.ndarray,
                  kind: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean masks of the held-out (not train) corpus faces by what they show."""
    held = split != "train"
    groups = {"neutral (emotion 0)": held & (emotion == 0),
              "emotion, intensity >= 3": held & (emotion > 0) & (intensity >= 3),
              "emotion, intensity 1-2": held & (emotion > 0) & (intensity >= 1) & (intensity <= 2)}
    for k in sorted(set(kind.tolist()) - {"tensor"}):
        groups[f"unlabelled kind {k}"] = held & (kind == k)
    return groups


def _expression_mm(readout, faces: np.ndarray) -> np.ndarray:
    from ..evaluation.code_leakage import readout_parts

    p = readout_parts(readout, faces)["expression_mm"]
    return np.sqrt((p ** 2).reshape(len(faces), -1, 3).sum(-1).mean(-1))


@torch.no_grad()
def _heads(trainer: Trainer, faces: np.ndarray) -> dict[str, np.ndarray]:
    """argmax class of the expression and viseme heads, per face."""
    heads = tuple(h for h in ("expression", "viseme") if h in trainer.heads)
    out: dict[str, list[np.ndarray]] = {h: [] for h in heads}
    for s in range(0, len(faces), 128):
        x = torch.from_numpy(np.ascontiguousarray(faces[s:s + 128], dtype=np.float32))
        o, _ = trainer.D.critic(trainer.D.image(x), heads=heads)
        for h in heads:
            out[h].append(o[h].argmax(1).numpy())
    return {h: np.concatenate(v) for h, v in out.items()}


def _row(trainer: Trainer, readout, faces: np.ndarray, *, name: str, own: int | None = None) -> HeadRow:
    names = trainer.data.labels.names
    pred = _heads(trainer, faces)

    def hit(head: str, cls: int) -> np.ndarray:
        return pred[head] == cls if head in pred else np.zeros(len(faces), bool)

    def pct(head: str, cls: int) -> float:
        return float(100 * hit(head, cls).mean()) if head in pred else float("nan")

    neutral = list(names["expression"]).index(NEUTRAL_CODES["expression"])
    head_names = trainer.data.labels.head_names("expression")
    other = head_names.index(OTHER_EXPRESSION) if OTHER_EXPRESSION in head_names else None
    sil = list(names["viseme"]).index(NEUTRAL_CODES["viseme"])
    return HeadRow(faces=name, count=len(faces), expression_part_mm=float(_expression_mm(readout, faces).mean()),
                   neutral_percent=pct("expression", neutral), silence_percent=pct("viseme", sil),
                   both_percent=float(100 * (hit("expression", neutral) & hit("viseme", sil)).mean()),
                   own_class_percent=None if own is None else pct("expression", own),
                   other_percent=None if other is None else pct("expression", other))


def head_on_corpus(trainer: Trainer, corpus, readout, *, per_group: int = 300, seed: int = 0) -> list[HeadRow]:
    """One row per :func:`corpus_groups` group (at most ``per_group`` random faces each)."""
    rng = np.random.default_rng(seed)
    rows = []
    for name, m in corpus_groups(split=corpus.split, emotion=corpus.emotion, intensity=corpus.intensity,
                                 kind=corpus.kind).items():
        idx = np.nonzero(m)[0]
        if idx.size == 0:
            continue
        if idx.size > per_group:
            idx = np.sort(rng.choice(idx, size=per_group, replace=False))
        rows.append(_row(trainer, readout, np.asarray(corpus.vertices[idx], np.float32), name=name))
    return rows


def head_at_label_codes(trainer: Trainer, readout, *, per_class: int = 200, seed: int = 5) -> list[HeadRow]:
    """One row per expression class c: G(prior z_id, T^exp[c], prior z_vis, prior noise)."""
    g = torch.Generator().manual_seed(seed)
    dims = trainer.G.factor_dims
    rows = []
    for c, name in enumerate(trainer.data.labels.names["expression"]):
        codes = {f: torch.randn(per_class, d, generator=g) for f, d in dims.items()}
        codes["expression"] = trainer.fixed_codes["expression"][c].expand(per_class, -1).clone()
        with torch.no_grad():
            faces = trainer.G(**codes).numpy()
        rows.append(_row(trainer, readout, faces, name=f"G at T^exp[{name}], prior identity / viseme / noise",
                         own=c))
    return rows


def render(result: dict) -> str:
    lines = ["# What the GAN critic's expression head calls neutral", "",
             f"Generated by `{result['command']}` (run from `training/`), finished {result['finished']}, "
             f"{result['threads']} torch thread(s), corpus `{result['corpus']}`. Corpus rows: faces of the "
             "held-out identities (val + test) by what they show; generated rows: G at each expression label "
             "code with prior identity, viseme and noise codes (a prior viseme code may rightly show a viseme). Expression part: mean per-face rms (mm) of the "
             "ICT read-out's expression part B w_exp (`evaluation.code_leakage.readout_parts`). Neutral %: "
             "share the critic's expression head classifies `neutral`; sil %: share its viseme head classifies "
             "`sil`; both %: share that both heads call neutral / sil (no head sees an expression); own class %: share "
             "the expression head assigns to the code's class; other %: share it assigns to the critic-only class "
             "`other` (runs with `--expression-other` only). The expression head learns from the labelled samples "
             "only (neutral and six emotions at intensity >= 3, plus the `other` kinds where set); a group with "
             "a large expression part that it calls neutral is a blind spot the generator is not held to.", ""]
    for ck in result["checkpoints"]:
        lines += [f"## `{ck['checkpoint']}` (step {ck['step']})", "",
                  "| faces | count | expression part mm | neutral % | sil % | both % | own class % | other % |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in ck["rows"]:
            own, other = ("" if r.get(k) is None else f"{r[k]:.1f}" for k in ("own_class_percent", "other_percent"))
            lines.append(f"| {r['faces']} | {r['count']} | {r['expression_part_mm']:.2f} | "
                         f"{r['neutral_percent']:.1f} | {r['silence_percent']:.1f} | {r['both_percent']:.1f} | "
                         f"{own} | {other} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from ..evaluation.data import load_eval_corpus
    from ..evaluation.decoupling_ground_truth import fit_readout

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    checkpoint_arguments(ap, default_out=DEFAULT_OUT)
    ap.add_argument("--per-group", type=int, default=300, help="corpus faces per group (at most)")
    ap.add_argument("--per-class", type=int, default=200, help="generated faces per expression class")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    corpus = load_eval_corpus()
    tr_idx = np.nonzero(corpus.split == "train")[0]
    readout = fit_readout(corpus.vertices, tr_idx, identity_weights=corpus.identity_weights[tr_idx],
                          expression_weights=corpus.expression_weights[tr_idx], region=corpus.region)

    def measure(tr) -> dict:
        if tr.data.corpus_cache_key != corpus.key:   # the checkpoint's own corpus: checked by load_trainer
            raise SystemExit(f"the cached training corpus {tr.data.corpus_cache_key} is not the evaluation "
                             f"corpus {corpus.key}")
        res = head_on_corpus(tr, corpus, readout, per_group=a.per_group) + head_at_label_codes(
            tr, readout, per_class=a.per_class)
        return {"rows": [dataclasses.asdict(r) for r in res]}

    rows = measure_checkpoints(a.checkpoint, threads=a.threads, measure=measure, with_judges=False)
    write_checkpoint_report(module="mien_training.gan.expression_head_report", args=a, default_out=DEFAULT_OUT,
                            options=(("per-group", a.per_group, 300), ("per-class", a.per_class, 200)),
                            fields={"corpus": corpus.key, "checkpoints": rows}, render=render)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
