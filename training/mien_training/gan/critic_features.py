"""Decoupling as the critic's own class branches see it, next to the independent judges.

    python -m mien_training.gan.critic_features --run runs/gan/full_long [--run ...] [--out reports/gan_critic.md]

The generator is trained to make faces that share a code align in the critic's branch
features (the feature loss, eqs. 5.10-5.11) and to be classified by the critic's heads; the
evaluation then judges them with independent embedding nets (``evaluation.embedding``). This
command measures both on the same pairs, for each run:

* in the critic's 2048-d branch features f (eqs. 5.10-5.11), the mean (1 - cos) of
  - real training pairs of the same identity (different expressions) and of random real pairs
    (identity branch); real pairs with the same expression label on different identities and random
    labelled real pairs (expression branch);
  - generated pairs sharing the identity code (everything else resampled) and random generated
    pairs (identity branch); pairs sharing the expression + viseme codes and random pairs
    (expression branch);
* the mean top-1 probability of the identity head on generated faces with random identity codes
  and on real faces;
* on the same generated pairs, the identity judge's "same" rate (distance < its tau).

If the critic's features call generated same-code pairs as close as real same-identity pairs while
the judge calls most of them different people, the generator has satisfied the critic's notion of
identity without producing one identity (read: the critic's identity branch is blind to what the
expression codes change). Shapes/units: features dimensionless; n pairs per set (``--pairs``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from ..report_files import TRAINING_ROOT, cli_command, shown_path, write_markdown_and_json

__all__ = ["measure_run", "render", "main"]



def _one_minus_cos(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((1.0 - torch.nn.functional.cosine_similarity(a.float(), b.float(), dim=1)).mean())


@torch.no_grad()
def measure_run(run: Path, *, embedder, pairs: int = 256, seed: int = 0) -> dict:
    from .checkpoint import checkpoint_path, load_checkpoint
    from .train import Trainer, load_training_data

    ck = checkpoint_path(run)
    _, meta = load_checkpoint(ck)
    data = load_training_data(config=meta.config)
    tr = Trainer(config=meta.config, data=data, fit_output_subspace=False)
    tr.load(ck)
    D, G, lab = tr.D.eval(), tr.G.eval(), data.labels
    rng = np.random.default_rng(seed)
    ti = np.asarray(lab.train_index)

    def faces(idx: np.ndarray) -> torch.Tensor:
        order = np.argsort(idx)
        x = np.asarray(data.vertices[idx[order]], np.float32)
        out = np.empty_like(x)
        out[order] = x
        return torch.from_numpy(out)

    def feats(x: torch.Tensor, head: str) -> tuple[torch.Tensor, torch.Tensor]:
        out, f = D.critic(D.image(x), heads=(head,))
        return f[head], out[head]

    res: dict = {"run": str(run), "step": int(meta.step), "pairs": pairs, "seed": seed}
    ids = lab.identity[ti]
    a = rng.choice(ti, pairs)
    same = np.array([rng.choice(ti[(ids == lab.identity[i]) & (ti != i)]) for i in a])
    other = rng.choice(ti, pairs)
    fa, la = feats(faces(a), "identity")
    res["identity_real_same"] = _one_minus_cos(fa, feats(faces(same), "identity")[0])
    res["identity_real_random"] = _one_minus_cos(fa, feats(faces(other), "identity")[0])
    res["identity_top1_real"] = float(la.float().softmax(1).max(1).values.mean())
    g = torch.Generator().manual_seed(seed)
    dims = G.factor_dims

    def codes() -> dict[str, torch.Tensor]:
        return {f: torch.randn(pairs, d, generator=g) for f, d in dims.items()}

    c1, c3 = codes(), codes()
    c2 = codes()
    c2["identity"] = c1["identity"].clone()
    x1, x2, x3 = G(**c1), G(**c2), G(**c3)
    f1, l1 = feats(x1, "identity")
    res["identity_fake_same_code"] = _one_minus_cos(f1, feats(x2, "identity")[0])
    res["identity_fake_random"] = _one_minus_cos(f1, feats(x3, "identity")[0])
    res["identity_top1_fake"] = float(l1.float().softmax(1).max(1).values.mean())
    e1, e2 = embedder.embed(x1.numpy(), which="identity"), embedder.embed(x2.numpy(), which="identity")
    res["judge_identity_same_percent"] = float(100.0 * (np.linalg.norm(e1 - e2, axis=1)
                                                       < embedder.thresholds["identity"]["tau"]).mean())
    if "expression" in tr.heads:
        ex = lab.expression
        li = ti[ex[ti] >= 0]
        a = rng.choice(li, pairs)
        same = np.array([rng.choice(li[(ex[li] == ex[i]) & (lab.identity[li] != lab.identity[i])]) for i in a])
        other = rng.choice(li, pairs)
        fa = feats(faces(a), "expression")[0]
        res["expression_real_same_label"] = _one_minus_cos(fa, feats(faces(same), "expression")[0])
        res["expression_real_random"] = _one_minus_cos(fa, feats(faces(other), "expression")[0])
        c2 = codes()
        for f in ("expression", "viseme"):
            if f in c2:
                c2[f] = c1[f].clone()
        f1 = feats(x1, "expression")[0]
        res["expression_fake_same_code"] = _one_minus_cos(f1, feats(G(**c2), "expression")[0])
        res["expression_fake_random"] = _one_minus_cos(f1, feats(x3, "expression")[0])
    return res


def render(d: dict, *, command: str) -> str:
    L = ["# Decoupling in the critic's own features vs. the identity judge\n",
         f"Generated by `{command}` (run from `training/`), finished {d['finished_utc']} UTC. Mean (1 − cos) of the "
         "critic's 2048-d branch features (the f of eqs. 5.10–5.11) over pairs; lower = closer. Real pairs from the "
         "training split; generated pairs share the named code, everything else resampled from the prior.\n",
         "| run (step) | id. branch: real same id | real random | generated same id code | generated random "
         "| judge: generated same id code judged same % | id. head top-1 prob. real / generated "
         "| expr. branch: real same label | real random | generated same expr. + vis. code | generated random |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in d["runs"]:
        e = (f"{r['expression_real_same_label']:.3f} | {r['expression_real_random']:.3f} | "
             f"{r['expression_fake_same_code']:.3f} | {r['expression_fake_random']:.3f}"
             if "expression_real_same_label" in r else "– | – | – | –")
        L.append(f"| `{shown_path(r['run'])}` ({r['step']}) | {r['identity_real_same']:.3f} | {r['identity_real_random']:.3f} | "
                 f"{r['identity_fake_same_code']:.3f} | {r['identity_fake_random']:.3f} | "
                 f"{r['judge_identity_same_percent']:.1f} | {r['identity_top1_real']:.3f} / {r['identity_top1_fake']:.3f} | {e} |")
    L.append("")
    L.append(f"{d['runs'][0]['pairs']} pairs per set, seed {d['runs'][0]['seed']}; judge: the identity embedding net of "
             f"`evaluation.embedding` with its validation threshold τ = {d['tau']:.4f}.\n")
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    from ..evaluation.data import load_eval_corpus
    from ..evaluation.embedding import DEFAULT_CACHE, load_or_train_embeddings

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="append", type=Path, required=True, help="a GAN run directory (repeatable)")
    ap.add_argument("--out", type=Path, default=TRAINING_ROOT / "reports" / "gan_critic.md")
    ap.add_argument("--pairs", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    emb = load_or_train_embeddings(load_eval_corpus(), cache=DEFAULT_CACHE)
    runs = [measure_run(r, embedder=emb, pairs=a.pairs) for r in a.run]
    d = {"runs": runs, "tau": float(emb.thresholds["identity"]["tau"]),
         "finished_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())}
    cmd = cli_command("mien_training.gan.critic_features", runs=a.run, out=a.out, default_out=ap.get_default("out"))
    write_markdown_and_json(a.out, markdown=render(d, command=cmd), data={"command": cmd, **d})
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
