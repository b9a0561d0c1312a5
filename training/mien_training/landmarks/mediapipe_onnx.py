"""MediaPipe's face landmark model (ONNX, derived by ``scripts/setup.sh`` into
``third_party/mediapipe/``) run with ONNX Runtime on a face crop.

``run``: an RGB crop (H, W, 3) float in [0, 1] (grey: three equal channels), resized bilinearly
to the model's 192x192 input. Output: ``LandmarkPrediction.points`` (468, 3) in the crop's pixels
(x right, y down; z in the same pixel scale, relative depth, smaller toward the camera) and
``face_score``, the sigmoid of the face-presence logit.

``run_tight_crop``: what ``mien-photo`` does for a photo in which the detector finds no face
(crates/mien-photo/src/landmarks.rs): the region of interest is the whole photo (centred square,
side = its longer side x 1.5, no rotation), then the model runs again on the region its first
landmarks give (rotation from landmark 33 to 263, the bounding square of all points in that
rotated frame x 1.5). Regions are sampled bilinearly with the border replicated.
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


ROI_SCALE = 1.5
EYE_OUTER_IMAGE_LEFT, EYE_OUTER_IMAGE_RIGHT = 33, 263


def _sample_roi(img: np.ndarray, centre, size: float, rotation: float) -> np.ndarray:
    """(192, 192, 3) bilinear samples of the rotated square ROI, border replicated."""
    h, w = img.shape[:2]
    c, s = np.cos(rotation), np.sin(rotation)
    u = ((np.arange(INPUT_SIZE) + 0.5) / INPUT_SIZE - 0.5) * size
    uu, vv = np.meshgrid(u, u)
    x = centre[0] + c * uu - s * vv - 0.5
    y = centre[1] + s * uu + c * vv - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]

    def at(yy, xx):
        return img[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)]

    top = at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx
    bot = at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bot * fy


def _roi_of_points(points: np.ndarray, scale: float) -> tuple[np.ndarray, float, float]:
    eyes = points[EYE_OUTER_IMAGE_RIGHT, :2] - points[EYE_OUTER_IMAGE_LEFT, :2]
    rot = float(np.arctan2(eyes[1], eyes[0]))
    c, s = np.cos(rot), np.sin(rot)
    local = np.stack([c * points[:, 0] + s * points[:, 1], -s * points[:, 0] + c * points[:, 1]], axis=1)
    lo, hi = local.min(axis=0), local.max(axis=0)
    mid = (lo + hi) / 2
    side = float((hi - lo).max())
    return np.array([c * mid[0] - s * mid[1], s * mid[0] + c * mid[1]]), side * scale, rot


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

    def run_roi(self, image: np.ndarray, centre, size: float, rotation: float) -> LandmarkPrediction:
        """The model on a rotated square region of ``image``; points in ``image`` pixels."""
        img = np.asarray(image, np.float32)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=-1)
        x = _sample_roi(img, centre, size, rotation)[None].astype(np.float32)
        coords, logit = self.session.run(None, {self.input: x})
        q = coords.reshape(468, 3).astype(np.float64) / INPUT_SIZE
        c, s = np.cos(rotation), np.sin(rotation)
        du, dv = (q[:, 0] - 0.5) * size, (q[:, 1] - 0.5) * size
        pts = np.stack([centre[0] + c * du - s * dv, centre[1] + s * du + c * dv, q[:, 2] * size], axis=1)
        score = float(1.0 / (1.0 + np.exp(-float(np.ravel(logit)[0]))))
        return LandmarkPrediction(points=pts, face_score=score)

    def run_tight_crop(self, image: np.ndarray, *, min_score: float = 0.5) -> LandmarkPrediction:
        """The landmarks of a photo that is itself the face crop, refined once (module doc)."""
        h, w = np.asarray(image).shape[:2]
        first = self.run_roi(image, (w / 2, h / 2), max(w, h) * ROI_SCALE, 0.0)
        if first.face_score < min_score:
            return first
        second = self.run_roi(image, *_roi_of_points(first.points, ROI_SCALE))
        return second if second.face_score >= min_score else first
