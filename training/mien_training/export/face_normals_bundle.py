"""The face-normals bundle: the trained image→normal pass as ONNX, its manifest and model card.

``assets/models/face-normals/`` (docs/face-normals.md):

* ``face_normals.onnx``: input ``image`` (B, 3, R, R) float32 RGB in [0, 1] (grey: three equal
  channels), the face crop of the crop rule; outputs ``normals`` (B, 3, R, R) unit vectors in the
  camera frame (x right, y up, z toward the viewer) and ``mask`` (B, 1, R, R), the face
  probability. Opset 17, batch norm folded, float16 weights with Casts (ONNX Runtime folds them).
* ``manifest.json``: ``format`` ``"mien-network"``, ``kind`` ``"face_normals"``, the crop rule,
  the graph's inputs and outputs, the face region (the landmarks' face oval, docs/face-normals.md),
  the landmark mapping file.
* ``mediapipe_landmarks.json``: ``landmarks.template_vertices``' mapping (written there by it).
* ``MODEL_CARD.md``: data with credits, settings, the evaluation table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import onnx
import torch
from torch import nn

from ..normals.predict import DEFAULT_INSIDE_MIN_PROBABILITY, DEFAULT_OUTSIDE_MIN_PROBABILITY
from ..normals.real_pairs import CROP_SCALE
from ..normals.train import load_trained
from ..report_files import TRAINING_ROOT, shown_path
from .onnx_export import _export, _name_outputs, _to_fp16_initializers, ort_session, round_weights_fp16

__all__ = ["export_face_normals", "write_face_normals_bundle", "DEFAULT_BUNDLE"]

DEFAULT_BUNDLE = TRAINING_ROOT.parent / "assets" / "models" / "face-normals"


class _NormalGraph(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, image):
        return self.net(image)


def export_face_normals(net, path: Path, *, fp16: bool = True) -> Path:
    """Write the image→normal graph of ``net`` (eval mode) to ``path``."""
    r = net.config.resolution
    if fp16:
        round_weights_fp16(net)
    model = _export(_NormalGraph(net).eval(), (torch.zeros(1, 3, r, r),), input_names=["image"],
                    output_names=["normals", "mask"],
                    dynamic_axes={"image": {0: "batch"}, "normals": {0: "batch"}, "mask": {0: "batch"}})
    _name_outputs(model, {"image": [-1, 3, r, r], "normals": [-1, 3, r, r], "mask": [-1, 1, r, r]})
    if fp16:
        model = _to_fp16_initializers(model)
    model.producer_name = "mien_training"
    onnx.checker.check_model(model)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, path)
    return path


def parity(net, path: Path, *, seed: int = 0) -> float:
    """Largest angle (degrees) between PyTorch's and ONNX Runtime's normals on a random image."""
    r = net.config.resolution
    x = torch.rand(1, 3, r, r, generator=torch.Generator().manual_seed(seed))
    with torch.no_grad():
        n_t, _ = net(x)
    n_o, _ = ort_session(path).run(None, {"image": x.numpy()})
    cos = np.clip(np.sum(n_t.numpy() * n_o, axis=1), -1, 1)
    return float(np.degrees(np.arccos(cos)).max())


YALE_CREDIT = ("Extended Yale Face Database B (research use): A. S. Georghiades, P. N. Belhumeur, D. J. Kriegman, "
               "\"From Few to Many: Illumination Cone Models for Face Recognition under Variable Lighting and Pose\", "
               "IEEE TPAMI 23(6), 2001; K.-C. Lee, J. Ho, D. Kriegman, \"Acquiring Linear Subspaces for Face "
               "Recognition under Variable Lighting\", IEEE TPAMI 27(5), 2005.")


def display_name(train_config: dict) -> str:
    if train_config["variant"] == "cross_modal":
        return f"Face normals from one photo (cross-modal network, {train_config['network']['skip_mode']} skips)"
    return "Face normals from one photo (image-to-normal network with skip connections)"


def model_card(*, report: dict, train_config: dict, export: dict) -> str:
    """MODEL_CARD.md from the evaluation report's JSON (``evaluation.face_normals``), the run's
    training config and the export facts."""
    res = report["results"]

    def row(name: str, shipped: bool) -> str:
        m = res[name]
        under = " | ".join(f"{m[f'percent_under_{t}']:.1f} %" for t in (20, 25, 30))
        label = f"**{name} (this bundle)**" if shipped else name
        return f"| {label} | {m['mean_deg']:.1f} ± {m['std_deg']:.1f} | {under} |"

    net = train_config["network"]
    syn = train_config["synthetic"]
    cross = train_config["variant"] == "cross_modal"
    shipped_row = (("network (cross-modal, deactivable skips)" if net["skip_mode"] == "deactivable"
                    else "network with ordinary skip connections") if cross else "image-to-normal branch alone")
    method = ("image and normal encoders/decoders sharing one latent space, deactivable skip connections from the "
              "image encoder to the normal decoder, the cosine loss (eq. 6.1) and the image L2 loss (eq. 6.2), "
              "one data type per mini-batch" if cross else
              "its image-to-normal branch alone (image encoder, normal decoder, the skip connections between "
              "them, the cosine loss of eq. 6.1); in the ablation below it measured better than the full "
              "cross-modal network trained with the same data and steps, so it is the one shipped")
    lines = [
        f"# {display_name(train_config)}",
        "",
        "Estimates a photo's per-pixel surface normals in the camera frame (x right, y up, z toward the "
        "viewer) from a face crop, with a face probability; the app (`mien normals`) finds the face with "
        "MediaPipe's landmarks and applies the crop rule of `docs/face-normals.md`. Method: thesis "
        "\"Large-scale learning of shape and motion models for the 3D face\" (Fernandez-Abrevaya, 2020), §6.2: "
        f"{method}.",
        "",
        "## Training data",
        "",
        f"* **Real pairs:** the 17 training subjects of the cropped {YALE_CREDIT} Normals by robust "
        "photometric stereo over each subject's ~64 point-light images (`training/reports/face_normals.md` "
        "describes the ground truth and its quality); every point-light image is a training pair. A model "
        "trained on this data carries its research-use terms: check them before commercial use of the weights.",
        f"* **Synthetic pairs:** {syn['pairs']} renders (`mien_training.normals.synthetic`) of heads of the "
        "corpus synthesized from the **ICT Face Model** (ICT-FaceKit, USC Institute for Creative "
        "Technologies, MIT license; https://github.com/ICT-VGL/ICT-FaceKit) — train identities only, expressions and visemes, poses up to 40° yaw, skin tones, "
        "hair, one harsh light or several soft ones, cast shadows, backgrounds, grey or colour, blur, noise and "
        "JPEG artefacts — with exact normals; the last tenth is used only as unpaired normals.",
        "* No image of a validation subject and no test identity was trained on." + (
            "" if cross else " (This variant trains on the pairs only: the unpaired normals are not used.)"),
        "",
        "## Settings",
        "",
        f"* Network: encoders of widths {tuple(net['widths'])} (stem at R/2, four stages of two ResNet blocks), "
        f"latent {net['widths'][-1]} x R/32 x R/32, R = {net['resolution']}; skip mode `{net['skip_mode']}`.",
        f"* {train_config['steps']} steps of batch {train_config['batch']} "
        + ("(paired batches: a normal→normal then an image→normal + image→image iteration; "
           f"{train_config['normals_only_fraction']:.0%} normals-only batches), " if cross else "(image→normal only), ")
        + 
        f"{train_config['real_fraction']:.0%} of paired batches real, Adam, learning rate "
        f"{train_config['learning_rate']:g} cosine-decayed to {train_config['final_learning_rate']:g}, bf16 autocast "
        "on 2 CPU cores, flips, crop jitter and photometric jitter on the real images.",
        f"* Export: ONNX opset 17, float16 weights ({export['bytes'] / 2**20:.1f} MiB); largest angle between "
        f"PyTorch and ONNX Runtime normals on a random input {export['parity_max_deg']:.3f}°.",
        "",
        "## Measured (validation subjects of Yale B, never trained on)",
        "",
        "`python -m mien_training.evaluation.face_normals` (`training/reports/face_normals.md`): mean angular "
        "error ± std over images, % of face pixels under 20°, 25°, 30° (thesis Table 6.1's metrics).",
        "",
        "| method | mean ± std (°) | < 20° | < 25° | < 30° |",
        "|---|---|---|---|---|",
        *(row(n, n == shipped_row) for n in res),
        "",
        "## Limitations",
        "",
        f"* **Goal missed:** the shipped network's mean error ({res[shipped_row]['mean_deg']:.1f}°) is above the "
        "12° goal and above the mean face of these aligned crops (a baseline that exists only because every "
        "Yale B crop has the same framing; a photo in the app has none), though below the landmark-fitted "
        "coarse face and the constant normal.",
        "* Real training and evaluation data are frontal, greyscale, lab photos of 23 people (Yale B); "
        "colour, pose and in-the-wild lighting come only from synthetic renders. Figures on other photos "
        "are not measured.",
        f"* The output is {net['resolution']} x {net['resolution']} over the face crop, upsampled to the photo: "
        "detail finer than about 1/100 of the face is not recovered.",
        "* The ground truth assumes Lambertian skin; its own noise floor is about 3.8° (half the lights against "
        "the other half).",
        "",
    ]
    return "\n".join(lines)


def write_face_normals_bundle(checkpoint: Path, out: Path = DEFAULT_BUNDLE, *, card: str | None = None) -> dict:
    net = load_trained(checkpoint)
    train_config = torch.load(checkpoint, map_location="cpu", weights_only=False)["train"]
    onnx_path = export_face_normals(net, out / "face_normals.onnx")
    worst = parity(net, onnx_path)
    r = net.config.resolution
    manifest = {
        "format": "mien-network",
        "format_version": 1,
        "id": "face-normals",
        "display_name": display_name(train_config),
        "kind": "face_normals",
        "model_card": "MODEL_CARD.md",
        "graph": "face_normals.onnx",
        "input": {"name": "image", "shape": [-1, 3, r, r], "layout": "NCHW", "colour": "RGB",
                  "range": [0.0, 1.0], "grey": "three equal channels"},
        "outputs": {"normals": {"shape": [-1, 3, r, r], "frame": "camera: x right, y up, z toward the viewer",
                                "unit": True},
                    "mask": {"shape": [-1, 1, r, r], "meaning": "face probability", "threshold": 0.5}},
        "crop": {"landmarks": "mediapipe_landmarks.json", "rule": "square bounding box of the 468 landmarks' (x, y), "
                 "side scaled about its centre", "scale": CROP_SCALE, "resolution": r},
        "face_region": {"polygon": "face_oval", "inside_min_probability": DEFAULT_INSIDE_MIN_PROBABILITY,
                        "outside_min_probability": DEFAULT_OUTSIDE_MIN_PROBABILITY},
        "landmark_mapping": "mediapipe_landmarks.json",
        "skip_mode": net.config.skip_mode,
        "variant": train_config["variant"],
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    if card is not None:
        (out / "MODEL_CARD.md").write_text(card)
    size = onnx_path.stat().st_size
    return {"onnx": shown_path(onnx_path), "bytes": size, "parity_max_deg": worst}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Export the trained face-normal network as a bundle.")
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--out", type=Path, default=DEFAULT_BUNDLE)
    ap.add_argument("--report", type=Path, default=TRAINING_ROOT / "reports" / "face_normals.json",
                    help="the evaluation's JSON, for the model card")
    a = ap.parse_args(argv)
    facts = write_face_normals_bundle(a.checkpoint, a.out)
    if a.report.exists():
        state = torch.load(a.checkpoint, map_location="cpu", weights_only=False)
        card = model_card(report=json.loads(a.report.read_text()), train_config=state["train"], export=facts)
        (a.out / "MODEL_CARD.md").write_text(card)
    print(json.dumps(facts, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
