"""MediaPipe's face landmark model (ONNX, derived by ``scripts/setup.sh`` into
``third_party/mediapipe/``) run with ONNX Runtime on a face crop.

Input: an RGB crop (H, W, 3) float in [0, 1] (grey: three equal channels), resized bilinearly to
the model's 192x192 input. Output: ``LandmarkPrediction.points`` (468, 3) in the crop's pixels (x
right, y down; z in the same pixel scale, relative depth, smaller toward the camera) and
``face_score``, the sigmoid of the face-presence logit.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..report_files import TRAINING_ROOT

__all__ = ["LandmarkModel", "LandmarkPrediction", "mediapipe_dir"]

INPUT_SIZE = 192


def mediapipe_dir() -> Path:
    """``$MIEN_MEDIAPIPE_DIR`` or the checkout's ``third_party/mediapipe``."""
    env = os.environ.get("MIEN_MEDIAPIPE_DIR")
    return Path(env) if env else TRAINING_ROOT.parent / "third_party" / "mediapipe"


@dataclass(frozen=True)
class LandmarkPrediction:
    points: np.ndarray     # (468, 3) crop pixels
    face_score: float


def _resize_bilinear(img: np.ndarray, size: int) -> np.ndarray:
    h, w = img.shape[:2]
    ys = (np.arange(size) + 0.5) * h / size - 0.5
    xs = (np.arange(size) + 0.5) * w / size - 0.5
    y0 = np.clip(np.floor(ys).astype(int), 0, h - 1)
    x0 = np.clip(np.floor(xs).astype(int), 0, w - 1)
    y1, x1 = np.clip(y0 + 1, 0, h - 1), np.clip(x0 + 1, 0, w - 1)
    fy = np.clip(ys - y0, 0, 1)[:, None, None]
    fx = np.clip(xs - x0, 0, 1)[None, :, None]
    a = img[y0][:, x0] * (1 - fx) + img[y0][:, x1] * fx
    b = img[y1][:, x0] * (1 - fx) + img[y1][:, x1] * fx
    return a * (1 - fy) + b * fy


class LandmarkModel:
    def __init__(self, path: Path | None = None, *, threads: int = 1):
        import onnxruntime as ort

        path = Path(path) if path else mediapipe_dir() / "face_landmark.onnx"
        if not path.exists():
            raise FileNotFoundError(f"{path} missing: run scripts/setup.sh (it derives it from the mediapipe wheel)")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        self.input = self.session.get_inputs()[0].name

    def run(self, crop: np.ndarray) -> LandmarkPrediction:
        img = np.asarray(crop, np.float32)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=-1)
        h, w = img.shape[:2]
        x = _resize_bilinear(img, INPUT_SIZE)[None].astype(np.float32)
        coords, logit = self.session.run(None, {self.input: x})
        pts = coords.reshape(468, 3).astype(np.float64)
        pts[:, 0] *= w / INPUT_SIZE
        pts[:, 1] *= h / INPUT_SIZE
        pts[:, 2] *= w / INPUT_SIZE
        score = float(1.0 / (1.0 + np.exp(-float(np.ravel(logit)[0]))))
        return LandmarkPrediction(points=pts, face_score=score)
