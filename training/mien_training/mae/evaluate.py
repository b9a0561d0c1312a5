"""Evaluate the multilinear autoencoder against HOSVD, HOOI and an additive linear model.

    python -m mien_training.mae.evaluate --run training/runs/mae

One command, one table (``training/reports/mae.md``), every row measured in this run
(thesis §3.4.3 protocol, adapted; differences are listed in the report):

* generalization: median per-vertex error (mm) over the evaluation region of all samples
  of the held-out test identities, codes by alternating least squares (10 iterations)
  initialised with the encoder (MAE) or the prior mean (baselines);
* specificity: 1000 codes drawn from each model's N(mean, std) prior (per-label medoids of
  the fitted training codes), each decoded face's minimum mean-vertex distance to the
  training samples, averaged (mm);
* expression transfer: the 7 apex expressions of each test identity are fitted jointly
  (one shared identity code, Tikhonov prior eq. 3.11), each identity's expression codes are
  transferred to every other test identity and an external normal-map CNN classifies the
  results (% correct); the classifier's own accuracy on the ground-truth test samples is
  reported too;
* encoder only: decoding the encoder's codes of augmented heightmaps of the test samples.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from .. import TRAINING_ROOT
from ..baselines.fitting import Prior
from ..baselines.hooi import fit_hooi
from ..classifier.expression_classifier import ClassifierConfig, train_classifier
from ..config import HeightmapSpec
from ..evaluation.priors import code_prior
from ..evaluation.specificity import TrainingIndex, prior_specificity
from ..export.onnx_export import round_weights_fp16
from .corpus_adapter import load_mae_data
from .eval_models import LinearEval, MultilinearEval
from .multilinear_decoder import HosvdInit, hosvd_init
from .train import Logger, encode_pool, load_trained

REPORT = TRAINING_ROOT / "reports" / "mae.md"


def linear_model(data, train_idx: np.ndarray, *, d_id: int, d_exp: int, region: int) -> LinearEval:
    """Additive 3DMM: identity PCA of the training identities' neutral faces, expression PCA
    of (sample - same identity's neutral) offsets over all training samples."""
    v = np.asarray(data.vertices[train_idx], np.float64).reshape(len(train_idx), -1)
    ids = data.identity[train_idx]
    neutral_of = {}
    neut = (data.expression[train_idx] == 0) if data.tensor_expression is None else (data.tensor_expression[train_idx] == 0)
    for k in np.nonzero(neut)[0]:
        neutral_of.setdefault(int(ids[k]), v[k])
    keep = np.array([int(i) in neutral_of for i in ids])
    nm = np.stack([neutral_of[i] for i in sorted(neutral_of)])
    mean = nm.mean(0)
    _, _, vt = np.linalg.svd(nm - mean, full_matrices=False)
    s_id = np.linalg.svd(nm - mean, compute_uv=False)
    a_id = vt[:d_id].T * (s_id[:d_id] / np.sqrt(len(nm)))          # unit-variance codes
    off = v[keep] - np.stack([neutral_of[int(i)] for i in ids[keep]])
    # leading principal directions of the (uncentred) expression offsets, randomized SVD
    torch.manual_seed(0)
    _, s, vv = torch.svd_lowrank(torch.as_tensor(off), q=d_exp + 20, niter=6)
    basis = vv[:, :d_exp].numpy()
    s = s[:d_exp].numpy()
    a_exp = basis * (s / np.sqrt(len(off)))
    return LinearEval("Linear (additive)", mean, a_id, a_exp, region_vertices=region)


BASELINE_DIMS = (65, 20)


def additive_starts(model, x_flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ALS start codes of a constant-term model: its additive sub-model's least-squares codes."""
    out_a, out_b = [], []
    for s in range(0, len(x_flat), 1024):
        a, b = model.fitter.additive_start(x_flat[s:s + 1024])
        out_a.append(a.numpy()); out_b.append(b.numpy())
    return np.concatenate(out_a), np.concatenate(out_b)


def fit_training_codes(model, x_flat: np.ndarray, init, *, iters: int = 10, starts=None):
    out_a, out_b = [], []
    for s in range(0, len(x_flat), 1024):
        if starts is not None:
            a, b = model.fit(x_flat[s:s + 1024], w_id0=None, w_exp0=None, iters=iters, starts_exp=starts)
        else:
            a, b = model.fit(x_flat[s:s + 1024], w_id0=init[0][s:s + 1024], w_exp0=init[1][s:s + 1024], iters=iters)
        out_a.append(a); out_b.append(b)
    return np.concatenate(out_a), np.concatenate(out_b)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, default=TRAINING_ROOT / "runs" / "mae")
    p.add_argument("--report", type=Path, default=REPORT)
    p.add_argument("--classifier-steps", type=int, default=400)
    p.add_argument("--hooi-iters", type=int, default=3)
    p.add_argument("--reg", type=float, default=10.0, help="Tikhonov weight (eq. 3.11) for the transfer fits")
    p.add_argument("--rewrite-only", action="store_true",
                   help="re-render the report from its .json (no new measurement; for wording changes only)")
    a = p.parse_args(argv)
    if a.rewrite_only:
        d = json.loads(a.report.with_suffix(".json").read_text())
        if "trained" not in d["meta"]:
            d["meta"]["trained"] = trained_summary(torch.load(a.run / "final.pt", map_location="cpu", weights_only=False))
            a.report.with_suffix(".json").write_text(json.dumps(d, indent=2, default=float))
        write_report(a.report, d["results"], d["meta"])
        return
    torch.set_num_threads(2)
    t_all = time.time()
    log = Logger(a.run / "evaluate.log")
    model, st = load_trained(a.run)
    cfg = st["config"]
    round_weights_fp16(model)                      # evaluate exactly the exported (fp16-weight) model
    data = load_mae_data(small=cfg.get("small", False))
    region = int(data.eval_vertices)
    d_id, d_exp, rank = model.decoder.d_id, model.decoder.d_exp, cfg["rank"]
    # HOSVD / HOOI decompose the 25-expression emotion tensor: at most 25 expression dims;
    # they keep the thesis' Table 3.3 dimensions as the reference baselines
    b_id, b_exp = BASELINE_DIMS
    train_idx = np.nonzero(data.split == "train")[0]
    test_idx = np.nonzero(data.split == "test")[0]
    log(f"eval: source={data.source} train={len(train_idx)} test={len(test_idx)} region={region}")
    x_train = np.asarray(data.vertices[train_idx], np.float32).reshape(len(train_idx), -1)
    x_test = np.asarray(data.vertices[test_idx], np.float32).reshape(len(test_idx), -1)

    # ---- models ----
    dt = model.decoder.numpy_tensors()
    mae = MultilinearEval("MAE (ours)", dt["mean"], dt["basis"], dt["core"], region_vertices=region,
                          constant_terms=model.decoder.constant_terms)
    init = hosvd_init(data.tensor, d_id=b_id, d_exp=b_exp, rank=rank, unit_codes=True)
    hos = MultilinearEval("HOSVD", init.mean, init.basis, init.core, region_vertices=region)
    t0 = time.time()
    # a fixed number of sweeps from the HOSVD (tol 0), codes scaled like the HOSVD's
    ho = HosvdInit.from_tucker(fit_hooi(data.tensor, rank_id=b_id, rank_exp=b_exp, rank_vertex=init.basis.shape[1],
                                        max_iter=a.hooi_iters, tol=0.0), unit_codes=True)
    hoo_exp = ho.exp_factor
    hoo = MultilinearEval("HOOI", ho.mean, ho.basis, ho.core, region_vertices=region)
    log(f"HOOI {time.time() - t0:.0f}s")
    lin = linear_model(data, train_idx, d_id=d_id, d_exp=d_exp, region=region)
    models = [mae, hos, hoo, lin]

    # ---- encoder codes (clean and augmented heightmaps of test samples) ----
    spec = HeightmapSpec.from_manifest(st["heightmap"])
    t0 = time.time()
    test_pool = data.render_pool(test_idx, copies=2, spec=spec, seed=12345)
    log(f"test heightmaps {time.time() - t0:.0f}s")
    enc_clean = [x.numpy().astype(np.float64) for x in encode_pool(model, test_pool, 0)]
    enc_aug = [x.numpy().astype(np.float64) for x in encode_pool(model, test_pool, 1)]

    # ---- training codes and priors ----
    ident_lab = data.identity_label[train_idx]
    exp_lab = data.expression[train_idx]
    priors, train_codes = {}, {}
    # ALS start for the multilinear models: w_exp = the neutral expression's code (the mean
    # code is degenerate for a mean-subtracted multilinear model: x(w_id, 0) = mean for all w_id)
    mae.neutral_exp = np.zeros(d_exp)          # constant terms: w_exp = 0 is the neutral
    hos.neutral_exp = init.exp_factor[0]
    hoo.neutral_exp = hoo_exp[0]
    # multi-start ALS: the neutral + 6 apex-emotion codes of each model as expression starts
    start_labels = np.array([e for e in range(data.tensor.shape[1]) if e == 0 or e % 4 == 0])
    hos.starts = init.exp_factor[start_labels]
    hoo.starts = hoo_exp[start_labels]
    for m in models:
        t0 = time.time()
        if m.kind == "linear":
            c = m.fit(x_train)
        elif m is mae:
            c = fit_training_codes(m, x_train, additive_starts(m, x_train))
        else:
            c = fit_training_codes(m, x_train, None, starts=m.starts)
        if m is mae:
            te = data.tensor_expression[train_idx]
            mae.starts = np.stack([c[1][te == e].mean(0) for e in start_labels])
        train_codes[m.name] = c
        # bundle priors: std with ddof 0, floored at 1e-6
        pi = code_prior(c[0], labels=ident_lab, ddof=0, min_std=1e-6)
        pe = code_prior(c[1], labels=exp_lab, ddof=0, min_std=1e-6)
        neutral_code = c[1][exp_lab == 0].mean(0)
        priors[m.name] = {"identity_mean": pi.mean, "identity_std": pi.std, "expression_mean": pe.mean,
                          "expression_std": pe.std, "expression_neutral": neutral_code}
        log(f"{m.name}: training codes fitted in {time.time() - t0:.0f}s")

    results = {m.name: {} for m in models}
    # ---- generalization ----
    for m in models:
        t0 = time.time()
        pr = priors[m.name]
        if m.kind == "linear":
            c = m.fit(x_test)
        elif m is mae:
            # from the codes of the additive model its core contains: ALS can only improve on that model
            w0 = additive_starts(m, x_test)
            c = m.fit(x_test, w_id0=w0[0], w_exp0=w0[1], iters=20)
            # and from the encoder's codes (the thesis' protocol)
            c2 = m.fit(x_test, w_id0=enc_clean[0], w_exp0=enc_clean[1], iters=20)
            err2 = np.linalg.norm(m.decode_region(*c2) - x_test.reshape(len(test_idx), -1, 3)[:, :region], axis=-1)
            results[m.name]["generalization_encoder_start_median_mm"] = float(np.median(err2))
        else:
            c = m.fit(x_test, w_id0=None, w_exp0=None, iters=20, starts_exp=m.starts)
        pred = m.decode_region(*c)
        err = np.linalg.norm(pred - x_test.reshape(len(test_idx), -1, 3)[:, :region], axis=-1)
        results[m.name]["generalization_median_mm"] = float(np.median(err))
        results[m.name]["generalization_mean_mm"] = float(err.mean())
        log(f"{m.name}: generalization median {np.median(err):.3f} mm ({time.time() - t0:.0f}s)")
    # MAE: also iterative fitting from the mean (thesis Table 3.6 row 2)
    pr = priors[mae.name]
    c = mae.fit(x_test, w_id0=None, w_exp0=None, iters=20, starts_exp=mae.starts)
    err = np.linalg.norm(mae.decode_region(*c) - x_test.reshape(len(test_idx), -1, 3)[:, :region], axis=-1)
    results[mae.name]["generalization_mean_init_median_mm"] = float(np.median(err))

    # ---- encoder only ----
    gt = x_test.reshape(len(test_idx), -1, 3)[:, :region]
    for key, codes in (("encoder_aug", enc_aug), ("encoder_clean", enc_clean)):
        err = np.linalg.norm(mae.decode_region(*codes) - gt, axis=-1)
        results[mae.name][f"{key}_median_mm"] = float(np.median(err))
        results[mae.name][f"{key}_mean_mm"] = float(err.mean())
    log(f"encoder only (augmented): median {results[mae.name]['encoder_aug_median_mm']:.3f} mm")

    # ---- specificity ----
    # nearest training face: candidates by L2 over all region vertices, exact distance for the 8 nearest
    index = TrainingIndex(data.vertices, train_idx, region=region, stride=1)
    for m in models:
        t0 = time.time()
        pr = priors[m.name]
        results[m.name]["specificity_mm"] = prior_specificity(
            m.decode_region, Prior(mean=pr["identity_mean"], std=pr["identity_std"]),
            Prior(mean=pr["expression_mean"], std=pr["expression_std"]), index, candidates=8).mean_mm
        log(f"{m.name}: specificity {results[m.name]['specificity_mm']:.3f} mm ({time.time() - t0:.0f}s)")
    del index

    # ---- expression classifier ----
    emo = data.emotion_class
    inten = data.intensity
    cls_train = np.nonzero((data.split == "train") & (emo >= 0) & ((inten >= 0.74) | (emo == 0)))[0]
    t0 = time.time()
    clf = train_classifier(np.asarray(data.vertices[cls_train]), emo[cls_train], triangles=data.triangles,
                           region_vertices=region, reference=data.template_vertices,
                           cfg=ClassifierConfig(steps=a.classifier_steps), log=log)
    apex = np.nonzero((data.split == "test") & (data.emotion >= 0))[0]
    # one sample per (identity, emotion)
    seen, sel = set(), []
    for i in apex:
        k = (int(data.identity[i]), int(data.emotion[i]))
        if k not in seen:
            seen.add(k); sel.append(i)
    apex = np.asarray(sel)
    pred = clf.predict(np.asarray(data.vertices[apex]))
    clf_acc = float((pred == data.emotion[apex]).mean())
    log(f"classifier: trained on {len(cls_train)} renders in {time.time() - t0:.0f}s; held-out accuracy {clf_acc:.3f}")
    # ---- expression transfer ----
    x_apex = np.asarray(data.vertices[apex], np.float32).reshape(len(apex), -1)
    groups = data.identity[apex]
    for m in models:
        t0 = time.time()
        pr = priors[m.name]
        if m.kind == "linear":
            wi, we = m.fit(x_apex, reg=a.reg, prior=pr, shared_identity=groups)
        elif m is mae:
            w0 = additive_starts(m, x_apex)
            wi, we = m.fit(x_apex, w_id0=w0[0], w_exp0=w0[1], iters=20, reg=a.reg, prior=pr, shared_identity=groups)
        else:
            wi, we = m.fit(x_apex, w_id0=None, w_exp0=None, iters=20, reg=a.reg, prior=pr, shared_identity=groups,
                           starts_exp=m.starts)
        uid = np.unique(groups)
        id_code = {g: wi[np.nonzero(groups == g)[0][0]] for g in uid}
        tw_id, tw_exp, tlab = [], [], []
        for src in uid:
            for k in np.nonzero(groups == src)[0]:
                for tgt in uid:
                    if tgt == src:
                        continue
                    tw_id.append(id_code[tgt]); tw_exp.append(we[k]); tlab.append(int(data.emotion[apex[k]]))
        verts = m.decode_region(np.asarray(tw_id), np.asarray(tw_exp)).astype(np.float32)
        full = np.zeros((len(verts), data.vertices.shape[1], 3), np.float32)
        full[:, :region] = verts
        p_ = clf.predict(full)
        results[m.name]["expression_transfer_pct"] = float(100.0 * (p_ == np.asarray(tlab)).mean())
        results[m.name]["expression_transfer_n"] = int(len(tlab))
        log(f"{m.name}: expression transfer {results[m.name]['expression_transfer_pct']:.1f}% ({time.time() - t0:.0f}s)")

    meta = {"source": data.source, "n_train": int(len(train_idx)), "n_test": int(len(test_idx)),
            "n_test_identities": int(len(np.unique(data.identity[test_idx]))), "region_vertices": region,
            "classifier_heldout_accuracy": clf_acc, "classifier_train_renders": int(len(cls_train)),
            "classifier_test_renders": int(len(apex)), "reg": a.reg, "hooi_iters": a.hooi_iters,
            "dims": [d_id, d_exp], "baseline_dims": list(BASELINE_DIMS), "rank": rank, "seconds": round(time.time() - t_all),
            "train_config": cfg, "history_tail": st.get("history", [])[-6:], "trained": trained_summary(st)}
    write_report(a.report, results, meta)
    (a.report.with_suffix(".json")).write_text(json.dumps({"results": results, "meta": meta}, indent=2, default=float))
    # priors of the MAE for the bundle
    np.savez(a.run / "mae_priors.npz", **{k: v for k, v in priors[mae.name].items()})
    log(f"report written to {a.report} ({time.time() - t_all:.0f}s)")


def trained_summary(st: dict) -> dict:
    """Steps actually trained per stage (history), including a warm-start run's pretraining."""
    out = {"pretrain_steps": 0, "finetune_steps": 0, "pretrain_s": 0.0, "finetune_s": 0.0, "warm_start_pretrain_steps": 0}
    t_last = 0.0
    for h in st.get("history", []):
        if h.get("stage") in ("pretrain", "finetune"):
            out[f"{h['stage']}_steps"] = max(out[f"{h['stage']}_steps"], int(h["step"]))
            t_last = max(t_last, float(h.get("t", 0.0)))
    out["train_minutes"] = t_last / 60.0
    cfg = st["config"]
    out["pretrain_s"] = cfg.get("pretrain_seconds")
    out["finetune_s"] = cfg.get("finetune_seconds")
    init = cfg.get("init_state")
    if init:
        try:
            prev = torch.load(Path(init).parent / "final.pt", map_location="cpu", weights_only=False)
            out["warm_start_pretrain_steps"] = trained_summary(prev)["pretrain_steps"] + \
                trained_summary(prev)["warm_start_pretrain_steps"]
        except Exception:
            pass
    return out


def observations(results: dict) -> list[str]:
    """Plain comparisons of the measured numbers (no new measurement)."""
    out = []
    mae, hos, lin = results.get("MAE (ours)"), results.get("HOSVD"), results.get("Linear (additive)")
    if not (mae and hos and lin):
        return out
    def cmp(key, unit, lower_better=True):
        d = mae[key] - hos[key]
        better = d < 0 if lower_better else d > 0
        return f"{'better' if better else 'worse'} than HOSVD by {abs(d):.3f}{unit}"
    out.append(f"- MAE vs HOSVD of the emotion tensor: generalization {cmp('generalization_median_mm', ' mm')},"
               f" specificity {cmp('specificity_mm', ' mm')}, expression transfer"
               f" {cmp('expression_transfer_pct', ' points', lower_better=False)}.")
    best = min(results, key=lambda k: results[k]["generalization_median_mm"])
    out.append(f"- Best generalization: {best}. The corpus' expressions are ICT blendshapes made identity-dependent by"
               " deformation transfer; the MAE's decoder is the closed form over the complete identity x ARKit-unit tensor"
               " with constant terms (`mae.unit_tensor`), so it contains the additive model and adds the identity x unit"
               " interactions.")
    out.append("- The encoder alone is a coarse regressor (the thesis reports 3.17 mm encoder-only vs 1.01 mm with"
               " iterative fitting on real scans); fitting is what the generalization column measures.")
    return out


def write_report(path: Path, results: dict, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tc = meta["train_config"]
    tr = meta.get("trained", {})
    lines = [
        "# Multilinear autoencoder: evaluation",
        "",
        f"Generated by `python -m mien_training.mae.evaluate` in one run ({meta['seconds']} s on the CPU); every row",
        "below was measured in that run. Corpus: "
        f"{meta['source']}; {meta['n_train']} training samples, {meta['n_test']} test samples of "
        f"{meta['n_test_identities']} held-out test identities; evaluation region: vertices 0..{meta['region_vertices'] - 1}"
        " (narrow face). The MAE and the additive model have identity/expression dimensions "
        f"{meta['dims'][0]}/{meta['dims'][1]} (the ICT identity space; the 53 ARKit units), HOSVD/HOOI"
        f" {meta.get('baseline_dims', [65, 20])[0]}/{meta.get('baseline_dims', [65, 20])[1]} (thesis Table 3.3; their"
        f" expression mode is the 25-expression emotion tensor); the multilinear ones a vertex-mode rank of {meta['rank']}.",
        "",
        "| model | generalization, median (mm) | specificity (mm) | expression transfer (% correct) | encoder only, augmented (median / mean mm) |",
        "|---|---|---|---|---|",
    ]
    for name, r in results.items():
        enc = (f"{r['encoder_aug_median_mm']:.2f} / {r['encoder_aug_mean_mm']:.2f}" if "encoder_aug_median_mm" in r else "—")
        lines.append(f"| {name} | {r['generalization_median_mm']:.3f} | {r['specificity_mm']:.2f} | "
                     f"{r['expression_transfer_pct']:.1f} | {enc} |")
    mae = results.get("MAE (ours)", {})
    lines += [
        "",
        f"External expression classifier (normal-map CNN, 7 classes): accuracy on the ground-truth apex samples of the "
        f"test identities {100 * meta['classifier_heldout_accuracy']:.1f}% ({meta['classifier_test_renders']} renders; "
        f"trained on {meta['classifier_train_renders']} renders of training identities). Expression transfer: "
        f"{mae.get('expression_transfer_n', 0)} transferred faces per model.",
        "",
        "MAE details: generalization with iterative fitting started like the baselines (multi-start) instead of by the encoder: "
        f"{mae.get('generalization_mean_init_median_mm', float('nan')):.3f} mm; started from the encoder's codes (the thesis'"
        f" protocol): {mae.get('generalization_encoder_start_median_mm', float('nan')):.3f} mm; encoder only on clean heightmaps: "
        f"{mae.get('encoder_clean_median_mm', float('nan')):.2f} mm median / {mae.get('encoder_clean_mean_mm', float('nan')):.2f} mm mean.",
        "",
        "## Reading the table",
        "",
        *observations(results),
        "",
        "## Protocol and differences from the thesis (§3.4.3)",
        "",
        "- Data: a synthetic corpus built from the ICT Face Model (not BU-3DFE/Bosphorus scans); registrations are exact, so no border"
        " vertices are excluded beyond restricting errors to the narrow-face evaluation region.",
        "- Generalization: median per-vertex Euclidean error over all samples of the test identities after 20 alternating least-squares"
        " iterations (fix one factor, solve the other, Vlasic et al. 2005), unregularised; the MAE started from the least-squares"
        " codes of the additive model its core contains (so its fit is never worse than that model's; the encoder start is"
        " reported above). Baselines (and the MAE 'without encoder' variant) start from each of the 7 codes of the neutral and the six"
        " apex emotions (3 probe iterations, best kept): the thesis' 'average weights' start is degenerate for a mean-subtracted"
        " multilinear model (a zero-mean expression code decodes every identity to the mean face) and bilinear ALS from a single"
        " poor start stalls for many iterations. The additive linear model is fitted by one joint least-squares solve.",
        "- Specificity: 1000 codes from N(mean, std) per factor, mean/std over per-label medoids of each model's fitted training codes"
        " (identity labels; expression labels, unlabelled samples excluded); distance = mean vertex distance over the evaluation region"
        " to the closest training sample (exact distance on the 8 nearest candidates by squared L2).",
        f"- Expression transfer: apex samples (neutral + 6 emotions at full intensity) of each test identity fitted jointly with one shared"
        f" identity code and the Tikhonov prior of eq. 3.11 (weight {meta['reg']}); each identity's 7 expression codes are transferred"
        " to every other test identity. The classifier is our own small CNN on 64x64 normal maps of the narrow face, trained on"
        " intensity >= 0.75 emotion samples and neutrals of training identities (thesis: trained on BU-3DFE + Bosphorus renders).",
        f"- HOOI: {meta['hooi_iters']} iterations from the HOSVD initialisation, same ranks. HOSVD/HOOI are computed on the complete tensor of the"
        " training identities only; the MAE additionally trains on the incomplete, partly unlabelled samples.",
        "- Encoder only: codes of the encoder for augmented heightmaps (rotation, scale, noise, holes, clutter) of the test samples,"
        " decoded without any fitting.",
        f"- Training budget (CPU, 2 cores shared with other jobs): pretrain {tr.get('pretrain_steps', '?') + tr.get('warm_start_pretrain_steps', 0)}"
        f" steps, finetune {tr.get('finetune_steps', '?')} steps of batch {tc['batch_size']} (about"
        f" {(tr.get('pretrain_steps', 0) + tr.get('warm_start_pretrain_steps', 0)) * tc['batch_size'] / 7000:.1f} +"
        f" {tr.get('finetune_steps', 0) * tc['batch_size'] / 7000:.1f} epochs of the 7000 training samples; thesis: 100 + 200 epochs"
        f" on a GPU); optimizer {tc['optimizer']} (lr {tc['lr_pretrain']} / {tc['lr_finetune']}, decoder x{tc['lr_decoder_scale']});"
        f" encoder width {tc['width']}, input average-pooled x{tc['input_pool']}.",
        "- Optimizer: Adam (cosine schedule over a wall-clock budget per stage) instead of the thesis' AdaDelta; with a few"
        " hundred steps we did not have the budget to compare the two. Stage 1 adds a standardised-code MSE"
        f" (weight {tc['code_weight']}) towards every training sample's exact codes (its identity's code, its ARKit"
        " weights) to the generative loss. The decoder is the closed form and stays fixed in both stages"
        f" (finetune_decoder = {tc.get('finetune_decoder', True)}).",
        f"- Encoder inputs: a fixed pool of {tc['pool_copies']} heightmaps per training sample (clean + augmented with"
        " `mien_training.augment` defaults), rendered once and cached, instead of per-epoch augmentation.",
        "- Latent loss: eq. 3.7 over the whole training set through a bank of the latest code of every training sample"
        " (gradient 4 (w_i - mean of its label group), eq. 3.9); identity labels and all expression labels of the corpus"
        " (25 tensor expressions, ARKit units, visemes; mixtures unlabelled).",
    ]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
