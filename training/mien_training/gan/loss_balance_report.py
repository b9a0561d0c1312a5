"""How strongly each term of the generator loss pulls on the generator, at saved checkpoints.

    python -m mien_training.gan.loss_balance_report --checkpoint runs/gan/pair_id_fp32/checkpoint_step450.pt \
        [--checkpoint ...] [--batches 4] [--out reports/gan_loss_balance.md] [--threads 1]

The generator minimises a sum of weighted terms (thesis eq. 5.8: adversarial, classification,
feature, Laplacian; plus the side critics of this project), ``Trainer.generator_terms``. A term's
weight says little about its influence: the terms have different scales and their gradients point
in different directions. This report measures, at a checkpoint (its generator, critic and side
critics as saved), per labelled phase and per term t with weight already applied,

* ``value``: the term, averaged over ``batches`` batches of ``batch`` codes drawn as in training;
* ``|grad|``: the L2 norm of d t / d theta_G over all generator parameters;
* ``share``: |grad_t| / |grad of the sum| (the terms' shares need not sum to 1: gradients cancel);
* ``cos``: cosine between grad_t and the gradient of the whole loss: near 0, the term barely
  steers the update; negative, the others override it.

Adam rescales each parameter's step by its running gradient RMS, so a term with a small share
moves the weights little whatever its weight. Batches are drawn from a generator seeded with
``seed``, not the run's stored random state, so the figures do not depend on where a run stopped.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..report_files import TRAINING_ROOT, cli_command, shown_path, write_markdown_and_json
from .train import Trainer

__all__ = ["TermGradient", "term_gradients", "load_trainer", "render", "main"]

DEFAULT_OUT = TRAINING_ROOT / "reports" / "gan_loss_balance.md"


@dataclass(frozen=True, kw_only=True)
class TermGradient:
    """One term of the generator loss in one phase, averaged over batches (see the module doc)."""

    phase: str
    term: str
    value: float
    grad_norm: float
    share: float
    cos_total: float


def term_gradients(trainer: Trainer, *, batches: int = 4, batch: int | None = None,
                   seed: int = 2024) -> list[TermGradient]:
    """Per-phase, per-term generator gradients of ``trainer``'s loss (no parameter is changed).

    ``batch`` defaults to the run's batch size. The trainer's random state is replaced by one
    seeded with ``seed`` (so call this on a trainer that is not trained further).
    """
    if batches < 1:
        raise ValueError(f"batches must be >= 1, got {batches}")
    b = batch or trainer.config.optim.batch_size
    sigma = trainer.config.discriminator.instance_noise
    trainer.gen = torch.Generator().manual_seed(seed)
    params = [p for p in trainer.G.parameters() if p.requires_grad]
    frozen = list(trainer.D.parameters()) + [p for net in trainer.side_critics.values() for p in net.parameters()]
    was = [p.requires_grad for p in frozen]
    for p in frozen:
        p.requires_grad_(False)
    out: list[TermGradient] = []
    try:
        for phase in trainer.heads:
            acc: dict[str, list[tuple[float, float, float, float]]] = {}
            for _ in range(batches):
                codes, cls_lab, masks = trainer.sample_codes(phase=phase, batch=b)
                terms, _ = trainer.generator_terms(phase=phase, codes=codes, cls_lab=cls_lab, pair_masks=masks,
                                                   sigma=sigma)
                flat: dict[str, torch.Tensor] = {}
                for name, t in terms.items():
                    g = torch.autograd.grad(t, params, retain_graph=True, allow_unused=True)
                    flat[name] = torch.cat([(gi if gi is not None else torch.zeros_like(p)).reshape(-1)
                                            for gi, p in zip(g, params)]).double()
                total = sum(flat.values())
                tn = float(total.norm())
                for name, g in flat.items():
                    gn = float(g.norm())
                    cos = float(g @ total) / (gn * tn) if gn > 0 and tn > 0 else 0.0
                    acc.setdefault(name, []).append((float(terms[name].detach()), gn, gn / tn if tn > 0 else 0.0,
                                                     cos))
            for name, vals in acc.items():
                v = np.asarray(vals).mean(0)
                out.append(TermGradient(phase=phase, term=name, value=float(v[0]), grad_norm=float(v[1]),
                                        share=float(v[2]), cos_total=float(v[3])))
    finally:
        for p, w in zip(frozen, was):
            p.requires_grad_(w)
    return out


def load_trainer(checkpoint: Path) -> Trainer:
    """A :class:`Trainer` with a checkpoint's config, corpus, networks and side critics loaded."""
    from .checkpoint import load_checkpoint
    from .train import load_training_data

    cfg = load_checkpoint(checkpoint)[1].config
    tr = Trainer(config=cfg, data=load_training_data(config=cfg))
    tr.load(checkpoint)
    return tr


def render(result: dict) -> str:
    lines = ["# GAN generator loss: how hard each term pulls", "",
             f"Generated by `{result['command']}` (run from `training/`), finished {result['finished']}, "
             f"{result['threads']} torch thread(s); {result['batches']} batches of {result['batch']} codes per "
             "phase, drawn as in training from a fixed seed. Per term (weight applied): its value, the L2 norm "
             "of its gradient over the generator's parameters, that norm over the norm of the whole loss' "
             "gradient (share), and the cosine between the two (near 0: the term barely steers the update). "
             "Terms: adversarial (lambda_1 -E[D]), classification (lambda_2 CE of the phase's head; "
             "lambda_2_identity in identity phases where set), feature_<g> (lambda_3 L_FEAT of pairs sharing "
             "factor g's code), laplacian (lambda_4 L_reg), side_<critic> (the side critics' adversarial terms).",
             ""]
    for ck in result["checkpoints"]:
        lines += [f"## `{ck['checkpoint']}` (step {ck['step']})", "",
                  f"Loss weights: {ck['weights']}.", "",
                  "| phase | term | value | grad norm | share of total | cos with total |", "|---|---|---|---|---|---|"]
        for r in ck["terms"]:
            lines.append(f"| {r['phase']} | {r['term']} | {r['value']:.4g} | {r['grad_norm']:.4g} | "
                         f"{100 * r['share']:.1f}% | {r['cos_total']:+.3f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    import dataclasses

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", type=Path, action="append", required=True,
                    help="a GAN run directory or checkpoint .pt file (repeatable)")
    ap.add_argument("--batches", type=int, default=4)
    ap.add_argument("--batch", type=int, default=None, help="codes per batch (default: the run's batch size)")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    rows = []
    for ck in a.checkpoint:
        t0 = time.time()
        tr = load_trainer(ck)
        terms = term_gradients(tr, batches=a.batches, batch=a.batch, seed=a.seed)
        lc = tr.loss_cfg
        weights = {k: v for k, v in dataclasses.asdict(lc).items() if k.startswith("lambda") and v is not None}
        rows.append({"checkpoint": shown_path(ck), "step": int(tr.step), "weights": weights,
                     "terms": [dataclasses.asdict(t) for t in terms]})
        print(f"{shown_path(ck)} (step {tr.step}): {len(terms)} terms ({time.time() - t0:.0f}s)", flush=True)
    cmd = cli_command("mien_training.gan.loss_balance_report", runs=a.checkpoint, out=a.out,
                      default_out=DEFAULT_OUT, flag="--checkpoint")
    cmd += "".join(f" --{k} {v}" for k, v, d in (("batches", a.batches, 4), ("batch", a.batch, None),
                                                  ("seed", a.seed, 2024)) if v != d)
    result = {"command": cmd,
              "finished": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
              "threads": a.threads, "batches": a.batches, "batch": a.batch or "the run's", "checkpoints": rows}
    write_markdown_and_json(a.out, markdown=render(result), data=result)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
