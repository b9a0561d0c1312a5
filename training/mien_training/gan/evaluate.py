"""Evaluate the chapter-5 GAN, its ablations, the MAE and the additive linear model.

    cd training && python -m mien_training.gan.evaluate

One command, one table (``training/reports/gan.md``, all numbers in ``gan.json``), every
row measured in this run (thesis §5.4.3-5.4.5, Tables 5.1 and 5.2; protocol differences in
the report):

* decoupling by embeddings (``evaluation.decoupling_embedding``): % of pairs sharing the
  identity (resp. expression) code judged "same" by triplet-loss embedding nets
  (``evaluation.embedding``, trained once on the corpus and cached);
* decoupling by ground truth (``evaluation.decoupling_ground_truth``): spread of the ICT
  weights read out of faces that share a code, next to the corpus' own spread;
* diversity (``evaluation.diversity``), global / same identity / same expression, next to the
  training data's;
* specificity (``evaluation.specificity``);
* sparse-landmark reconstruction RMSE for lambda in {0, 0.01, 10} (``evaluation.landmark_fit``);
* off-manifold content and vertex noise of the prior samples (``evaluation.off_manifold``, ours).

Models: the GAN runs ``training/runs/gan/{full,no_feature_loss,no_laplacian,
no_expression_classifier}`` that exist (missing ones are listed as missing), the optional runs
``full_long`` (the full model trained longer), ``area_lap`` (the full model with the
area-weighted Laplacian), ``pair_id`` (``area_lap`` plus the same-identity pair critic of
``gan/pair_critic.py``, ours) and ``pair_id_exp`` (``pair_id`` plus the same-expression pair critic,
ours) when present, the MAE bundle ``assets/models/ict-mae`` and the additive
linear model fitted on the corpus.

``--bundle NAME=PATH`` (repeatable) adds a GAN row read from a bundle's ``decoder.onnx``
(``bundles.gan.load_bundle_generator``): the shipped model when its training run is not at
hand, or a bundle made from it (``export.output_subspace_bundle``). The goals are checked on the first such
row when there is one.
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from ..bundles.gan import load_bundle_generator
from ..evaluation.data import load_eval_corpus
from ..evaluation.decoupling_embedding import EmbeddingDecouplingConfig, embedding_chance, embedding_decoupling
from ..evaluation.decoupling_ground_truth import (GroundTruthConfig, data_ground_truth_decoupling, fit_readout,
                                                 model_ground_truth_decoupling)
from ..evaluation.diversity import DiversityConfig, data_diversity, model_diversity
from ..evaluation.embedding import DEFAULT_CACHE, EmbeddingSetup, load_or_train_embeddings
from ..evaluation.face_models import GanFaceModel, fit_linear_from_corpus, load_mae_bundle
from ..evaluation.goals import diversity_ratio_met, expression_margin_met, identity_decoupling_met, specificity_met
from ..evaluation.landmark_fit import LandmarkFitConfig, landmark_reconstruction
from ..evaluation.off_manifold import OffManifoldConfig, model_off_manifold, off_manifold_stats, ring_mean_operator
from ..evaluation.specificity import SpecificityConfig, TrainingIndex, specificity
from ..report_files import shown_path
from .config import settings_beyond_defaults

TRAINING_ROOT = Path(__file__).resolve().parents[2]
REPORT = TRAINING_ROOT / "reports" / "gan.md"
GAN_ROOT = TRAINING_ROOT / "runs" / "gan"
LONGER = "GAN (full, longer training)"
AREA = "GAN (full, area-weighted Laplacian)"
PAIR = "GAN (area Laplacian + identity pair critic)"
PAIR_EXP = "GAN (area Laplacian + identity and expression pair critics)"
GAN_RUNS = (("full", "GAN (full)"), ("no_feature_loss", "GAN w/o feature loss"),
            ("no_laplacian", "GAN w/o mesh regularization"),
            ("no_expression_classifier", "GAN w/o expr. classification"),
            ("full_long", LONGER), ("area_lap", AREA), ("pair_id", PAIR),
            ("pair_id_exp", PAIR_EXP))
OPTIONAL_RUNS = ("full_long", "area_lap", "pair_id", "pair_id_exp")   # evaluated when present, not listed as missing otherwise
# the goals are checked on the first of these rows that was evaluated (the model a bundle ships);
# the other full-model rows are summarised next to it. PAIR_EXP comes after PAIR: the two-critic run
# is an experiment that has not been shown to do better (README), the shipped ict-gan is pair_id.
GOAL_ORDER = (PAIR, PAIR_EXP, AREA, LONGER, "GAN (full)")
REGS = (0.0, 0.01, 10.0)

# Thesis Tables 5.1 and 5.2 (Fernandez Abrevaya 2020, §5.4.4-5.4.5), for comparison only:
# real scans (BU-3DFE, Bosphorus, BP4D, BU-4DFE), 22129-vertex template, 224^2 ResNet-18.
THESIS_TABLE_5_1 = {   # Dec-Id, Dec-Exp (%), Div, Div-Id, Div-Exp, Sp. (mm)
    "Training data": (None, None, 4.89, 3.30, 5.04, None),
    "w/o mesh regularization": (99.6, 99.1, 1.41, 0.65, 1.25, 3.61),
    "w/o expr. classification": (100.0, 42.8, 4.81, 0.11, 4.87, 2.01),
    "w/o id. classification": (7.8, 98.9, 5.28, 4.87, 2.05, 2.22),
    "w/o feature loss": (96.0, 80.3, 4.47, 1.75, 4.01, 2.00),
    "3DMM": (99.6, 65.6, 3.53, 1.95, 2.89, 2.30),
    "MAE": (99.5, 53.3, 3.89, 0.92, 3.76, 2.00),
    "CoMA": (97.5, 65.5, 3.38, 1.71, 2.90, 2.47),
    "Ours": (98.6, 89.7, 4.74, 1.94, 4.22, 2.01),
}
THESIS_TABLE_5_2 = {"3DMM": (6.62, 4.64, 2.46), "MAE": (4.46, 4.06, 2.78), "CoMA": (3.05, 3.02, 2.83),
                    "Ours": (2.62, 2.55, 2.42)}   # RMSE mm at lambda = 0, 0.01, 10
THESIS_ROW_OF = {"GAN (full)": "Ours", "GAN w/o feature loss": "w/o feature loss",
                 "GAN w/o mesh regularization": "w/o mesh regularization",
                 "GAN w/o expr. classification": "w/o expr. classification", "MAE": "MAE",
                 "Linear (additive)": "3DMM"}


@dataclass(frozen=True, kw_only=True)
class EvalSizes:
    decoupling_n: int = 100
    decoupling_m: int = 10
    diversity_pairs: int = 2000
    specificity_n: int = 1000
    gt_identities: int = 40
    gt_expressions: int = 25
    landmark_faces: int | None = None     # None: all apex-emotion + viseme samples of the test identities
    landmark_steps: int = 300
    seed: int = 0

    @classmethod
    def quick(cls) -> "EvalSizes":
        return cls(decoupling_n=10, decoupling_m=4, diversity_pairs=200, specificity_n=50, gt_identities=8,
                   gt_expressions=6, landmark_faces=12, landmark_steps=60)


def _log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def parse_bundle_row(text: str) -> tuple[str, Path]:
    """``NAME=PATH`` of ``--bundle`` -> (row name, bundle folder); raises ``ValueError``."""
    name, sep, path = text.partition("=")
    if not sep or not name.strip() or not path.strip():
        raise ValueError(f"expected NAME=PATH, got {text!r}")
    p = Path(path.strip())
    if not (p / "manifest.json").is_file():
        raise ValueError(f"{p} is not a bundle folder (no manifest.json)")
    return name.strip(), p


class BundleRowError(ValueError):
    """A ``--bundle`` that cannot be evaluated (not a readable GAN bundle of the two-layer generator)."""


def load_bundle_rows(bundles: list[tuple[str, Path]], *, log=_log) -> tuple[list, dict]:
    """GAN rows read from bundles: (models, gan_info entries); :class:`BundleRowError` for a bad bundle."""
    import hashlib

    models, info = [], {}
    for name, path in bundles:
        try:
            bg = load_bundle_generator(path)
        except (ValueError, OSError) as e:
            raise BundleRowError(f"--bundle {name}={path}: {e}") from e
        models.append(GanFaceModel(name=name, generator=bg.generator))
        dec = path / bg.manifest["graphs"]["decoder"]["file"]
        info[name] = {"run": shown_path(path), "bundle": shown_path(path), "checkpoint": shown_path(dec),
                      "decoder_sha256": hashlib.sha256(dec.read_bytes()).hexdigest(), "step": None, "settings": {},
                      "ablation": None, "corpus_cache_key": None, "corpus_matches": True,
                      "checkpoint_mtime_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(dec.stat().st_mtime))}
        log(f"loaded {name} from bundle {path}")
    return models, info


def load_models(*, gan_root: Path, corpus, bundles: list[tuple[str, Path]] = (), log=_log) -> tuple[list, list, dict]:
    models, gan_info = load_bundle_rows(list(bundles), log=log)
    missing = []
    for sub, name in GAN_RUNS:
        run = gan_root / sub
        if not (run / "checkpoint.pt").is_file():
            if sub not in OPTIONAL_RUNS:
                missing.append({"name": name, "run": shown_path(run), "why": "no checkpoint.pt"})
            continue
        try:
            m = GanFaceModel.from_run(run, name=name)
        except Exception as e:  # noqa: BLE001 - a broken run is reported, not fatal
            missing.append({"name": name, "run": shown_path(run), "why": f"load failed: {type(e).__name__}: {e}"})
            continue
        meta = m.meta
        gan_info[name] = {"run": shown_path(run), "checkpoint": shown_path(run / "checkpoint.pt"),
                          "settings": settings_beyond_defaults(meta.config),
                          "step": int(meta.step), "ablation": meta.ablation, "corpus_cache_key": meta.corpus_cache_key,
                          "corpus_matches": meta.corpus_cache_key == corpus.key,
                          "checkpoint_mtime_utc": time.strftime("%Y-%m-%d %H:%M:%S",
                                                                time.gmtime((run / "checkpoint.pt").stat().st_mtime))}
        log(f"loaded {name}: step {meta.step}, ablation {meta.ablation}, corpus {meta.corpus_cache_key}")
        models.append(m)
    models.append(load_mae_bundle(name="MAE"))
    t0 = time.time()
    models.append(fit_linear_from_corpus(corpus, name="Linear (additive)"))
    log(f"linear model fitted in {time.time() - t0:.0f}s")
    return models, missing, gan_info


def model_decoupling(m, emb, *, config: EmbeddingDecouplingConfig) -> dict:
    """Decoupling of model ``m`` by the embedding judges ``emb``: identity / expression, and for a
    model with several expression factors (the GAN) each expression factor alone and the identity
    judge with one factor resampled at a time; the judges' chance level on unrelated pairs."""
    d = {"identity": embedding_decoupling(m, emb, shared=m.identity_factors, judge="identity", config=config),
         "expression": embedding_decoupling(m, emb, shared=m.expression_factors, judge="expression", config=config)}
    if len(m.expression_factors) > 1:      # the GAN: which factor breaks the decoupling
        for f in m.expression_factors:
            d[f"{f}_only"] = embedding_decoupling(m, emb, shared=(f,), judge="expression", config=config)
        for f in (*m.expression_factors, *m.nuisance_factors):   # identity judge, only factor f resampled
            keep = tuple(k for k in m.factor_dims if k != f)
            d[f"identity_resample_{f}"] = embedding_decoupling(m, emb, shared=keep, judge="identity", config=config)
    d["chance"] = embedding_chance(m, emb, config=config)
    return d


def landmark_targets(corpus, *, limit: int | None, seed: int) -> np.ndarray:
    """Strong expressions of the held-out test identities: apex emotions (intensity 4) and visemes."""
    te = corpus.split == "test"
    apex = te & (corpus.emotion > 0) & (corpus.intensity == 4)
    vis = te & (corpus.kind == "viseme")
    idx = np.nonzero(apex | vis)[0]
    if limit is not None and limit < len(idx):
        idx = np.sort(np.random.default_rng(seed).choice(idx, size=limit, replace=False))
    return idx


def evaluate(*, gan_root: Path, sizes: EvalSizes, embedding_setup: EmbeddingSetup, embedding_cache: Path,
             bundles: list[tuple[str, Path]] = (), log=_log) -> dict:
    t_all = time.time()
    timings: dict[str, float] = {}
    corpus = load_eval_corpus()
    region = corpus.region
    tr = np.nonzero(corpus.split == "train")[0]
    log(f"corpus {corpus.key}: {len(corpus.identity)} samples, train {len(tr)}, region {region}")

    # the models first: a bad --bundle fails before the embedding nets are loaded or trained
    models, missing, gan_info = load_models(gan_root=gan_root, corpus=corpus, bundles=bundles, log=log)

    t0 = time.time()
    emb = load_or_train_embeddings(corpus, setup=embedding_setup, cache=embedding_cache, log=log)
    timings["embeddings_s"] = time.time() - t0
    log(f"embeddings: {json.dumps(emb.thresholds)}")

    # ---- training data --------------------------------------------------------------
    t0 = time.time()
    div_cfg = DiversityConfig(pairs=sizes.diversity_pairs, seed=sizes.seed)
    # training split only, as in the thesis ("the training set"), pairs chosen by the labels
    data = {"diversity": data_diversity(_Subset(corpus.vertices, tr), identity=corpus.identity[tr],
                                        label=corpus.label[tr], region=region, config=div_cfg)}
    timings["data_diversity_s"] = time.time() - t0
    t0 = time.time()
    readout = fit_readout(corpus.vertices, tr, identity_weights=corpus.identity_weights[tr],
                          expression_weights=corpus.expression_weights[tr], region=region)
    te = np.nonzero(corpus.split == "test")[0]
    wi, we = readout(np.asarray(corpus.vertices[te]))
    data["readout_test_rmse"] = {
        "identity_weights": float(np.sqrt(((wi - corpus.identity_weights[te]) ** 2).mean())),
        "expression_weights": float(np.sqrt(((we - corpus.expression_weights[te]) ** 2).mean())),
        "identity_weights_std": float(corpus.identity_weights[te].std()),
        "expression_weights_std": float(corpus.expression_weights[te].std()), "samples": int(len(te))}
    data["ground_truth"] = data_ground_truth_decoupling(corpus.vertices, tensor_shape=corpus.tensor_shape, readout=readout)
    timings["readout_s"] = time.time() - t0
    t0 = time.time()
    index = TrainingIndex(corpus.vertices, tr, region=region, stride=SpecificityConfig().stride)
    timings["training_index_s"] = time.time() - t0
    om_cfg = OffManifoldConfig(seed=sizes.seed)
    ring = ring_mean_operator(corpus.triangles, region)
    te_pick = np.sort(np.random.default_rng(sizes.seed).choice(te, size=min(om_cfg.n, len(te)), replace=False))
    data["off_manifold"] = off_manifold_stats(np.asarray(corpus.vertices[te_pick]), readout=readout, ring_mean=ring)
    lm_idx = landmark_targets(corpus, limit=sizes.landmark_faces, seed=sizes.seed)
    lm_faces = np.asarray(corpus.vertices[lm_idx])
    log(f"data: diversity {data['diversity']}, GT floor {data['ground_truth']}, readout {data['readout_test_rmse']}")

    # ---- models -----------------------------------------------------------------------
    dec_cfg = EmbeddingDecouplingConfig(n=sizes.decoupling_n, m=sizes.decoupling_m, seed=sizes.seed)
    gt_cfg = GroundTruthConfig(n_identity=sizes.gt_identities, n_expression=sizes.gt_expressions, seed=sizes.seed)
    sp_cfg = SpecificityConfig(n=sizes.specificity_n, seed=sizes.seed)
    lm_cfg = LandmarkFitConfig(steps=sizes.landmark_steps, seed=sizes.seed)
    results = {}
    for m in models:
        t_m = time.time()
        r: dict = {"factor_dims": m.factor_dims, "identity_factors": list(m.identity_factors),
                   "expression_factors": list(m.expression_factors)}
        t0 = time.time()
        r["decoupling"] = model_decoupling(m, emb, config=dec_cfg)
        r["decoupling_s"] = time.time() - t0
        t0 = time.time()
        r["ground_truth"] = model_ground_truth_decoupling(m, readout, config=gt_cfg)
        r["diversity"] = model_diversity(m, region=region, config=div_cfg)
        r["diversity_s"] = time.time() - t0
        t0 = time.time()
        r["specificity"] = specificity(m, index, config=sp_cfg)
        r["specificity_s"] = time.time() - t0
        r["off_manifold"] = model_off_manifold(m, readout=readout, ring_mean=ring, config=om_cfg)
        t0 = time.time()
        r["landmarks"] = {f"{lam:g}": landmark_reconstruction(m, lm_faces, landmarks=corpus.landmarks, region=region,
                                                              reg=lam, config=lm_cfg) for lam in REGS}
        r["landmarks_s"] = time.time() - t0
        r["seconds"] = time.time() - t_m
        results[m.name] = r
        log(f"{m.name}: dec-id {r['decoupling']['identity']['percent_same']:.1f} "
            f"dec-exp {r['decoupling']['expression']['percent_same']:.1f} div {r['diversity']} "
            f"sp {r['specificity']['mean_mm']:.3f} lm {[v['rmse_mm'] for v in r['landmarks'].values()]} "
            f"({r['seconds']:.0f}s)")

    timings["total_s"] = time.time() - t_all
    return {
        "command": "python -m mien_training.gan.evaluate " + shlex.join(sys.argv[1:]),
        "finished_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "host": {"machine": platform.machine(), "python": platform.python_version(), "torch": torch.__version__,
                 "threads": torch.get_num_threads()},
        "corpus": {"key": corpus.key, "samples": int(len(corpus.identity)), "train": int(len(tr)),
                   "region_vertices": region, "landmarks": int(len(corpus.landmarks)),
                   "tensor_shape": list(corpus.tensor_shape)},
        "sizes": asdict(sizes), "embedding": {"config": asdict(embedding_setup), "cache": str(embedding_cache),
                                              "thresholds": emb.thresholds, "info": emb.info},
        "landmark_targets": {"count": int(len(lm_idx)), "labels": _count(corpus.label_names, corpus.label[lm_idx]),
                             "identities": int(len(np.unique(corpus.identity[lm_idx])))},
        "settings": {"landmark_fit": asdict(lm_cfg), "specificity": asdict(sp_cfg), "decoupling": asdict(dec_cfg),
                     "off_manifold": asdict(om_cfg),
                     "ground_truth": asdict(gt_cfg), "diversity": asdict(div_cfg), "regs": list(REGS)},
        "gan_runs": gan_info, "missing": missing, "data": data, "results": results, "timings": timings,
    }


class _Subset:
    """Row subset of a (memmapped) array, indexable by integer arrays."""

    def __init__(self, base: np.ndarray, rows: np.ndarray) -> None:
        self.base, self.rows = base, np.asarray(rows)

    def __getitem__(self, idx):
        return self.base[self.rows[idx]]

    def __len__(self) -> int:
        return len(self.rows)


def _count(names, labels) -> dict:
    u, c = np.unique(labels, return_counts=True)
    out: dict[str, int] = {}
    for a, b in zip(u, c):
        key = names[a].split("_")[0] if not names[a].startswith("viseme") else "viseme"
        out[key] = out.get(key, 0) + int(b)
    return out


# ---------------------------------------------------------------------------- report
def _f(x, fmt="{:.2f}") -> str:
    return "–" if x is None else fmt.format(x)


def write_report(path: Path, d: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.with_suffix(".json").write_text(json.dumps(d, indent=2, default=float))
    path.write_text(render_report(d, json_name=shown_path(path.with_suffix(".json"))))




def render_report(d: dict, *, json_name: str = "training/reports/gan.json") -> str:
    """The markdown report of one evaluation ``d``; ``json_name``: where its numbers are stored."""
    res, data = d["results"], d["data"]
    thr = d["embedding"]["thresholds"]
    s = d["sizes"]
    L = []
    L.append("# Chapter-5 GAN: evaluation against its ablations, the MAE and the additive linear model\n")
    L.append(f"Generated by `{d['command'].strip()}` (run from `training/`) in one run of "
             f"{d['timings']['total_s'] / 60:.1f} min on the CPU (finished {d['finished_utc']} UTC, "
             f"{d['host']['threads']} torch thread(s)); every number in the table below was measured in that run. "
             f"All numbers, settings, seeds and timings: `{json_name}`. Corpus `{d['corpus']['key']}` "
             f"({d['corpus']['train']} training samples; evaluation region = vertices 0..{d['corpus']['region_vertices'] - 1}); "
             f"seed of the sampled sets {s.get('seed', 0)}.\n")
    if d["missing"]:
        L.append("**Missing models** (not evaluated, not faked): " + "; ".join(
            f"{m['name']} (`{m['run']}`: {m['why']})" for m in d["missing"]) + ".\n")
    # main table
    L.append("| model | Dec-Id % ↑ | Dec-Exp % ↑ | chance Id / Exp % | GT exp. spread ↓ (ratio) | GT id. spread ↓ (ratio) | Div mm ↑ | Div-Id mm ↑ "
             "| Div-Exp mm ↑ | Sp. mm ↓ | RMSE λ=0 | RMSE λ=0.01 | RMSE λ=10 |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    dv, gt = data["diversity"], data["ground_truth"]
    L.append(f"| Training data (corpus) | – | – | – | {gt['expression_spread']:.3f} ({gt['expression_ratio']:.2f}) | "
             f"{gt['identity_spread']:.3f} ({gt['identity_ratio']:.2f}) | {dv['global']:.2f} | {dv['identity']:.2f} | "
             f"{dv['expression']:.2f} | – | – | – | – |")
    for name, r in res.items():
        g, v, lm = r["ground_truth"], r["diversity"], r["landmarks"]
        L.append(f"| {name} | {r['decoupling']['identity']['percent_same']:.1f} | "
                 f"{r['decoupling']['expression']['percent_same']:.1f} | "
                 f"{r['decoupling']['chance']['identity']['percent_same']:.1f} / "
                 f"{r['decoupling']['chance']['expression']['percent_same']:.1f} | {g['expression_spread']:.3f} "
                 f"({g['expression_ratio']:.2f}) | {g['identity_spread']:.3f} ({g['identity_ratio']:.2f}) | "
                 f"{v['global']:.2f} | {v['identity']:.2f} | {v['expression']:.2f} | {r['specificity']['mean_mm']:.2f} | "
                 f"{lm['0']['rmse_mm']:.2f} | {lm['0.01']['rmse_mm']:.2f} | {lm['10']['rmse_mm']:.2f} |")
    for label, row in THESIS_TABLE_5_1.items():
        t2 = THESIS_TABLE_5_2.get(label, (None, None, None))
        L.append(f"| *thesis: {label}* | {_f(row[0], '{:.1f}')} | {_f(row[1], '{:.1f}')} | n/a | n/a | n/a | {_f(row[2])} | "
                 f"{_f(row[3])} | {_f(row[4])} | {_f(row[5])} | {_f(t2[0])} | {_f(t2[1])} | {_f(t2[2])} |")
    L.append("")
    L.append("Rows in *italics* are the thesis' own numbers (Fernández Abrevaya 2020, Table 5.1 and Table 5.2; "
             "\"Ours\" = the thesis' GAN, \"3DMM\" = its additive linear model), on real scans with its own embedding "
             "nets and landmarks: they are for orientation, not directly comparable (see the protocol). "
             "Dec-Id / Dec-Exp: % of pairs sharing the identity / expression code judged the same by the embedding "
             "nets; chance: the same rate for unrelated pairs of the model's faces (nothing shared) — decoupling is only "
             "informative above it (ours, not in the thesis). GT spread: std of the ICT weights read out of faces sharing the expression (resp. identity) code, "
             "across the other factor (expression: blend-weight units; identity: ICT prior-std units), and in brackets "
             "the ratio to that read-out's std over all faces (1 = the code says nothing). Div: mean vertex distance of "
             "random pairs, Div-Id: of pairs sharing the identity code, Div-Exp: of pairs sharing the expression code. "
             "Sp.: specificity. RMSE: sparse-landmark reconstruction (eq. 5.13), mm.\n")
    # extra rows
    L.append("Embedding thresholds (validation pairs of the val + test identities, equal numbers of positives and "
             "negatives, accuracy maximised with FAR < 10%; thesis: identity τ = 0.14 at 98.66% / FAR 1.21%, "
             "expression τ = 0.226 at 84.2% / FAR 8.03%):\n")
    for k, t in thr.items():
        L.append(f"- {k}: τ = {t['tau']:.4f}, accuracy {100 * t['accuracy']:.2f}%, FAR {100 * t['far']:.2f}%, "
                 f"FRR {100 * t['frr']:.2f}% ({t['pairs_positive']} positive + {t['pairs_negative']} negative pairs)")
    L.append("")
    gan_extra = [(n, r) for n, r in res.items() if "viseme_only" in r["decoupling"]]
    if gan_extra:
        L.append("GAN expression factors separately (expression net; the table's Dec-Exp fixes expression *and* "
                 "viseme codes):\n")
        for n, r in gan_extra:
            L.append(f"- {n}: expression code only fixed {r['decoupling']['expression_only']['percent_same']:.1f}%, "
                     f"viseme code only fixed {r['decoupling']['viseme_only']['percent_same']:.1f}%")
        L.append("")
        variants = [(n, r) for n, r in gan_extra if "identity_resample_noise" in r["decoupling"]]
        if variants:
            L.append("GAN identity decoupling with one factor resampled at a time (identity net; the table's Dec-Id "
                     "resamples expression, viseme and noise together):\n")
            for n, r in variants:
                dd = r["decoupling"]
                L.append(f"- {n}: only expression resampled {dd['identity_resample_expression']['percent_same']:.1f}%, "
                         f"only viseme {dd['identity_resample_viseme']['percent_same']:.1f}%, "
                         f"only noise {dd['identity_resample_noise']['percent_same']:.1f}%")
            L.append("")
    om_rows = [(n, r["off_manifold"]) for n, r in res.items() if "off_manifold" in r]
    if om_rows and "off_manifold" in data:
        L.append("Off-manifold content of the prior samples (`evaluation.off_manifold`; lower is better): the part of "
                 "each face outside the affine span of the ICT linear read-out, as rms over region vertices, as a "
                 "fraction of the face's energy around the read-out mean, and its vertex-level part (the residual "
                 "minus its 1-ring mean). The corpus row is its test faces: the floor.\n")
        L.append("| model | off-span rms mm ↓ | off-span energy ↓ | vertex noise rms mm ↓ |")
        L.append("|---|---|---|---|")
        for n, o in [("Corpus test faces", data["off_manifold"]), *om_rows]:
            L.append(f"| {n} | {o['off_span_rms_mm']:.2f} | {o['off_span_energy_fraction']:.3f} | "
                     f"{o['vertex_noise_rms_mm']:.2f} |")
        L.append("")
    if d["gan_runs"]:
        L.append("GAN runs evaluated: " + "; ".join(
            (f"{n}: bundle `{g['bundle']}` (decoder.onnx {g['checkpoint_mtime_utc']} UTC, sha256 "
             f"{g['decoder_sha256'][:12]}…)" if g.get("bundle") else
             f"{n}: `{g['run']}` step {g['step']} (checkpoint {g['checkpoint_mtime_utc']} UTC"
            + (f", `{_linked_checkpoint(g)}`" if _linked_checkpoint(g) else "")
            + ("" if g["corpus_matches"] else f", **trained on corpus {g['corpus_cache_key']}**") + ")")
            for n, g in d["gan_runs"].items()) + ".\n")
        set_lines = [f"- {n}, settings beyond the defaults: " + ", ".join(f"`{k}` = {v}" for k, v in g["settings"].items())
                     for n, g in d["gan_runs"].items() if g.get("settings")]
        if set_lines:
            L.extend([*set_lines, ""])
    L.append("## Against the goals\n")
    L.extend(goal_lines(d))
    L.append("")
    L.append("## Protocol and differences from the thesis (§5.4.3-5.4.5, App. A.2)\n")
    e = d["embedding"]
    ic, xc = e["config"]["identity"], e["config"]["expression"]
    L.append(f"- Embedding nets (decoupling judges): 128-d unit embeddings, Euclidean distance, triplet loss "
             f"(margin {ic['margin']}, {ic['labels_per_batch']} labels x {ic['samples_per_label']} renders per batch, "
             f"Adam, cosine schedule). Identity net: batch-hard mining, {ic['steps']} steps, "
             f"{e['info'].get('identity_train_samples')} renders of the {e['info'].get('identity_labels')} training "
             f"identities. Expression net: {xc['steps']} steps on the {e['info'].get('expression_train_samples')} "
             f"labelled training renders with the corpus' {e['info'].get('expression_labels')} expression labels "
             "(25 tensor expressions = neutral + 6 emotions x 4 intensities, 53 single ARKit units, 14 visemes) — the "
             "thesis had only the 7 basic emotions; every model here spans units, visemes and mixtures, and a judge "
             "trained on 7 classes would call different mouth shapes the same. **Deviations**: "
             f"{ic['resolution']}² orthographic normal-direction renders of the narrow face (thesis 224²) and a "
             "ResNet-18 layout at 1/4 width (16-32-64-128 channels) instead of ResNet-18, for 2 shared CPU cores; for "
             "the expression net batch-all mining plus an auxiliary softmax head on the embedding (weight "
             f"{xc['softmax_weight']}), because batch-hard mining collapsed (loss stuck at the margin) on this much "
             "harder task. Thresholds on val + test identities only (never trained on).")
    pairs = s['decoupling_n'] * s['decoupling_m']
    L.append(f"- Decoupling by embeddings: n = {s['decoupling_n']} random faces x m = {s['decoupling_m']} partners "
             f"(thesis n = m = 100); partners share the identity factor (resp. the expression factors: for the GAN "
             "expression + viseme codes), every other factor, the GAN's noise included, is resampled from the prior. "
             f"With {pairs} pairs a percentage has a binomial standard error of up to "
             f"{100 * 0.5 / pairs ** 0.5:.1f} points (more, as the m partners of an anchor are correlated); the "
             "chance column uses the same sizes.")
    ro = data["readout_test_rmse"]
    L.append(f"- Decoupling by ground truth (ours, not in the thesis): ICT weights (100 identity + 53 unit weights) "
             f"read out of a face by least squares in the ICT linear model as it appears in the corpus frame "
             f"(regression of the training faces on their ground-truth weights); on the test samples it recovers the "
             f"identity weights to RMSE {ro['identity_weights']:.3f} (their std {ro['identity_weights_std']:.2f}) and the "
             f"unit weights to {ro['expression_weights']:.3f} (std {ro['expression_weights_std']:.3f}). Grid of "
             f"{s['gt_identities']} identity codes x {s['gt_expressions']} expression codes per model; the training-data "
             f"row is the corpus' complete tensor ({d['corpus']['tensor_shape'][0]} identities x "
             f"{d['corpus']['tensor_shape'][1]} expressions, true spread 0): the floor the read-out itself adds.")
    L.append(f"- Diversity: {s['diversity_pairs']} pairs per set (thesis 10000); training data = training split, "
             "pairs by labels (random; same identity; same expression label on different identities).")
    L.append(f"- Specificity: n = {s['specificity_n']} prior samples (thesis 1000) against all "
             f"{d['corpus']['train']} training faces; nearest face among the 16 nearest by L2 on every 4th region "
             "vertex, then exact mean vertex distance over the whole region.")
    lt = d["landmark_targets"]
    L.append(f"- Sparse reconstruction: {lt['count']} held-out faces of {lt['identities']} test identities ({lt['labels']}; "
             f"thesis: 144 CoMA faces with 12 extreme expressions), the {d['corpus']['landmarks']} template landmarks "
             f"(thesis: 85 hand-placed), exact correspondences (same topology); Adam, lr "
             f"{d['settings']['landmark_fit']['lr']}, {d['settings']['landmark_fit']['steps']} steps (cosine decay), one "
             "random prior start per face; all factors fitted (the GAN's noise too); λ on normalized codes (prior-std "
             "units) for every model, so λ is comparable across models (the thesis does not say how its codes were "
             "scaled); RMSE over all region vertices vs. the ground-truth surface, mean over faces.")
    L.append("- MAE: the shipped bundle `assets/models/ict-mae` (native tensors, torch; matches `decoder.onnx`, see "
             "`tests/test_evaluation_face_models.py`), priors from its manifest. Linear: additive model of the corpus' "
             "training samples (identity PCA of the 200 training neutrals, expression PCA of all training offsets from "
             "the neutral, ranks 65 / 20), priors = training-score mean / std. GAN: priors N(0, I).")
    L.append("- Data: the synthetic ICT corpus (identity-dependent expressions by deformation transfer), not the "
             "thesis' scans; CoMA / DeepFLAME and the 'w/o id. classification' ablation were not trained here.")
    L.append("")
    L.append("## Timings\n")
    L.append("| step | seconds |")
    L.append("|---|---|")
    for k, v in d["timings"].items():
        L.append(f"| {k} | {v:.0f} |")
    for n, r in res.items():
        L.append(f"| {n} (decoupling {r['decoupling_s']:.0f}, GT + diversity {r['diversity_s']:.0f}, specificity "
                 f"{r['specificity_s']:.0f}, landmarks {r['landmarks_s']:.0f}) | {r['seconds']:.0f} |")
    return "\n".join(L) + "\n"


def _linked_checkpoint(g: dict) -> str | None:
    """The checkpoint file a GAN row was read from, where its run directory links elsewhere (a gan-root
    made to evaluate one checkpoint); None for a run's own ``checkpoint.pt`` (and older reports)."""
    ck = g.get("checkpoint")
    return ck if ck and ck != f"{g['run']}/checkpoint.pt" else None


def _run_said(g: dict) -> str:
    """How the goals name a GAN run: its run directory and step, plus the checkpoint file where the run
    directory links elsewhere (a gan-root made to evaluate one checkpoint) and its settings beyond the
    defaults (so a fine-tune is not read as its row's name alone)."""
    if g.get("bundle"):
        return f"bundle `{g['bundle']}`, decoder.onnx sha256 {g['decoder_sha256'][:12]}…"
    said = f"`{g['run']}`, step {g['step']}"
    if _linked_checkpoint(g):
        said += f", checkpoint `{_linked_checkpoint(g)}`"
    if g.get("settings"):
        said += "; " + ", ".join(f"{k.split('.', 1)[1]} = {v}" for k, v in g["settings"].items())
    return said


def goal_lines(d: dict, *, primary: str | None = None) -> list[str]:
    """The goal checks of evaluation ``d``. They are checked on ``primary`` (a GAN row of ``d``; the model card of
    a bundle exported from that row) or else on the first ``--bundle`` row, else the first evaluated row of
    ``GOAL_ORDER``; the other full-model rows are summarised below it. Raises ``KeyError`` for an unknown
    ``primary``."""
    res, data = d["results"], d["data"]
    out = []
    bundle_rows = [n for n, g in d.get("gan_runs", {}).items() if g.get("bundle") and n in res]
    present = bundle_rows + [n for n in GOAL_ORDER if n in res]
    if primary is not None:
        if primary not in res or primary not in d.get("gan_runs", {}):
            raise KeyError(f"no GAN row {primary!r} in the evaluation")
        present = [primary] + [n for n in present if n != primary]
    mae = res.get("MAE")
    if not present:
        out.append("- The full GAN run is missing: no goal can be checked.")
        return out
    primary, others = present[0], present[1:]
    gan = res[primary]
    out.append(f"- Checked on **{primary}** ({_run_said(d['gan_runs'][primary])}).")
    de, di = gan["decoupling"]["expression"]["percent_same"], gan["decoupling"]["identity"]["percent_same"]
    if mae is not None:
        me = mae["decoupling"]["expression"]["percent_same"]
        out.append(f"- Expression decoupling well above the multilinear model (thesis 89.7% vs 53.3%): GAN {de:.1f}% vs "
                   f"MAE {me:.1f}% — " + ("met" if expression_margin_met(de - me) else ("above, but not by 10 points" if de > me else
                                                                        "**missed**")) + ".")
        mg, gg = mae["ground_truth"]["expression_ratio"], gan["ground_truth"]["expression_ratio"]
        out.append(f"- Ground-truth expression spread ratio (lower = better decoupled): GAN {gg:.2f} vs MAE {mg:.2f} "
                   f"(corpus floor {data['ground_truth']['expression_ratio']:.2f}) — "
                   + ("GAN better" if gg < mg else "**GAN not better**") + ".")
    out.append(f"- Identity decoupling ≥ 98%: GAN {di:.1f}% — " + ("met" if identity_decoupling_met(di) else "**missed**") + ".")
    ch = gan["decoupling"]["chance"]
    out.append(f"- Chance levels of the GAN's own faces (unrelated pairs judged same): identity "
               f"{ch['identity']['percent_same']:.1f}%, expression {ch['expression']['percent_same']:.1f}%"
               + (f"; the MAE's: {mae['decoupling']['chance']['identity']['percent_same']:.1f}% / "
                  f"{mae['decoupling']['chance']['expression']['percent_same']:.1f}%" if mae is not None else "")
               + ". Where a chance level is close to the decoupling score, the score says more about low diversity "
                 "than about decoupling.")
    dv = data["diversity"]
    g = gan["diversity"]
    out.append(f"- Diversity close to the training data's: GAN {g['global']:.2f} / {g['identity']:.2f} / "
               f"{g['expression']:.2f} mm vs data {dv['global']:.2f} / {dv['identity']:.2f} / {dv['expression']:.2f} mm "
               f"(global / same identity / same expression; ratios {g['global'] / dv['global']:.2f} / "
               f"{g['identity'] / dv['identity']:.2f} / {g['expression'] / dv['expression']:.2f}) — "
               + ("met (all within 20%)" if all(diversity_ratio_met(g[k] / dv[k]) for k in ("global", "identity", "expression"))
                  else "**not within 20% everywhere**") + ".")
    for other in others:
        second = res[other]
        lv, sv = second["diversity"], second["specificity"]["mean_mm"]
        out.append(f"- {other} ({_run_said(d['gan_runs'][other])}): "
                   f"Dec-Id {second['decoupling']['identity']['percent_same']:.1f}%, "
                   f"Dec-Exp {second['decoupling']['expression']['percent_same']:.1f}%, diversity {lv['global']:.2f} / "
                   f"{lv['identity']:.2f} / {lv['expression']:.2f} mm, specificity {sv:.2f} mm, RMSE λ = 0 "
                   f"{second['landmarks']['0']['rmse_mm']:.2f} mm.")
    if mae is not None:
        gs, ms = gan["specificity"]["mean_mm"], mae["specificity"]["mean_mm"]
        out.append(f"- Specificity no worse than the multilinear model: GAN {gs:.2f} mm vs MAE {ms:.2f} mm — "
                   + ("met" if specificity_met(gs, ms) else "**missed**") + ".")
        gl, ml = gan["landmarks"]["0"]["rmse_mm"], mae["landmarks"]["0"]["rmse_mm"]
        out.append(f"- Sparse reconstruction (thesis: GAN best at every λ): λ = 0 GAN {gl:.2f} vs MAE {ml:.2f} mm; "
                   + ", ".join(f"λ = {k}: best {min(res, key=lambda n: res[n]['landmarks'][k]['rmse_mm'])}"
                               for k in ("0", "0.01", "10")) + ".")
    return out


def _cli_bundle(text: str) -> tuple[str, Path]:
    try:
        return parse_bundle_row(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from e


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--gan-root", type=Path, default=GAN_ROOT)
    p.add_argument("--report", type=Path, default=REPORT)
    p.add_argument("--embeddings", type=Path, default=DEFAULT_CACHE, help="embedding-net cache (trained if missing)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (1 while a GAN trains on the same cores)")
    p.add_argument("--quick", action="store_true", help="tiny sizes: an end-to-end smoke run, not a result")
    p.add_argument("--decoupling-n", type=int)
    p.add_argument("--decoupling-m", type=int)
    p.add_argument("--diversity-pairs", type=int)
    p.add_argument("--specificity-n", type=int)
    p.add_argument("--landmark-steps", type=int)
    p.add_argument("--seed", type=int,
                   help="seed of every sampled set (default 0): another seed re-measures a row chosen on seed 0 "
                        "on fresh samples")
    p.add_argument("--bundle", action="append", default=[], type=_cli_bundle, metavar="NAME=PATH",
                   help="also evaluate the GAN bundle PATH as the row NAME (repeatable; goals on the first)")
    p.add_argument("--rewrite-only", action="store_true", help="re-render the .md from the .json (no measurement)")
    a = p.parse_args(argv)
    if a.rewrite_only:
        a.report.write_text(render_report(json.loads(a.report.with_suffix(".json").read_text()),
                                          json_name=shown_path(a.report.with_suffix(".json"))))
        return
    torch.set_num_threads(a.threads)
    sizes = EvalSizes.quick() if a.quick else EvalSizes()
    over = {k: v for k, v in {"decoupling_n": a.decoupling_n, "decoupling_m": a.decoupling_m,
                              "diversity_pairs": a.diversity_pairs, "specificity_n": a.specificity_n,
                              "landmark_steps": a.landmark_steps, "seed": a.seed}.items() if v is not None}
    sizes = replace(sizes, **over)
    emb_cfg = EmbeddingSetup.quick() if a.quick else EmbeddingSetup()
    emb_cache = a.embeddings if not (a.quick and a.embeddings == DEFAULT_CACHE) else DEFAULT_CACHE.with_name("embeddings-quick.pt")
    try:
        d = evaluate(gan_root=a.gan_root, sizes=sizes, embedding_setup=emb_cfg, embedding_cache=emb_cache,
                     bundles=a.bundle)
    except BundleRowError as e:
        p.error(str(e))
    write_report(a.report, d)
    _log(f"wrote {a.report} and {a.report.with_suffix('.json')}")


if __name__ == "__main__":
    main()
