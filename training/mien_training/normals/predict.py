"""A photo's normal map from a trained network, through the app's crop (docs/face-normals.md).

Objective: photo (H, W) grey or (H, W, 3) RGB in [0, 1] → normals (H, W, 3) in the camera frame
(x right, y up, z toward the viewer; 0 where the network's crop does not reach) and the face
probability (H, W). Steps: MediaPipe landmarks on the photo taken as the face crop (padded to a
square), the crop rule's square, bilinear resampling to R x R, the network's image→normal pass,
and the inverse resampling back to the photo (bilinear, renormalised).

This is the Python twin of what ``mien normals`` does for a tight crop; the evaluation uses it so
that every network variant is scored through the same crop as the user gets.

``BundlePredictor`` is the same for a shipped bundle (``assets/models/face-normals/``: its ONNX graph
with ONNX Runtime, its manifest's crop and ``face_region``), with the face region of
``crates/mien-photo/src/normal_net.rs``: a pixel inside the crop is face when its mask probability reaches
``inside_min_probability`` where its centre lies inside the filled polygon of the landmarks' face oval
(``FACE_OVAL``, even-odd rule), ``outside_min_probability`` elsewhere (None: never); ``"polygon": "none"``
is the empty polygon (the network's mask alone).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..landmarks.mediapipe_onnx import LandmarkModel
from .real_pairs import CropBox, crop_resample, subject_crop
from .train import load_trained

__all__ = ["NetworkPredictor", "PhotoNormals", "paste_back", "FACE_OVAL", "DEFAULT_INSIDE_MIN_PROBABILITY",
           "DEFAULT_OUTSIDE_MIN_PROBABILITY",
           "polygon_mask", "BundleNormals", "BundlePredictor"]

FACE_OVAL = (10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377, 152,
             148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109)
"""The 36 face-oval landmarks in order around the face: the loop of ``FACEMESH_FACE_OVAL`` in MediaPipe's
face-mesh topology (``mediapipe/python/solutions/face_mesh_connections.py``); ``normal_net.rs``'s
``FACE_OVAL``."""

DEFAULT_INSIDE_MIN_PROBABILITY = 0.0
DEFAULT_OUTSIDE_MIN_PROBABILITY = 0.5
"""``normal_net.rs``'s defaults: the thresholds inside and outside the oval when the manifest's
``face_region`` does not say."""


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


def polygon_mask(polygon: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: pixels whose centre lies inside ``polygon`` ((K, 2) photo pixels, x right, y down,
    closed implicitly), by the even-odd rule (``normal_net.rs``'s ``polygon_mask``)."""
    h, w = shape
    p = np.asarray(polygon, np.float64)
    if len(p) < 3 or not np.isfinite(p).all():
        return np.zeros((h, w), bool)
    a, b = p, np.roll(p, -1, axis=0)
    y = np.arange(h)[:, None] + 0.5                                  # (H, 1) row centres
    crosses = (a[None, :, 1] <= y) != (b[None, :, 1] <= y)           # (H, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (b[None, :, 1] - a[None, :, 1])
    x = np.arange(w) + 0.5
    left_of = crosses[:, :, None] & (xc[:, :, None] <= x[None, None, :])   # crossings at or left of the centre
    return (left_of.sum(axis=1) % 2) == 1


@dataclass(frozen=True)
class BundleNormals:
    normals: np.ndarray    # (H, W, 3), (0, 0, 0) outside the face region
    mask: np.ndarray       # (H, W) bool, the face region
    face: np.ndarray       # (H, W) the network's face probability, 0 outside the crop
    box: CropBox
    landmarks: np.ndarray  # (468, 3) photo pixels


class BundlePredictor:
    """A shipped face-normal bundle (manifest + ONNX graph) behind the crop rule and the face region."""

    def __init__(self, bundle: Path, *, landmarks: LandmarkModel | None = None, threads: int = 1):
        import json

        import onnxruntime as ort

        bundle = Path(bundle)
        manifest = json.loads((bundle / "manifest.json").read_text())
        self.resolution = int(manifest["crop"]["resolution"])
        self.scale = float(manifest["crop"]["scale"])
        region = manifest.get("face_region", {})
        self.polygon = region.get("polygon", "face_oval")
        threshold = float(manifest.get("outputs", {}).get("mask", {}).get("threshold", 0.5))
        self.inside_min_probability = float(region.get("inside_min_probability", DEFAULT_INSIDE_MIN_PROBABILITY))
        self.outside_min_probability = region.get(
            "outside_min_probability", threshold if self.polygon == "none" else DEFAULT_OUTSIDE_MIN_PROBABILITY)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        self.session = ort.InferenceSession(str(bundle / manifest["graph"]), opts, providers=["CPUExecutionProvider"])
        self.input = manifest.get("input", {}).get("name", "image")
        self.landmarks = landmarks or LandmarkModel()

    def __call__(self, photo: np.ndarray) -> BundleNormals:
        from .synthetic import face_crop_box

        img = np.asarray(photo, np.float64)
        rgb = img if img.ndim == 3 else np.repeat(img[..., None], 3, axis=-1)
        points = self.landmarks.run_tight_crop(rgb).points
        box = CropBox(*face_crop_box(points[:, :2], scale=self.scale))
        crop = np.clip(crop_resample(rgb, box, self.resolution), 0, 1)
        x = crop.astype(np.float32).transpose(2, 0, 1)[None]
        outs = dict(zip([o.name for o in self.session.get_outputs()], self.session.run(None, {self.input: x})))
        n_c = outs["normals"][0].transpose(1, 2, 0).astype(np.float64)
        f_c = outs["mask"][0, 0].astype(np.float64)[..., None]
        both, inside = paste_back(np.concatenate([n_c, f_c], axis=-1), box, rgb.shape[:2])
        nrm = both[..., :3]
        length = np.linalg.norm(nrm, axis=-1, keepdims=True)
        nrm = nrm / np.maximum(length, 1e-9)
        face = np.where(inside, both[..., 3], 0)
        oval = (polygon_mask(points[list(FACE_OVAL), :2], rgb.shape[:2]) if self.polygon == "face_oval"
                else np.zeros(rgb.shape[:2], bool))
        outside = self.outside_min_probability
        mask = np.where(oval, face >= self.inside_min_probability,
                        (face >= outside) if outside is not None else False)
        mask &= inside & (length[..., 0] > 1e-6)
        return BundleNormals(normals=np.where(mask[..., None], nrm, 0).astype(np.float32), mask=mask,
                             face=face.astype(np.float32), box=box, landmarks=points)
