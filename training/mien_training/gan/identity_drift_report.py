"""Which same-identity pairs the identity judge calls different, and whether the identity really moved.

    python -m mien_training.gan.identity_drift_report [--gan-bundle ../assets/models/ict-gan] [--seed 0]
        [--n 100] [--m 10] [--out reports/gan_identity_drift.md] [--threads 2]

Dec-Id (``evaluate_gan``, thesis §5.4.3) counts the (anchor, partner) pairs that share the identity
code -- all other codes resampled from the prior -- and that the identity embedding net judges the
same person. This report re-draws exactly those pairs (same seed, sizes and code sampling as
``evaluation.decoupling_embedding.embedding_decoupling``, so its Dec-Id equals the evaluation's at
that seed) and asks of every pair:

* how far the face moved: rms over the evaluation region of partner - anchor (mm);
* how far the *identity* moved by ground truth: the two faces are read out by the corpus' linear ICT
  model (``evaluation.decoupling_ground_truth``) and the difference of their identity parts (the
  identity weights times the identity modes) is taken as rms over the evaluation region (mm). In mm,
  not in weights: the weights of the low-energy identity modes move a lot for a tiny mesh change;
* the judge's embedding distance and verdict.

Dec-Id is then given per quintile of the face displacement, and the ground-truth identity drift of
the pairs judged same next to those judged different. The corpus gives the floor: pairs of training
faces of one identity under two expressions (their identity drift is the read-out's own error), and
pairs of two different training identities (what a full change of person is). A model whose "different" pairs show no more
ground-truth drift than its "same" pairs loses Dec-Id to the judge, not to identity drift; one whose
"different" pairs drift more, really changes the person with the expression.

Rows: the GAN bundle (ONNX Runtime, as the app runs it), the MAE bundle and the additive linear model.
About 2 minutes at 2 threads with the shipped embedding nets (six rows: the GAN, its three one-factor variants,
the MAE, the linear model).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from ..report_files import TRAINING_ROOT, shown_path, write_markdown_and_json

__all__ = ["DriftConfig", "identity_part_rms_mm", "pair_drift", "drift_summary", "corpus_drift", "render", "main"]

DEFAULT_BUNDLE = TRAINING_ROOT.parent / "assets" / "models" / "ict-gan"
DEFAULT_OUT = TRAINING_ROOT / "reports" / "gan_identity_drift.md"
QUANTILES = 5


@dataclass(frozen=True, kw_only=True)
class DriftConfig:
    n: int = 100          # anchors (evaluate_gan's decoupling_n)
    m: int = 10           # partners per anchor (evaluate_gan's decoupling_m)
    seed: int = 0         # evaluate_gan's --seed
    corpus_pairs: int = 2000


def pair_drift(model, embedder, readout, *, region: int, config: DriftConfig,
               shared: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """Per (anchor, partner) pair of the identity-decoupling test of ``model``: ``same`` (bool),
    ``distance`` (embedding), ``displacement_mm`` (region rms of partner - anchor), ``identity_drift``
    (region rms of the difference of their read-out identity parts, mm); anchor-major, n * m rows.
    ``shared``: the factors partners copy from their anchor (default the model's identity factors; the
    evaluation's ``identity_resample_<f>`` variants share every factor but f). The pairs are
    ``evaluation.decoupling_embedding.decoupling_pairs``, the very pairs of the evaluation's Dec-Id."""
    from ..evaluation.decoupling_embedding import EmbeddingDecouplingConfig, decoupling_pairs

    pairs = decoupling_pairs(model, embedder, shared=model.identity_factors if shared is None else shared,
                             judge="identity", config=EmbeddingDecouplingConfig(n=config.n, m=config.m, seed=config.seed))
    va, vp, dist = pairs.anchors, pairs.partners, pairs.distance
    va_rep = np.repeat(va, config.m, axis=0)
    disp = np.sqrt(((vp[:, :region] - va_rep[:, :region]) ** 2).sum(-1).mean(-1))
    wa, _ = readout(va)
    wp, _ = readout(vp)
    drift = identity_part_rms_mm(readout, np.repeat(wa, config.m, axis=0) - wp)
    return {"same": pairs.same, "distance": dist, "displacement_mm": disp,
            "identity_drift": drift}


def identity_part_rms_mm(readout, w_id: np.ndarray) -> np.ndarray:
    """(B, d_id) identity-weight differences -> (B,) rms per vertex (mm) of the mesh change they make
    through the read-out's identity modes (the first ``d_id`` rows of ``readout.modes``, (d, 3 * region))."""
    x = np.asarray(w_id, np.float64) @ readout.modes[:readout.d_id]
    return np.sqrt((x ** 2).sum(axis=1) / readout.region)


def corpus_drift(corpus, readout, *, config: DriftConfig) -> dict[str, Any]:
    """The read-out's floor: identity drift of pairs of training faces of one identity (two different
    expressions), and the distance between two different training identities, same units."""
    rng = np.random.default_rng(config.seed)
    tr = np.nonzero(corpus.split == "train")[0]
    ids = corpus.identity[tr]
    by_id = {i: tr[ids == i] for i in np.unique(ids)}
    keys = list(by_id)
    a, b, c = [], [], []
    for _ in range(config.corpus_pairs):
        i = keys[rng.integers(len(keys))]
        x, y = rng.choice(by_id[i], size=2, replace=False)
        j = keys[rng.integers(len(keys))]
        while j == i:
            j = keys[rng.integers(len(keys))]
        a.append(x), b.append(y), c.append(rng.choice(by_id[j]))
    w = {k: readout(np.asarray(corpus.vertices[np.asarray(v)]))[0] for k, v in (("a", a), ("b", b), ("c", c))}
    same = identity_part_rms_mm(readout, w["a"] - w["b"])
    other = identity_part_rms_mm(readout, w["a"] - w["c"])
    disp = np.sqrt(((np.asarray(corpus.vertices[np.asarray(a)])[:, :corpus.region]
                     - np.asarray(corpus.vertices[np.asarray(b)])[:, :corpus.region]) ** 2).sum(-1).mean(-1))
    return {"pairs": config.corpus_pairs, "same_identity_drift": _dist(same), "other_identity_distance": _dist(other),
            "same_identity_displacement_mm": _dist(disp)}


def _dist(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x, np.float64)
    if len(x) == 0:
        return {"count": 0}
    return {"count": int(len(x)), "mean": float(x.mean()), "median": float(np.median(x)),
            "p90": float(np.quantile(x, 0.9)), "max": float(x.max())}


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    from scipy.stats import spearmanr

    return float(spearmanr(x, y).statistic)


def drift_summary(p: Mapping[str, np.ndarray], *, quantiles: int = QUANTILES) -> dict[str, Any]:
    """Dec-Id overall and per displacement quantile; ground-truth drift of same vs different verdicts."""
    same, disp, drift, dist = (np.asarray(p[k]) for k in ("same", "displacement_mm", "identity_drift", "distance"))
    edges = np.quantile(disp, np.linspace(0, 1, quantiles + 1))
    bins = np.clip(np.searchsorted(edges, disp, side="right") - 1, 0, quantiles - 1)
    per_bin = []
    for q in range(quantiles):
        k = bins == q
        per_bin.append({"quantile": q + 1, "pairs": int(k.sum()), "displacement_mm_min": float(disp[k].min()),
                        "displacement_mm_max": float(disp[k].max()), "percent_same": float(100 * same[k].mean()),
                        "identity_drift_mean": float(drift[k].mean())})
    return {"pairs": int(len(same)), "percent_same": float(100 * same.mean()), "by_displacement": per_bin,
            "drift_judged_same": _dist(drift[same]), "drift_judged_different": _dist(drift[~same]),
            "displacement_judged_same_mm": _dist(disp[same]), "displacement_judged_different_mm": _dist(disp[~same]),
            "spearman_distance_vs_drift": _spearman(dist, drift),
            "spearman_distance_vs_displacement": _spearman(dist, disp)}


def _f(d: Mapping[str, Any], key: str = "mean", digits: int = 2) -> str:
    return "–" if not d or d.get("count", 0) == 0 else f"{d[key]:.{digits}f}"


def render(d: Mapping[str, Any], *, command: str) -> str:
    c = d["corpus_floor"]
    L = ["# Chapter-5 GAN: identity drift behind the identity-decoupling score", "",
         f"Generated by `{command}` (run from `training/`) in {d['seconds'] / 60:.1f} min on the CPU (finished "
         f"{d['finished_utc']}, {d['threads']} torch thread(s)). All numbers: `{d['json']}`. Corpus `{d['corpus']}`; "
         f"pairs of `evaluate_gan --seed {d['config']['seed']}` ({d['config']['n']} anchors x {d['config']['m']} "
         f"partners sharing the identity code, all other codes resampled); identity judge τ = {d['tau']:.4f} "
         "(the shipped embedding nets).", "",
         "Ground-truth identity drift: the rms per vertex (mm, evaluation region) of the difference between the "
         "identity parts of the two faces, each read out with the corpus' linear ICT model. Floor from the corpus: two "
         "training faces of one identity under "
         f"two expressions drift {_f(c['same_identity_drift'])} mm (median {_f(c['same_identity_drift'], 'median')}, "
         f"90% {_f(c['same_identity_drift'], 'p90')}) at a face displacement of "
         f"{_f(c['same_identity_displacement_mm'])} mm; two different training identities are "
         f"{_f(c['other_identity_distance'])} mm apart ({c['pairs']} pairs each).", "",
         "| model | Dec-Id % | drift mm, judged same (mean / 90%) | drift mm, judged different (mean / 90%) | "
         "displacement judged same / different (mm) | Spearman(judge distance, drift) | "
         "Spearman(judge distance, displacement) |",
         "|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        s = r["summary"]
        L.append(f"| {r['model']} | {s['percent_same']:.1f} | {_f(s['drift_judged_same'])} / "
                 f"{_f(s['drift_judged_same'], 'p90')} | {_f(s['drift_judged_different'])} / "
                 f"{_f(s['drift_judged_different'], 'p90')} "
                 f"({s['drift_judged_different'].get('count', 0)} pairs) | {_f(s['displacement_judged_same_mm'])} / "
                 f"{_f(s['displacement_judged_different_mm'])} | {s['spearman_distance_vs_drift']:.2f} | "
                 f"{s['spearman_distance_vs_displacement']:.2f} |")
    L += ["", "Rows \"only f resampled\" share every code but f with their anchor (evaluate_gan's "
              "identity_resample_f); the other rows resample every code but the identity."]
    L += ["", f"Dec-Id by quintile of the face displacement (partner − anchor, region rms; each quintile "
              f"{d['rows'][0]['summary']['by_displacement'][0]['pairs']} pairs):", "",
          "| model | " + " | ".join(f"Q{q}" for q in range(1, QUANTILES + 1)) + " |", "|---|" + "---|" * QUANTILES]
    for r in d["rows"]:
        L.append(f"| {r['model']} | " + " | ".join(
            f"{b['percent_same']:.1f}% ({b['displacement_mm_min']:.1f}–{b['displacement_mm_max']:.1f} mm, drift "
            f"{b['identity_drift_mean']:.2f} mm)" for b in r["summary"]["by_displacement"]) + " |")
    L += ["", "## Reading", ""] + [f"- {line}" for line in d["reading"]]
    return "\n".join(L) + "\n"


def _reading(rows: Sequence[Mapping[str, Any]], floor: Mapping[str, Any]) -> list[str]:
    """Plain statements computed from the table (no number in them is typed in)."""
    out = []
    for r in rows:
        s = r["summary"]
        q = s["by_displacement"]
        diff, same = s["drift_judged_different"], s["drift_judged_same"]
        line = (f"{r['model']}: Dec-Id {q[0]['percent_same']:.1f}% on the smallest fifth of displacements, "
                f"{q[-1]['percent_same']:.1f}% on the largest.")
        if diff.get("count", 0):
            ratio = diff["mean"] / same["mean"] if same.get("mean") else float("nan")
            line += (f" Pairs judged different drift {diff['mean']:.2f} mm in identity by ground truth vs "
                     f"{same['mean']:.2f} mm for pairs judged same (x{ratio:.2f}); corpus floor "
                     f"{floor['same_identity_drift']['mean']:.2f} mm, another identity "
                     f"{floor['other_identity_distance']['mean']:.2f} mm.")
        else:
            line += " No pair was judged different."
        out.append(line)
    return out


def identity_drift(*, gan, config: DriftConfig, log=print) -> dict[str, Any]:
    """The report's data for the GAN face model ``gan`` (``load_gan_bundle``), the MAE and the linear model."""
    from ..evaluation.data import load_eval_corpus
    from ..evaluation.decoupling_ground_truth import fit_readout
    from ..evaluation.embedding import load_or_train_embeddings
    from ..evaluation.face_models import fit_linear_from_corpus, load_mae_bundle

    t0 = time.time()
    corpus = load_eval_corpus()
    tr = np.nonzero(corpus.split == "train")[0]
    readout = fit_readout(corpus.vertices, tr, identity_weights=corpus.identity_weights[tr],
                          expression_weights=corpus.expression_weights[tr], region=corpus.region)
    emb = load_or_train_embeddings(corpus, log=log)
    models = [gan, load_mae_bundle(name="MAE"), fit_linear_from_corpus(corpus, name="Linear (additive)")]
    rows = []
    for m in models:
        variants = [(m.name, None)]
        if len(m.expression_factors) > 1:     # the GAN: one factor resampled at a time, as evaluate_gan does
            variants += [(f"{m.name}, only {f} resampled", tuple(k for k in m.factor_dims if k != f))
                         for f in (*m.expression_factors, *m.nuisance_factors)]
        for name, shared in variants:
            p = pair_drift(m, emb, readout, region=corpus.region, config=config, shared=shared)
            s = drift_summary(p)
            log(f"{name}: Dec-Id {s['percent_same']:.1f}, drift same {s['drift_judged_same']}, "
                f"different {s['drift_judged_different']}")
            rows.append({"model": name, "summary": s})
    floor = corpus_drift(corpus, readout, config=config)
    return {"corpus": corpus.key, "config": asdict(config), "tau": float(emb.thresholds["identity"]["tau"]),
            "embedding_origin": emb.info.get("identity_origin"), "corpus_floor": floor, "rows": rows,
            "reading": _reading(rows, floor), "threads": torch.get_num_threads(), "seconds": time.time() - t0,
            "finished_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gan-bundle", type=Path, default=DEFAULT_BUNDLE)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n", type=int, default=DriftConfig().n)
    ap.add_argument("--m", type=int, default=DriftConfig().m)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    if not (a.gan_bundle / "decoder.onnx").is_file():
        ap.error(f"{a.gan_bundle}: no decoder.onnx")
    if a.n < 2 or a.m < 1:
        ap.error("--n must be at least 2 and --m at least 1")
    torch.set_num_threads(a.threads)
    from ..evaluation.face_models import load_gan_bundle

    try:        # before the corpus and the judges are loaded: a bad bundle fails at once
        gan = load_gan_bundle(a.gan_bundle, name=f"GAN bundle `{shown_path(a.gan_bundle)}`")
    except Exception as e:   # ONNX Runtime's load errors (InvalidProtobuf, ...) derive from Exception only
        ap.error(f"{a.gan_bundle}: not a readable GAN bundle: {e}")
    d = identity_drift(gan=gan, config=DriftConfig(n=a.n, m=a.m, seed=a.seed))
    parts = ["python -m mien_training.gan.identity_drift_report"]
    if a.gan_bundle != DEFAULT_BUNDLE:
        parts.append(f"--gan-bundle {a.gan_bundle}")
    parts += [f"--seed {a.seed}", f"--n {a.n}", f"--m {a.m}", f"--threads {a.threads}"]
    if a.out != DEFAULT_OUT:
        parts.append(f"--out {a.out}")
    command = " ".join(parts)
    d["json"] = shown_path(a.out.with_suffix(".json"))
    write_markdown_and_json(a.out, markdown=render(d, command=command), data={"command": command, **d})
    print(f"wrote {a.out} and {a.out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
