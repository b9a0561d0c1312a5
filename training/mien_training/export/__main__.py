"""Export a trained MAE run into the bundle ``assets/models/ict-mae/`` (docs/bundle-format.md).

    python -m mien_training.export --run training/runs/mae [--out assets/models/ict-mae]

Run ``python -m mien_training.mae.evaluate --run ...`` first: the priors (``mae_priors.npz``)
and the metrics of the model card come from it. The exported weights are rounded to fp16
(decoder.onnx / encoder.onnx store fp16 initializers + Cast; multilinear.bin stores the same
rounded values as float32), and the fp16-vs-fp32 vertex error is measured and reported.
Checks: ONNX Runtime vs PyTorch (max abs error, mm), file sizes < 32 MiB; writes the Rust
cross-check fixture ``training/tests/fixtures/mae_reference.json``.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from .. import TRAINING_ROOT
from ..config import HeightmapSpec
from ..heightmap import render_heightmap
from ..mae.corpus_adapter import load_mae_data
from ..mae.evaluate import trained_summary
from ..mae.fitting import MultilinearFitter
from ..mae.train import load_trained
from .bundle import BundleContent, write_bundle
from .onnx_export import ort_session, round_weights_fp16

REPO = TRAINING_ROOT.parent
FIXTURE = TRAINING_ROOT / "tests" / "fixtures" / "mae_reference.json"


def _recipes():
    from mien_training.corpus import EMOTION_RECIPES, EMOTIONS, VISEME_NAMES, VISEME_RECIPES
    from mien_training.corpus.expressions import arkit_unit_weights, recipe_weights
    return EMOTIONS, EMOTION_RECIPES, VISEME_NAMES, VISEME_RECIPES, arkit_unit_weights, recipe_weights


def preset_meshes(data) -> list[tuple[str, str, np.ndarray, str]]:
    """(name, group, vertices (n, 3) mm, description) of the mean (generic ICT) identity."""
    emotions, emo_rec, vis_names, vis_rec, arkit_unit_weights, recipe_weights = _recipes()
    names = list(data.arkit_names)
    units = np.asarray(data.arkit_units, np.float64)            # (53, n, 3)
    base = np.asarray(data.template_vertices, np.float64)       # generic neutral, model frame

    def mesh(w):
        return base + np.einsum("k,kvc->vc", np.asarray(w, np.float64), units, optimize=True)

    out = []
    for e in emotions:
        w = np.zeros(len(names)) if e == "neutral" else recipe_weights(emo_rec[e], names)
        desc = "neutral expression" if e == "neutral" else f"{e} at full intensity (EMFACS recipe of the corpus)"
        out.append((e, "emotion", mesh(w), desc))
    for v in vis_names:
        if v in ("sil",):
            continue
        out.append((f"viseme_{v}" if not v.startswith("viseme") else v, "viseme",
                    mesh(recipe_weights(vis_rec[v], names)), f"viseme {v} (corpus recipe)"))
    aw = arkit_unit_weights(names, intensity=1.0)
    for j, nm in enumerate(names):
        out.append((nm, "arkit", mesh(aw[j]), f"ARKit unit {nm} at weight 1 (ICT blendshape)"))
    return out


def fit_presets(model, data, meshes, *, prior: dict, region: int | None = None):
    """Encoder codes of the clean heightmaps as start, then ALS with one shared identity code
    and a weak Tikhonov prior; returns (identity code, expression codes (P, d_exp))."""
    dt = model.decoder.numpy_tensors()
    fitter = MultilinearFitter(dt["mean"], dt["basis"], dt["core"], region_vertices=region)
    x = np.stack([m for _, _, m, _ in meshes]).reshape(len(meshes), -1)
    spec = HeightmapSpec.from_manifest(model.heightmap_spec)
    hm = np.stack([render_heightmap(m, data.triangles, spec=spec) for _, _, m, _ in meshes])
    with torch.no_grad():
        a, b = model.encoder(torch.from_numpy(hm).unsqueeze(1))
    wi, we = fitter.fit(x, w_id0=a.double(), w_exp0=b.double(), iters=15, reg=1.0, prior=prior,
                        shared_identity=np.zeros(len(meshes), np.int64))
    err = fitter.residual_error(x, wi, we)
    return wi[0].numpy(), we.numpy(), err.numpy(), (a.numpy(), b.numpy())


def model_card(*, data, cfg: dict, metrics: dict | None, export_checks: dict, spec: dict, sizes: dict,
               trained: dict) -> str:
    cs = data.settings.get("corpus_config", {})
    r = (metrics or {}).get("results", {})
    meta = (metrics or {}).get("meta", {})
    rows = []
    for name, m in r.items():
        enc = f"{m['encoder_aug_median_mm']:.2f}" if "encoder_aug_median_mm" in m else "—"
        rows.append(f"| {name} | {m['generalization_median_mm']:.3f} | {m['specificity_mm']:.2f} | "
                    f"{m['expression_transfer_pct']:.1f} | {enc} |")
    split = cs.get("split", {})
    lines = [
        "# ICT multilinear autoencoder (ict-mae)",
        "",
        "A multilinear face model x = mean + U (C x2 w_id x3 w_exp) (identity 65, expression 20, vertex-mode rank "
        f"{cfg['rank']}) learned by a multilinear autoencoder (Fernandez-Abrevaya 2020, ch. 3; Fernandez Abrevaya et al.,"
        " 'Multilinear autoencoder for 3D face model learning', WACV 2018), plus its heightmap encoder.",
        "",
        "## Training data",
        "",
        "Synthesized from the **ICT Face Model** (ICT-FaceKit, USC Institute for Creative Technologies, MIT license;"
        " https://github.com/ICT-VGL/ICT-FaceKit). No scans of real people were used; the ICT model itself was built"
        " from scans by USC ICT. Corpus (`mien_training.corpus`, cache-keyed by its config):",
        "",
        f"- identities: ICT identity weights ~ N(0, I) over the 100 ICT identity modes; {split.get('n_train', '?')} identities"
        f" of the complete tensor, {split.get('n_extra_train', '?')} extra training identities with incomplete,"
        f" partly unlabelled expressions, {split.get('n_val', '?')} validation and {split.get('n_test', '?')} test identities"
        " (split by identity, seed {0});".format(split.get("seed", "?")),
        "- expressions: 25 labelled tensor expressions (neutral + 6 EMFACS emotions x 4 intensities), single ARKit units,"
        " visemes, unlabelled random sparse mixtures; the generic ICT blendshapes are transferred to each identity by"
        " deformation transfer, so expression deltas depend on identity;",
        "- meshes: the ICT full face area (9409 vertices, 18461 triangles) in mm, rigidly aligned (generalized Procrustes"
        " on skull vertices); evaluation region: narrow face (vertices 0..6705).",
        "",
        "## Training",
        "",
        f"- decoder initialised by HOSVD of the complete 100 x 25 tensor of the training identities (codes scaled to unit"
        f" mean square); encoder: ResNet-18 layout (2 BasicBlocks x 4 stages), width {cfg['width']} (channels"
        f" {cfg['width']}-{8 * cfg['width']}, 256-d pooled feature), 3 FC layers, input heightmap {spec['resolution']}^2"
        f" average-pooled x{cfg['input_pool']} (CPU budget);",
        f"- stage 1: {trained['pretrain_steps'] + trained.get('warm_start_pretrain_steps', 0)} steps, batch {cfg['batch_size']}, encoder only, generative loss (eq. 3.5) +"
        f" {cfg['code_weight']} x standardised-code MSE to the HOSVD codes of tensor samples; {cfg['optimizer']}"
        f" lr {cfg['lr_pretrain']} (cosine);",
        f"- stage 2: {trained['finetune_steps']} steps, encoder + decoder on all training samples, L_G + {cfg['latent_lambda']}"
        f" L_L (eq. 3.7-3.10, identity and expression labels, memory bank of all training codes); {cfg['optimizer']}"
        f" lr {cfg['lr_finetune']} (decoder x{cfg['lr_decoder_scale']});",
        f"- encoder inputs: a fixed pool of {cfg['pool_copies']} heightmaps per training sample (1 clean, the rest"
        " augmented by `mien_training.augment` defaults: rotation U(-10, 10) deg about one of yaw/pitch/roll, scale"
        " U(0.95, 1.05), neck / shoulder / hair-like clutter geometry, Gaussian depth noise (0.3 mm), holes); heightmap"
        f" window: centre {spec['center_mm']} mm, extent {spec['extent_mm']} mm, z {spec['z_far_mm']}..{spec['z_near_mm']} mm;",
        "- CPU only (2 cores shared with other jobs), bf16 autocast; a few epochs only (the thesis: 100 + 200 epochs on a GPU).",
        "",
        "## Measured metrics (training/reports/mae.md)",
        "",
        "| model | generalization, median (mm) | specificity (mm) | expression transfer (%) | encoder only, augmented, median (mm) |",
        "|---|---|---|---|---|",
        *rows,
        "",
        f"Expression classifier accuracy on ground-truth test samples: {100 * meta.get('classifier_heldout_accuracy', float('nan')):.1f}%.",
        "",
        "## Export checks",
        "",
        f"- fp16 weights vs fp32 (decoder, 512 codes from the prior): max vertex error {export_checks['fp16_vs_fp32_decoder_max_mm']:.4f} mm;"
        f" encoder fp16 vs fp32 (decoded, test heightmaps): max {export_checks['fp16_vs_fp32_encoder_max_mm']:.4f} mm;",
        f"- ONNX Runtime vs PyTorch: decoder max abs error {export_checks['ort_decoder_max_mm']:.2e} mm, encoder codes"
        f" {export_checks['ort_encoder_code_max']:.2e} (decoded: {export_checks['ort_encoder_vertex_max_mm']:.2e} mm);",
        "- files: " + ", ".join(f"{k} {v / 1048576:.1f} MiB" for k, v in sizes.items()) + ".",
        "",
        "## Limitations",
        "",
        "- Trained and evaluated on synthetic ICT faces only: real scans (noise, hair, different alignment) are outside the"
        " training distribution; the encoder is a coarse initialiser (see the encoder-only error), use iterative fitting.",
        "- Identity space is bounded by the 100 ICT identity modes, expressions by the 53 ICT blendshapes;"
        " no eyes/teeth/mouth interior (face area only).",
        "- Short CPU training (a few epochs instead of the thesis' 100 + 200), reduced encoder width and input resolution:"
        " the encoder-only error is large and the decoder moved little from its HOSVD initialisation.",
        "- On this synthetic corpus the additive linear model at the same dimensions generalizes and transfers expressions"
        " better than any multilinear model (the ICT expressions are additive blendshapes; the identity dependence added"
        " by deformation transfer is small); the MAE improves on HOSVD/HOOI, which is the comparison the thesis makes.",
        "- ONNX encoder: BatchNorm is folded into the convolutions before the fp16 rounding, so it differs from the PyTorch"
        " encoder by ~1e-3 in code units (0.02 mm decoded); the decoder graph, multilinear.bin and the reference fixture"
        " agree to float32 rounding.",
        "- Presets are codes fitted on the generic ICT identity; on other identities they are transferred expressions.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, default=TRAINING_ROOT / "runs" / "mae")
    p.add_argument("--out", type=Path, default=REPO / "assets" / "models" / "ict-mae")
    p.add_argument("--fixture", type=Path, default=FIXTURE)
    p.add_argument("--metrics", type=Path, default=TRAINING_ROOT / "reports" / "mae.json")
    a = p.parse_args(argv)
    torch.set_num_threads(2)
    t0 = time.time()
    model32, st = load_trained(a.run)
    cfg = st["config"]
    model = round_weights_fp16(copy.deepcopy(model32))
    model.heightmap_spec = st["heightmap"]
    data = load_mae_data(small=cfg.get("small", False))
    region = int(data.eval_vertices)
    pz = a.run / "mae_priors.npz"
    if not pz.exists():
        raise SystemExit(f"{pz} missing: run python -m mien_training.mae.evaluate --run {a.run} first")
    pr = {k: v for k, v in np.load(pz).items()}
    checks = {}
    # fp16 vs fp32
    rng = np.random.default_rng(0)
    wi = torch.as_tensor(pr["identity_mean"] + rng.standard_normal((512, model.decoder.d_id)) * pr["identity_std"], dtype=torch.float32)
    we = torch.as_tensor(pr["expression_mean"] + rng.standard_normal((512, model.decoder.d_exp)) * pr["expression_std"], dtype=torch.float32)
    with torch.no_grad():
        v32 = model32.decoder(wi, we).double()
        v16 = model.decoder(wi, we).double()
    checks["fp16_vs_fp32_decoder_max_mm"] = float(torch.linalg.norm(v32 - v16, dim=-1).max())
    spec = HeightmapSpec.from_manifest(st["heightmap"])
    test_idx = np.nonzero(data.split == "test")[0][:64]
    hm = np.stack([render_heightmap(np.asarray(data.vertices[i]), data.triangles, spec=spec) for i in test_idx])
    hmt = torch.from_numpy(hm).unsqueeze(1)
    with torch.no_grad():
        a32 = model32.encoder(hmt)
        a16 = model.encoder(hmt)
        d32 = model32.decoder(*a32).double()
        d16 = model.decoder(*a16).double()
    checks["fp16_vs_fp32_encoder_max_mm"] = float(torch.linalg.norm(d32 - d16, dim=-1).max())
    # presets
    meshes = preset_meshes(data)
    prior = {"identity_mean": pr["identity_mean"], "identity_std": pr["identity_std"],
             "expression_mean": pr["expression_mean"], "expression_std": pr["expression_std"]}
    id_code, exp_codes, err, _ = fit_presets(model, data, meshes, prior=prior)
    checks["preset_fit_median_mm"] = float(np.median(err))
    presets = [{"name": nm, "group": g, "factor": "expression", "code": exp_codes[k], "description": desc}
               for k, (nm, g, _, desc) in enumerate(meshes)]
    presets.append({"name": "ict_generic", "group": "identity", "factor": "identity", "code": id_code,
                    "description": "the generic (mean) ICT identity, fitted jointly over the expression presets"})
    metrics = json.loads(a.metrics.read_text()) if a.metrics.exists() else None
    content = BundleContent(
        bundle_id=a.out.name, display_name="ICT multilinear autoencoder",
        template_positions=np.asarray(data.template_vertices, np.float64), triangles=data.triangles, uvs=data.uvs,
        landmarks=data.landmarks, eval_region_vertices=region,
        priors={"identity": (pr["identity_mean"], pr["identity_std"]),
                "expression": (pr["expression_mean"], pr["expression_std"])},
        presets=presets, heightmap=spec.to_manifest(), model_card="")
    write_bundle(a.out, decoder=model.decoder, encoder=model.encoder, content=content)
    # ONNX Runtime vs PyTorch
    sd = ort_session(a.out / "decoder.onnx")
    y = sd.run(None, {"identity": wi.numpy(), "expression": we.numpy()})[0]
    checks["ort_decoder_max_mm"] = float(np.abs(y - v16.numpy()).max())
    se = ort_session(a.out / "encoder.onnx")
    oi, oe = se.run(None, {"heightmap": hm[:, None]})
    checks["ort_encoder_code_max"] = float(max(np.abs(oi - a16[0].numpy()).max(), np.abs(oe - a16[1].numpy()).max()))
    with torch.no_grad():
        dv = model.decoder(torch.from_numpy(oi), torch.from_numpy(oe)).double()
    checks["ort_encoder_vertex_max_mm"] = float((dv - d16).abs().max())
    sizes = {f.name: f.stat().st_size for f in sorted(a.out.iterdir())}
    (a.out / "MODEL_CARD.md").write_text(model_card(data=data, cfg=cfg, metrics=metrics, export_checks=checks,
                                                    spec=spec.to_manifest(), sizes=sizes, trained=trained_summary(st)))
    sizes = {f.name: f.stat().st_size for f in sorted(a.out.iterdir())}
    write_fixture(a.fixture, model, pr, presets, a.out)
    (TRAINING_ROOT / "reports" / "mae_export.json").write_text(json.dumps({"checks": checks, "sizes": sizes}, indent=2))
    print(json.dumps({"checks": checks, "sizes": sizes, "seconds": round(time.time() - t0)}, indent=2))


def write_fixture(path: Path, model, pr: dict, presets: list, bundle: Path) -> None:
    """Codes and PyTorch (float64 evaluation of the exported fp16-rounded weights) vertices for the
    Rust cross-check: a subset of vertex indices plus whole-mesh checksums."""
    dec = model.decoder
    t = dec.numpy_tensors()
    mean, basis, core = (t[k].astype(np.float64) for k in ("mean", "basis", "core"))
    rng = np.random.default_rng(7)
    cases = [("prior_mean", pr["identity_mean"], pr["expression_mean"])]
    idp = next(p for p in presets if p["factor"] == "identity")
    for p in presets:
        if p["name"] in ("happiness", "surprise", "jawOpen"):
            cases.append((f"ict_generic+{p['name']}", np.asarray(idp["code"]), np.asarray(p["code"])))
    for k in range(3):
        cases.append((f"random_{k}", pr["identity_mean"] + rng.standard_normal(dec.d_id) * pr["identity_std"],
                      pr["expression_mean"] + rng.standard_normal(dec.d_exp) * pr["expression_std"]))
    n = dec.n_vertices
    idx = np.unique(np.concatenate([np.arange(0, n, 47), [n - 1]]))
    out_cases = []
    for name, wi, we in cases:
        wi = np.asarray(wi, np.float32).astype(np.float64)
        we = np.asarray(we, np.float32).astype(np.float64)
        x = (mean + basis @ np.einsum("rie,i,e->r", core, wi, we, optimize=True)).reshape(n, 3)
        out_cases.append({"name": name, "identity": [float(v) for v in wi], "expression": [float(v) for v in we],
                          "vertices": [[float(c) for c in x[i]] for i in idx],
                          "checksum_sum": float(x.sum()), "checksum_abs_sum": float(np.abs(x).sum()),
                          "checksum_weighted": float((x * np.arange(1, 3 * n + 1).reshape(n, 3) / (3 * n)).sum())})
    files = {f: hashlib.sha256((bundle / f).read_bytes()).hexdigest() for f in ("decoder.onnx", "multilinear.bin")}
    doc = {
        "description": "MAE decoder reference: x = mean + U (C x2 identity x3 expression) evaluated in float64 from the"
                       " bundle's fp16-rounded weights (identical to multilinear.bin); vertices in mm at vertex_indices."
                       " checksum_weighted = sum_k x_flat[k] * (k + 1) / (3 n). Rust and Python must agree < 1e-3 mm.",
        "bundle": "assets/models/ict-mae", "vertex_count": int(n), "tolerance_mm": 1e-3,
        "vertex_indices": [int(i) for i in idx], "sha256": files, "cases": out_cases,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
