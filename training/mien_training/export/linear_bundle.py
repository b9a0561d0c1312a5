"""Export the additive ICT model as the bundle ``assets/models/ict-linear`` (docs/bundle-format.md).

    python -m mien_training.export.linear_bundle [--out assets/models/ict-linear] [--d-id 100]

The model every learned bundle is compared against, and the one whose rig is exactly ARKit:
x = mean + A w_id + sum_j b_j D_j, with A the identity PCA of the corpus' training identities'
neutral faces (unit-variance codes; the same identity mode as ``ict-mae``, so identity codes
mean the same face in both) and D_j the 53 generic ICT blendshapes (``Corpus.arkit_units``,
corpus frame); b = the ARKit weights. Written in the multilinear bundle form with constant
terms and zero interactions (``mae.unit_tensor.fit_additive``; rank d_id + 53, exact), so the
editor's native decoder and ONNX Runtime both run it. No encoder. Closed form: seconds.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from .. import TRAINING_ROOT
from ..mae.corpus_adapter import load_mae_data
from ..mae.unit_tensor import fit_additive
from .bundle import BundleContent, write_bundle
from .onnx_export import ort_session, round_weights_fp16
from ..corpus.presets import arkit_presets, expression_prior
from .presets import generic_identity_code

REPO = TRAINING_ROOT.parent


def training_neutrals(data) -> tuple[np.ndarray, np.ndarray]:
    """(identity ids (K,), neutral faces (K, n, 3) mm) of the training identities (label 0 samples)."""
    rows = np.nonzero((data.split == "train") & (data.expression == 0))[0]
    ids, first = np.unique(data.identity[rows], return_index=True)
    return ids, np.asarray(data.vertices[rows[first]], np.float64)


def model_card(*, d_id: int, n_ids: int, checks: dict, sizes: dict) -> str:
    return "\n".join([
        "# ICT additive model (ict-linear)",
        "",
        f"The additive ICT face model x = mean + A w_id + sum_j b_j D_j: identity {d_id} (PCA of the neutral faces of"
        f" {n_ids} corpus training identities, unit-variance codes, the same identity space as ict-mae) and the 53 ICT"
        " blendshapes at their ARKit names (b = the ARKit weights, 0 = neutral). Its rig is exactly ARKit: every ARKit"
        " preset is its ICT blendshape at weight 1. It is the reference the learned bundles are compared against.",
        "",
        "## Data",
        "",
        "The **ICT Face Model** (ICT-FaceKit, USC Institute for Creative Technologies, MIT license;"
        " https://github.com/ICT-VGL/ICT-FaceKit): its generic blendshapes (face area, 9409 vertices, mm, in the corpus"
        " frame) and the neutral faces of the synthetic corpus identities (ICT identity weights ~ N(0, I),"
        " `mien_training.corpus`). No scans of real people were used.",
        "",
        "## Construction",
        "",
        "- closed form (`python -m mien_training.export.linear_bundle`, seconds): `mae.unit_tensor.fit_additive`, stored as"
        f" a multilinear core with constant terms and zero interactions (rank {d_id + 53}, exact);",
        "- priors: identity N(mean, std) of the training identities' codes; expression mean 0, std = each unit's largest"
        " training weight / 3 (a slider's +-3 sigma spans the training data's range);",
        "- presets: neutral, the six emotions at the corpus' apex recipe, 14 visemes, 53 ARKit units at weight 1, and"
        " `ict_generic` (the generic ICT identity).",
        "",
        "## Export checks",
        "",
        f"- fp16 weights vs fp32 (512 codes from the prior): max vertex error {checks['fp16_vs_fp32_decoder_max_mm']:.4f} mm;",
        f"- ONNX Runtime vs PyTorch: max abs error {checks['ort_decoder_max_mm']:.2e} mm;",
        "- files: " + ", ".join(f"{k} {v / 1048576:.1f} MiB" for k, v in sizes.items()) + ".",
        "",
        "Preset and slider measurements against the ICT data: `python -m mien_training.evaluation.preset_fidelity"
        " --cards` writes them into this card (below) and training/reports/preset_fidelity.md.",
        "",
        "## Limitations",
        "",
        "- The expressions do not depend on the identity (plain blendshapes): on faces far from the generic ICT face they"
        " are the generic deltas; ict-mae models that dependence.",
        "- Face area only: no eyes, teeth or mouth interior; identities bounded by the 100 ICT identity modes.",
        "- The expression prior is N(0, (largest weight / 3)^2) per unit, both signs: *Randomize* on the expression factor"
        " gives a random signed mix of all 53 units, not a plausible expression.",
    ]) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=REPO / "assets" / "models" / "ict-linear")
    p.add_argument("--d-id", type=int, default=100)
    p.add_argument("--small", action="store_true", help="the small test corpus")
    a = p.parse_args(argv)
    torch.set_num_threads(2)
    t0 = time.time()
    data = load_mae_data(small=a.small)
    ids, neutral = training_neutrals(data)
    d_id = min(a.d_id, len(ids) - 1)
    um = fit_additive(neutral, np.asarray(data.arkit_units, np.float64), ids, d_id=d_id)
    dec32 = um.decoder
    dec = round_weights_fp16(copy.deepcopy(dec32))
    e_mean, e_std = expression_prior(data.expression_weights[data.split == "train"])
    codes = um.identity_codes
    presets = arkit_presets(data.arkit_names)
    presets.append({"name": "ict_generic", "group": "identity", "factor": "identity",
                    "code": generic_identity_code(dec, data.template_vertices),
                    "description": "the generic (mean) ICT identity: least-squares code of the ICT neutral"})
    content = BundleContent(
        bundle_id=a.out.name, display_name="ICT additive model (ARKit rig)",
        template_positions=np.asarray(data.template_vertices, np.float64), triangles=data.triangles, uvs=data.uvs,
        landmarks=data.landmarks, eval_region_vertices=int(data.eval_vertices),
        priors={"identity": (codes.mean(0), codes.std(0)), "expression": (e_mean, e_std)},
        presets=presets, heightmap=None, model_card="", kind="linear",
        component_names={"expression": list(data.arkit_names)},
        factor_descriptions={"identity": "identity code: PCA of the training identities' neutral faces (unit variance)",
                             "expression": "the 53 ARKit (ICT) blendshape weights, 0 = neutral"})
    write_bundle(a.out, decoder=dec, encoder=None, content=content)
    rng = np.random.default_rng(0)
    wi = torch.as_tensor(codes.mean(0) + rng.standard_normal((512, dec.d_id)) * codes.std(0), dtype=torch.float32)
    we = torch.as_tensor(rng.standard_normal((512, dec.d_exp)) * e_std, dtype=torch.float32)
    with torch.no_grad():
        v32, v16 = dec32(wi, we).double(), dec(wi, we).double()
    checks = {"fp16_vs_fp32_decoder_max_mm": float(torch.linalg.norm(v32 - v16, dim=-1).max())}
    y = ort_session(a.out / "decoder.onnx").run(None, {"identity": wi.numpy(), "expression": we.numpy()})[0]
    checks["ort_decoder_max_mm"] = float(np.abs(y - v16.numpy()).max())
    sizes = {f.name: f.stat().st_size for f in sorted(a.out.iterdir())}
    (a.out / "MODEL_CARD.md").write_text(model_card(d_id=d_id, n_ids=len(ids), checks=checks, sizes=sizes))
    print(json.dumps({"checks": checks, "sizes": sizes, "seconds": round(time.time() - t0, 1)}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
