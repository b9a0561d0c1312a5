"""Sanity checks of a trained generator (not the project's evaluation protocol; quick numbers).

    python -m mien_training.gan.sanity --run runs/gan/full [--checkpoint runs/gan/full/checkpoint_step500.pt]

On the narrow face region (template vertices < eval_vertex_count, mm):

* expression fields: F_e = mean over the first ``n_id`` fixed identity codes T^id_k of
  G(T^id_k, T^exp_e, T^vis_sil, 0) - G(T^id_k, T^exp_neutral, T^vis_sil, 0), compared with the real
  fields R_e = mean over the complete-tensor train identities of (emotion e at intensity 4 - neutral):
  cosine matrix cos(F_e, R_e') (6 x 6 emotions), rms magnitudes, and the mouth-corner (landmarks 48 / 54)
  displacement of happiness (a smile lifts (+y) and widens (|x| up) the corners);
* specificity: mean over ``n_samples`` prior samples of the mean vertex distance to the nearest of
  ``n_train`` random train samples, next to the same number for held-out (val/test) real faces and for
  the reference (mean) face alone;
* diversity: mean vertex distance between random pairs of prior samples (real data: random train pairs).

Writes ``sanity.json`` next to the checkpoint and prints it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from .checkpoint import checkpoint_path, load_generator, sanity_path
from .labels import select_labels

__all__ = ["main"]


def _mean_vertex_dist_to_nearest(x: torch.Tensor, bank: torch.Tensor, *, chunk: int = 200) -> torch.Tensor:
    """(n, v, 3), (m, v, 3) -> (n,) min over the bank of the mean per-vertex distance (mm)."""
    out = []
    for i in range(x.shape[0]):
        best = torch.full((), float("inf"))
        for s in range(0, bank.shape[0], chunk):
            d = (bank[s:s + chunk] - x[i]).norm(dim=-1).mean(-1).min()
            best = torch.minimum(best, d)
        out.append(best)
    return torch.stack(out)


@torch.no_grad()
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--checkpoint", type=Path, default=None)
    ap.add_argument("--n-id", type=int, default=20)
    ap.add_argument("--n-samples", type=int, default=100)
    ap.add_argument("--n-train", type=int, default=1500)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    from mien_training.config import CorpusConfig
    from mien_training.cached_corpus import load_cached_corpus

    ck = a.checkpoint or checkpoint_path(a.run)
    g, meta = load_generator(ck)
    corpus = load_cached_corpus(CorpusConfig())
    labels = select_labels(corpus, config=meta.config.labels)
    ev = int(corpus.template.eval_vertex_count)
    V = corpus.vertices
    T = {k: torch.as_tensor(v) for k, v in meta.fixed_codes.items()}
    names = meta.label_names["expression"]
    gen = torch.Generator().manual_seed(7)
    k = min(a.n_id, T["identity"].shape[0])
    ident = T["identity"][:k]
    vis = T["viseme"][0].expand(k, -1)
    noise = torch.zeros(k, g.factor_dims["noise"])

    def G(idc, exc, vic, nz):
        return g(idc, exc, vic, nz)[:, :ev]

    base = G(ident, T["expression"][0].expand(k, -1), vis, noise)
    fake = {e: (G(ident, T["expression"][i].expand(k, -1), vis, noise) - base).mean(0) for i, e in enumerate(names)}
    # real fields on complete-tensor train identities
    emo = np.asarray(corpus.emotion)
    inten = np.asarray(corpus.intensity)
    ids = np.asarray(corpus.identity_id)
    split = np.asarray(corpus.split).astype(str)
    kind = np.asarray(corpus.kind).astype(str)
    tens = (kind == "tensor") & (split == "train")
    neutral_of = {int(i): j for j, i in zip(np.nonzero(tens & (emo == 0))[0], ids[tens & (emo == 0)])}
    real = {}
    for ei, e in enumerate(names):
        if ei == 0:
            continue
        sel = np.nonzero(tens & (emo == ei) & (inten == 4))[0]
        sel = [j for j in sel if int(ids[j]) in neutral_of]
        d = np.stack([np.asarray(V[j, :ev], np.float64) - np.asarray(V[neutral_of[int(ids[j])], :ev], np.float64)
                      for j in sel])
        real[e] = torch.as_tensor(d.mean(0), dtype=torch.float32)
    emos = [e for e in names if e != "neutral"]
    cos = np.array([[float(torch.nn.functional.cosine_similarity(fake[e].reshape(1, -1), real[r].reshape(1, -1)))
                     for r in emos] for e in emos])
    rms = lambda f: float(f.pow(2).sum(-1).mean().sqrt())  # noqa: E731
    lm = np.asarray(corpus.template.landmarks)
    corners = [int(lm[48]), int(lm[54])]

    def corner_motion(f):
        d = f[corners].numpy()
        return {"dy_mm": float(d[:, 1].mean()), "outward_dx_mm": float((-d[0, 0] + d[1, 0]) / 2), "dz_mm": float(d[:, 2].mean())}

    # specificity and diversity
    n = a.n_samples
    codes = {f: torch.randn(n, d, generator=gen) for f, d in g.factor_dims.items()}
    samples = g(**codes)[:, :ev]
    rng = np.random.default_rng(0)
    tr = labels.train_index
    bank_idx = np.sort(rng.choice(tr, size=min(a.n_train, len(tr)), replace=False))
    bank = torch.as_tensor(np.asarray(V[bank_idx, :ev], np.float32))
    held = np.nonzero(split != "train")[0]
    held_idx = np.sort(rng.choice(held, size=min(n, len(held)), replace=False))
    held_x = torch.as_tensor(np.asarray(V[held_idx, :ev], np.float32))
    spec = float(_mean_vertex_dist_to_nearest(samples, bank).mean())
    spec_held = float(_mean_vertex_dist_to_nearest(held_x, bank).mean())
    spec_ref = float(_mean_vertex_dist_to_nearest(g.reference[None, :ev], bank).mean())
    perm = torch.randperm(n, generator=gen)
    div = float((samples - samples[perm]).norm(dim=-1).mean())
    rp = rng.choice(len(bank_idx), size=(n, 2))
    div_real = float((bank[rp[:, 0]] - bank[rp[:, 1]]).norm(dim=-1).mean())
    out = {
        "checkpoint": str(ck), "step": meta.step, "ablation": meta.ablation,
        "expression_cosine_fake_vs_real": {e: {r: round(float(cos[i, j]), 3) for j, r in enumerate(emos)} for i, e in enumerate(emos)},
        "expression_diag_cosine": {e: round(float(cos[i, i]), 3) for i, e in enumerate(emos)},
        "expression_argmax_matches": int((cos.argmax(1) == np.arange(len(emos))).sum()),
        "expression_rms_mm_fake": {e: round(rms(fake[e]), 3) for e in emos},
        "expression_rms_mm_real": {e: round(rms(real[e]), 3) for e in emos},
        "happiness_mouth_corners_fake": corner_motion(fake["happiness"]),
        "happiness_mouth_corners_real": corner_motion(real["happiness"]),
        "specificity_mm_samples": round(spec, 3), "specificity_mm_heldout_real": round(spec_held, 3),
        "specificity_mm_reference_face": round(spec_ref, 3),
        "diversity_mm_samples": round(div, 3), "diversity_mm_real_train": round(div_real, 3),
        "settings": {"n_id": k, "n_samples": n, "n_train_bank": int(len(bank_idx)), "region_vertices": ev},
    }
    path = sanity_path(ck)
    path.write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
