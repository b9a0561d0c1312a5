"""The face-normals bundle: the trained image→normal pass as ONNX, its manifest and model card.

``assets/models/face-normals/`` (docs/face-normals.md):

* ``face_normals.onnx``: input ``image`` (B, 3, R, R) float32 RGB in [0, 1] (grey: three equal
  channels), the face crop of the crop rule; outputs ``normals`` (B, 3, R, R) unit vectors in the
  camera frame (x right, y up, z toward the viewer) and ``mask`` (B, 1, R, R), the face
  probability. Opset 17, batch norm folded, float16 weights with Casts (ONNX Runtime folds them).
* ``manifest.json``: ``format`` ``"mien-network"``, ``kind`` ``"face_normals"``, the crop rule,
  the graph's inputs and outputs, the landmark mapping file.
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


def write_face_normals_bundle(checkpoint: Path, out: Path = DEFAULT_BUNDLE, *, card: str | None = None) -> dict:
    net = load_trained(checkpoint)
    onnx_path = export_face_normals(net, out / "face_normals.onnx")
    worst = parity(net, onnx_path)
    r = net.config.resolution
    manifest = {
        "format": "mien-network",
        "format_version": 1,
        "id": "face-normals",
        "display_name": "Face normals from one photo (cross-modal, deactivable skips)",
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
        "landmark_mapping": "mediapipe_landmarks.json",
        "skip_mode": net.config.skip_mode,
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
    a = ap.parse_args(argv)
    print(json.dumps(write_face_normals_bundle(a.checkpoint, a.out), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
