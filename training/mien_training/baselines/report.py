"""Fit HOSVD / HOOI / linear baselines on a corpus' complete tensor and evaluate them.

    python -m mien_training.baselines.report [--small] [--out results.json]

Figures (all mm, evaluation region = narrow face, vertices 0..6705):
* vertex-rank sweep of HOSVD at (d_id, d_exp): RMS per-vertex reconstruction error of the
  training tensor for several vertex ranks (justifies r_v = 256);
* for each model at the configured ranks: training reconstruction (median per-vertex),
  generalisation on the held-out test identities (all their samples: tensor, ARKit units,
  visemes, mixtures; iterative fit, with and without the eq. 3.11 prior), specificity
  (1000 samples, priors from training codes with the per-label medoid correction), and
  the ground-truth expression-transfer error on the test identities' 25 tensor expressions.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ..config import BaselineConfig, CorpusConfig
from ..evaluation.generalization import generalization
from ..evaluation.priors import code_prior
from ..evaluation.specificity import TrainingIndex, prior_specificity
from ..evaluation.transfer import ground_truth_transfer_error
from .hooi import fit_hooi
from .hosvd import centred_tensor, fit_hosvd
from .linear import fit_linear_from_tensor

__all__ = ["vertex_rank_sweep", "run_baselines"]


def vertex_rank_sweep(tensor: np.ndarray, *, rank_id: int, rank_exp: int, ranks: tuple[int, ...]) -> list[dict]:
    """HOSVD training error for several vertex ranks (one decomposition, truncated core)."""
    i, e, n = tensor.shape[:3]
    r_max = min(max(ranks), i * e, 3 * n)
    res = fit_hosvd(tensor, rank_id=rank_id, rank_exp=rank_exp, rank_vertex=r_max)
    x, _ = centred_tensor(tensor)
    total = float((x * x).sum())
    del x
    c2 = (res.model.core ** 2).sum(axis=(1, 2))            # energy per vertex component
    out = []
    for r in ranks:
        r = min(r, r_max)
        fit = float(c2[:r].sum())
        out.append({"rank_vertex": int(r), "relative_error": float(np.sqrt(max(total - fit, 0) / total)),
                    "rms_vertex_error_mm": float(np.sqrt(max(total - fit, 0) / (i * e * n)))})
    return out


def _train_codes_priors(kind: str, res, tensor_shape) -> tuple:
    """Priors with the medoid-per-label correction (identity label = tensor row, expression
    label = tensor column)."""
    i, e = tensor_shape[:2]
    if kind == "linear":
        w_exp = res.w_exp_train                               # (I * (E-1), d) in (identity, expression) order
        labels = np.tile(np.arange(1, e), i)
        pid = code_prior(res.w_id_train, labels=np.arange(i))
        w_all = np.concatenate([w_exp, np.zeros((1, w_exp.shape[1]))])   # neutral = 0 code
        pexp = code_prior(w_all, labels=np.r_[labels, 0])
        return pid, pexp
    return (code_prior(res.w_id_train, labels=np.arange(i)), code_prior(res.w_exp_train, labels=np.arange(e)))


def run_baselines(corpus, *, config: BaselineConfig = BaselineConfig(), sweep: tuple[int, ...] = (32, 64, 128, 256, 512, 1024, 1300),
                  n_specificity: int = 1000, reg_weight: float = 1e-3) -> dict:
    ev = corpus.eval_vertex_count
    tensor = np.asarray(corpus.tensor)
    i, e = tensor.shape[:2]
    r_id = min(config.rank_identity, i - 1 if i > 1 else 1)
    r_exp = min(config.rank_expression, e)
    r_v = min(config.rank_vertex, i * e)
    out: dict = {"ranks": {"identity": r_id, "expression": r_exp, "vertex": r_v}, "reg_weight": reg_weight,
                 "tensor_shape": list(tensor.shape)}
    t0 = time.perf_counter()
    out["vertex_rank_sweep"] = vertex_rank_sweep(tensor, rank_id=r_id, rank_exp=r_exp,
                                                 ranks=tuple(r for r in sweep if r <= i * e) or (i * e,))
    out["vertex_rank_sweep_s"] = time.perf_counter() - t0
    test = corpus.indices(split="test")
    test_t = corpus.indices(split="test", kind="tensor")
    xt = np.asarray(corpus.vertices[test])
    train_faces = tensor.reshape(-1, *tensor.shape[2:])
    models = {}
    t0 = time.perf_counter()
    models["hosvd"] = fit_hosvd(tensor, rank_id=r_id, rank_exp=r_exp, rank_vertex=r_v)
    out["hosvd_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    models["hooi"] = fit_hooi(tensor, rank_id=r_id, rank_exp=r_exp, rank_vertex=r_v, max_iter=config.hooi_max_iter,
                              tol=config.hooi_tol, init=models["hosvd"])
    out["hooi_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    models["linear"] = fit_linear_from_tensor(tensor, rank_id=r_id, rank_exp=r_exp)
    out["linear_s"] = time.perf_counter() - t0
    out["models"] = {}
    # nearest training face: candidates by L2 on every 8th region vertex, exact distance for the 20 nearest
    index = TrainingIndex(train_faces, np.arange(len(train_faces)), region=ev, stride=8)
    for name, res in models.items():
        m = res.model
        t0 = time.perf_counter()
        rec: dict = {}
        if name == "linear":
            wi = np.repeat(res.w_id_train, e, axis=0)
            we = np.concatenate([np.zeros((i, 1, r_exp)), res.w_exp_train.reshape(i, e - 1, r_exp)], axis=1).reshape(-1, r_exp)
        else:
            wi = np.repeat(res.w_id_train, e, axis=0)
            we = np.tile(res.w_exp_train, (i, 1))
        errs = []
        for s in range(0, len(wi), 500):
            d = m.decode(wi[s: s + 500], we[s: s + 500], vertex_count=ev)
            errs.append(np.linalg.norm(d - train_faces[s: s + 500, :ev], axis=2))
        errs = np.concatenate(errs)
        rec["train_median_mm"] = float(np.median(errs))
        rec["train_mean_mm"] = float(errs.mean())
        if hasattr(res, "relative_error"):
            rec["train_relative_error_full_region"] = res.relative_error
            rec["iterations"] = res.iterations
        pid, pexp = _train_codes_priors(name, res, tensor.shape)
        m = type(m)(**{**{k: getattr(m, k) for k in m.__dataclass_fields__ if not k.startswith("_")},
                       "prior_id": pid, "prior_exp": pexp})
        for lam in (0.0, reg_weight):
            g = generalization(m, vertices=xt, eval_vertex_count=ev, reg_weight=lam, n_iter=30)
            rec[f"generalization_median_mm_reg{lam:g}"] = g.median_mm
            rec[f"generalization_mean_mm_reg{lam:g}"] = g.mean_mm
        per_kind = {}          # g: the fit with the prior
        for kd in ("tensor", "arkit", "viseme", "mixture"):
            sel = corpus.kind[test] == kd
            if sel.any():
                per_kind[kd] = float(np.median(g.per_sample_median_mm[sel]))
        rec["generalization_per_kind_median_of_sample_medians_mm"] = per_kind
        sp = prior_specificity(lambda a, b: m.decode(a, b, vertex_count=ev), m.prior_id, m.prior_exp, index,
                               n=n_specificity, seed=0, candidates=20)
        rec["specificity_mm"] = sp.mean_mm
        tr = ground_truth_transfer_error(m, vertices=np.asarray(corpus.vertices[test_t]), identity=corpus.identity_id[test_t],
                                         expression=corpus.expression_label[test_t], eval_vertex_count=ev,
                                         reg_weight=reg_weight, n_iter=30)
        rec["transfer_gt_median_mm"] = tr.median_mm
        rec["transfer_gt_self_median_mm"] = tr.self_median_mm
        rec["transfer_pairs"] = tr.pairs
        rec["eval_s"] = time.perf_counter() - t0
        out["models"][name] = rec
    out["test_samples"] = int(len(test))
    out["test_tensor_samples"] = int(len(test_t))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--small", action="store_true")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    ap.add_argument("--specificity-samples", type=int, default=1000)
    a = ap.parse_args(argv)
    from ..corpus import build_corpus

    corpus = build_corpus(config=CorpusConfig.small() if a.small else CorpusConfig(), progress=True)
    t0 = time.perf_counter()
    res = run_baselines(corpus, n_specificity=a.specificity_samples)
    res["total_s"] = time.perf_counter() - t0
    res["corpus"] = str(corpus.cache_path)
    s = json.dumps(res, indent=1)
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(s + "\n")
    print(s)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
