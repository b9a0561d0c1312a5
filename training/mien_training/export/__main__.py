"""Export a trained MAE run into the bundle ``assets/models/ict-mae/`` (docs/bundle-format.md).

    python -m mien_training.export --run training/runs/mae [--out assets/models/ict-mae]

Run ``python -m mien_training.mae.evaluate --run ...`` first: the metrics of the model card come
from it. Presets are exact codes (``export.presets``: the expression code is the ARKit weights);
the identity prior is the training identities' codes, the expression prior ``export.presets``. The exported weights are rounded to fp16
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
from ..mae.train import load_trained
from .bundle import BundleContent, write_bundle
from ..corpus.presets import arkit_presets, expression_prior
from .presets import generic_identity_code
from .onnx_export import ort_session, round_weights_fp16

REPO = TRAINING_ROOT.parent
FIXTURE = TRAINING_ROOT / "tests" / "fixtures" / "mae_reference.json"


def decoupling_lines(path: Path = TRAINING_ROOT / "reports" / "decoupling_seed0.json") -> list[str]:
    """The MAE row of the chapter-5 comparison (``gan.evaluate``) when its report is at hand."""
    if not path.exists():
        return []
    m = json.loads(path.read_text())["results"].get("MAE")
    if m is None:
        return []
    dec, sp = m["decoupling"], m["specificity"]
    sp_mm = sp["mean_mm"] if isinstance(sp, dict) else sp
    return [f"Chapter-5 comparison (`training/reports/{path.stem}.md`, `gan.evaluate`, the bundle's own prior):"
            f" identity decoupling {dec['identity']['percent_same']:.1f}%, expression decoupling"
            f" {dec['expression']['percent_same']:.1f}%, specificity {sp_mm:.2f} mm (random expressions drawn from the"
            " broad ARKit-weight prior are far from the corpus' sparse mixtures).", ""]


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
        "A multilinear face model with constant terms, x = mean + U (C x2 [1, w_id] x3 [1, w_exp]) (identity "
        f"{cfg['d_id']}, expression 53 = the ARKit unit weights, vertex-mode rank {cfg['rank']}), after the multilinear"
        " autoencoder of Fernandez-Abrevaya 2020, ch. 3 (Fernandez Abrevaya et al., 'Multilinear autoencoder for 3D face"
        " model learning', WACV 2018), plus its heightmap encoder. The constant terms make it contain the additive model"
        " (identity basis + 53 units) and add identity x unit interactions; w_exp = 0 is each identity's neutral and every"
        " preset is an exact code (an ARKit preset is its unit at weight 1).",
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
        f"- decoder in closed form (`mae.unit_tensor`, no gradient steps): identity mode = PCA of the"
        f" {len(np.unique(data.identity[data.split == 'train']))} training identities' neutrals ({cfg['d_id']} dims, unit-variance"
        " codes); expression mode = the 53 units unreduced, each unit's transferred shape regressed on the identity code"
        f" (ridge {cfg.get('interaction_ridge', 0.1)}); vertex mode = the additive part exactly plus the leading interaction"
        f" directions; encoder: ResNet-18 layout (2 BasicBlocks x 4 stages), width {cfg['width']} (channels"
        f" {cfg['width']}-{8 * cfg['width']}, 256-d pooled feature), 3 FC layers, input heightmap {spec['resolution']}^2"
        f" average-pooled x{cfg['input_pool']} (CPU budget);",
        f"- stage 1: {trained['pretrain_steps'] + trained.get('warm_start_pretrain_steps', 0)} steps, batch {cfg['batch_size']}, encoder only, generative loss (eq. 3.5) +"
        f" {cfg['code_weight']} x standardised-code MSE to every training sample's exact codes (identity code, ARKit"
        f" weights); {cfg['optimizer']}"
        f" lr {cfg['lr_pretrain']} (cosine);",
        f"- stage 2: {trained['finetune_steps']} steps, encoder only (the decoder stays the closed form), L_G +"
        f" {cfg['latent_lambda']} L_L (eq. 3.7-3.10, identity and expression labels, memory bank of all training codes);"
        f" {cfg['optimizer']} lr {cfg['lr_finetune']};",
        f"- encoder inputs: a fixed pool of {cfg['pool_copies']} heightmaps per training sample (1 clean, the rest"
        " augmented by `mien_training.augment` defaults: rotation U(-10, 10) deg about one of yaw/pitch/roll, scale"
        " U(0.95, 1.05), neck / shoulder / hair-like clutter geometry, Gaussian depth noise (0.3 mm), holes); heightmap"
        f" window: centre {spec['center_mm']} mm, extent {spec['extent_mm']} mm, z {spec['z_far_mm']}..{spec['z_near_mm']} mm;",
        f"- CPU only (2 cores shared with other jobs), bf16 autocast; {trained['pretrain_steps']} + {trained['finetune_steps']}"
        f" steps (about {(trained['pretrain_steps'] + trained['finetune_steps']) * cfg['batch_size'] / 7000:.0f} epochs of the"
        f" training samples) in {trained.get('train_minutes', float('nan')):.0f} minutes after the heightmap pool; the"
        " rigs and the closed-form decoder take about a minute (`mae.train`'s log).",
        "- priors: identity N(mean, std) of the training identities' codes; expression mean 0 (neutral), std = each"
        " unit's largest training weight / 3, so a slider's +-3 sigma spans the training data's range.",
        "",
        "## Measured metrics (training/reports/mae.md)",
        "",
        "| model | generalization, median (mm) | specificity (mm) | expression transfer (%) | encoder only, augmented, median (mm) |",
        "|---|---|---|---|---|",
        *rows,
        "",
        f"Expression classifier accuracy on ground-truth test samples: {100 * meta.get('classifier_heldout_accuracy', float('nan')):.1f}%.",
        "",
        *decoupling_lines(),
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
        " training distribution.",
        "- Identity space is bounded by the 100 ICT identity modes, expressions by the 53 ICT blendshapes;"
        " no eyes/teeth/mouth interior (face area only).",
        "- Reduced encoder width and input resolution (CPU budget): the encoder-only error is large; it is an initialiser"
        " for iterative fitting.",
        "- The interactions are first order in the identity code (a linear regression of deformation transfer); the"
        " expression effect is linear in the ARKit weights, like ICT itself (no correctives beyond mouthClose).",
        "- ONNX encoder: BatchNorm is folded into the convolutions before the fp16 rounding, so it differs from the PyTorch"
        " encoder by ~1e-3 in code units (0.02 mm decoded); the decoder graph, multilinear.bin and the reference fixture"
        " agree to float32 rounding.",
        "- The expression prior is N(0, (largest weight / 3)^2) per ARKit unit, both signs: *Randomize* on the expression"
        " factor gives a random signed mix of all 53 units, not a plausible expression (lock the factor, or use the"
        " presets and sliders).",
        "- Presets are exact codes; on other identities they are that identity's modelled units (see"
        " training/reports/preset_fidelity.md for how far they move the face against each identity's own units).",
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
    if not st.get("constant_terms", False):
        raise SystemExit(f"{a.run}: not a unit-tensor MAE run (no constant terms); retrain with mien_training.mae.train")
    codes = np.asarray(st["identity_codes"], np.float64)
    e_mean, e_std = expression_prior(data.expression_weights[data.split == "train"])
    pr = {"identity_mean": codes.mean(0), "identity_std": codes.std(0), "expression_mean": e_mean,
          "expression_std": e_std}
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
    # presets: exact codes (the expression code is the ARKit weights)
    presets = arkit_presets(data.arkit_names)
    presets.append({"name": "ict_generic", "group": "identity", "factor": "identity",
                    "code": generic_identity_code(model.decoder, data.template_vertices),
                    "description": "the generic (mean) ICT identity: least-squares code of the ICT neutral"})
    metrics = json.loads(a.metrics.read_text()) if a.metrics.exists() else None
    content = BundleContent(
        bundle_id=a.out.name, display_name="ICT multilinear autoencoder",
        template_positions=np.asarray(data.template_vertices, np.float64), triangles=data.triangles, uvs=data.uvs,
        landmarks=data.landmarks, eval_region_vertices=region,
        priors={"identity": (pr["identity_mean"], pr["identity_std"]),
                "expression": (pr["expression_mean"], pr["expression_std"])},
        presets=presets, heightmap=spec.to_manifest(), model_card="",
        component_names={"expression": list(data.arkit_names)},
        factor_descriptions={
            "identity": "identity code: PCA of the training identities' neutral faces (unit variance), the identity mode"
                        " of the multilinear model",
            "expression": "expression code = the 53 ARKit (ICT) unit weights, 0 = neutral; mode 3 of the multilinear"
                          " model with constant terms"})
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
        ai, ae = (np.r_[1.0, wi], np.r_[1.0, we]) if dec.constant_terms else (wi, we)
        x = (mean + basis @ np.einsum("rie,i,e->r", core, ai, ae, optimize=True)).reshape(n, 3)
        out_cases.append({"name": name, "identity": [float(v) for v in wi], "expression": [float(v) for v in we],
                          "vertices": [[float(c) for c in x[i]] for i in idx],
                          "checksum_sum": float(x.sum()), "checksum_abs_sum": float(np.abs(x).sum()),
                          "checksum_weighted": float((x * np.arange(1, 3 * n + 1).reshape(n, 3) / (3 * n)).sum())})
    files = {f: hashlib.sha256((bundle / f).read_bytes()).hexdigest() for f in ("decoder.onnx", "multilinear.bin")}
    doc = {
        "description": "MAE decoder reference: x = mean + U (C x2 [1, identity] x3 [1, expression]) (constant terms)"
                       " evaluated in float64 from the"
                       " bundle's fp16-rounded weights (identical to multilinear.bin); vertices in mm at vertex_indices."
                       " checksum_weighted = sum_k x_flat[k] * (k + 1) / (3 n). Rust and Python must agree < 1e-3 mm.",
        "bundle": "assets/models/ict-mae", "vertex_count": int(n), "tolerance_mm": 1e-3,
        "vertex_indices": [int(i) for i in idx], "sha256": files, "cases": out_cases,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
