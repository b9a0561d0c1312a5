"""A photo's normal map from a trained network, through the app's crop (docs/face-normals.md).

Objective: photo (H, W) grey or (H, W, 3) RGB in [0, 1] → normals (H, W, 3) in the camera frame
(x right, y up, z toward the viewer; 0 where the network's crop does not reach) and the face
probability (H, W). Steps: MediaPipe landmarks on the photo taken as the face crop (padded to a
square), the crop rule's square, bilinear resampling to R x R, the network's image→normal pass,
and the inverse resampling back to the photo (bilinear, renormalised).

This is the Python twin of what ``mien normals`` does for a tight crop; the evaluation uses it so
that every network variant is scored through the same crop as the user gets.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..landmarks.mediapipe_onnx import LandmarkModel
from .real_pairs import CropBox, crop_resample, subject_crop
from .train import load_trained

__all__ = ["NetworkPredictor", "PhotoNormals", "paste_back"]


@dataclass(frozen=True)
class PhotoNormals:
    normals: np.ndarray    # (H, W, 3)
    face: np.ndarray       # (H, W) face probability, 0 outside the crop
    box: CropBox


def paste_back(crop: np.ndarray, box: CropBox, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Resample an (R, R, C) crop back onto an (H, W) photo: (H, W, C) values and (H, W) bool
    coverage (pixel centres inside the crop)."""
    r = crop.shape[0]
    h, w = shape
    cx = (np.arange(w) + 0.5 - box.left) * r / box.side - 0.5
    cy = (np.arange(h) + 0.5 - box.top) * r / box.side - 0.5
    inside = ((cy >= -0.5) & (cy <= r - 0.5))[:, None] & ((cx >= -0.5) & (cx <= r - 0.5))[None, :]
    x0 = np.clip(np.floor(cx).astype(int), 0, r - 1)
    y0 = np.clip(np.floor(cy).astype(int), 0, r - 1)
    x1, y1 = np.clip(x0 + 1, 0, r - 1), np.clip(y0 + 1, 0, r - 1)
    fx = np.clip(cx - np.floor(cx), 0, 1)[None, :, None]
    fy = np.clip(cy - np.floor(cy), 0, 1)[:, None, None]
    a = crop[y0][:, x0] * (1 - fx) + crop[y0][:, x1] * fx
    b = crop[y1][:, x0] * (1 - fx) + crop[y1][:, x1] * fx
    out = a * (1 - fy) + b * fy
    return np.where(inside[..., None], out, 0), inside


class NetworkPredictor:
    """A trained network (``final.pt``) behind the crop rule."""

    def __init__(self, checkpoint: Path, *, landmarks: LandmarkModel | None = None, threads: int = 2):
        torch.set_num_threads(threads)
        self.net = load_trained(checkpoint)
        self.landmarks = landmarks or LandmarkModel()
        self.resolution = self.net.config.resolution

    def __call__(self, photo: np.ndarray) -> PhotoNormals:
        img = np.asarray(photo, np.float64)
        rgb = img if img.ndim == 3 else np.repeat(img[..., None], 3, axis=-1)
        box, _ = subject_crop(rgb, self.landmarks)
        crop = np.clip(crop_resample(rgb, box, self.resolution), 0, 1)
        x = torch.from_numpy(crop.astype(np.float32)).permute(2, 0, 1)[None]
        with torch.no_grad():
            n, face = self.net(x)
        n_c = n[0].permute(1, 2, 0).numpy().astype(np.float64)
        f_c = face[0, 0].numpy().astype(np.float64)[..., None]
        both, inside = paste_back(np.concatenate([n_c, f_c], axis=-1), box, rgb.shape[:2])
        nrm = both[..., :3]
        nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-9)
        nrm = np.where(inside[..., None], nrm, 0)
        return PhotoNormals(normals=nrm.astype(np.float32), face=np.where(inside, both[..., 3], 0).astype(np.float32),
                            box=box)
