"""Yale B image/normal pairs cropped as the app crops a photo, for training and evaluation.

Objective: the network sees every face through one crop rule (docs/face-normals.md): MediaPipe's
468 landmarks (``landmarks.mediapipe_onnx``) on the photo, the square ``face_crop_box`` of their
(x, y) scaled by ``crop_scale``, resampled to R x R. On a Yale B crop the detector has nothing to
add (the picture is the face), so the landmarks run on the whole picture, refined once, as the app
does for a tight crop (``LandmarkModel.run_tight_crop``). One crop per subject (its frontal-light image ``A+000E+00``) serves all
its lights, since the pose is fixed.

Output ``PairArrays`` (``synthetic_cache``): image (n, R, R, 3) uint8 (grey in three channels),
normals (n, R, R, 3) int8 (round(127·n); 0 outside the mask and the picture), mask (n, R, R) bool,
identity (n,) int32 = the subject's number.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..landmarks.mediapipe_onnx import LandmarkModel
from .dataset import YaleNormalsDataset
from .split import TRAIN_SUBJECTS, VALIDATION_SUBJECTS
from .synthetic import face_crop_box
from ..report_files import TRAINING_ROOT
from .synthetic_cache import PairArrays

__all__ = ["CropBox", "subject_crop", "crop_resample", "yaleb_pairs", "yaleb_training_pairs",
           "yaleb_validation_pairs", "cached_yaleb_pairs"]

CROP_SCALE = 1.1
DEFAULT_CACHE = TRAINING_ROOT / "runs" / "normals" / "yaleb_pairs"


@dataclass(frozen=True)
class CropBox:
    left: float
    top: float
    side: float


def subject_crop(image: np.ndarray, model: LandmarkModel, *, scale: float = CROP_SCALE) -> tuple[CropBox, float]:
    """The crop box of a grey (H, W) or RGB photo that is itself the face crop (the app's
    whole-image landmarks, refined once: ``LandmarkModel.run_tight_crop``) and the face score."""
    rgb = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=-1)
    pred = model.run_tight_crop(rgb)
    left, top, side = face_crop_box(pred.points[:, :2], scale=scale)
    return CropBox(left, top, side), pred.face_score


def crop_resample(array: np.ndarray, box: CropBox, resolution: int, *, order: int = 1) -> np.ndarray:
    """(H, W[, C]) → (R, R[, C]) samples of ``array`` at the crop's pixel centres (bilinear with
    ``order`` 1, nearest with 0); 0 outside the picture."""
    h, w = array.shape[:2]
    c = (np.arange(resolution) + 0.5) * box.side / resolution
    xs = box.left + c - 0.5
    ys = box.top + c - 0.5
    if order == 0:
        xi, yi = np.round(xs).astype(int), np.round(ys).astype(int)
        ok = ((xi >= 0) & (xi < w))[None, :] & ((yi >= 0) & (yi < h))[:, None]
        out = array[np.clip(yi, 0, h - 1)][:, np.clip(xi, 0, w - 1)]
        return np.where(ok if out.ndim == 2 else ok[..., None], out, 0)
    x0, y0 = np.floor(xs).astype(int), np.floor(ys).astype(int)
    fx, fy = xs - x0, ys - y0
    out = 0
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            yy, xx = y0 + dy, x0 + dx
            ok = ((xx >= 0) & (xx < w))[None, :] & ((yy >= 0) & (yy < h))[:, None]
            v = array[np.clip(yy, 0, h - 1)][:, np.clip(xx, 0, w - 1)].astype(np.float64)
            wgt = (wy[:, None] * wx[None, :]) * ok
            out = out + v * (wgt if v.ndim == 2 else wgt[..., None])
    return out


def yaleb_pairs(subjects, *, resolution: int, model: LandmarkModel | None = None) -> PairArrays:
    """Every point-light image of ``subjects`` as a cropped pair (see the module doc)."""
    model = model or LandmarkModel()
    data = YaleNormalsDataset(tuple(subjects))
    boxes: dict[str, CropBox] = {}
    out = {"image": [], "normals": [], "mask": [], "identity": []}
    for item in data.items:
        if item.subject not in boxes:
            frontal = [i for i in data.items if i.subject == item.subject and i.light_id == "A+000E+00"]
            ref = frontal[0] if frontal else item
            from .yaleb import load_image

            boxes[item.subject], _ = subject_crop(load_image(ref.path), model)
    for k in range(len(data)):
        pair = data[k]
        box = boxes[pair.subject]
        img = np.clip(crop_resample(pair.image, box, resolution), 0, 1)
        valid = crop_resample(pair.mask.astype(np.float64), box, resolution) > 0.99
        nrm = crop_resample(pair.normals.astype(np.float64), box, resolution)
        nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-9)
        nrm = np.where(valid[..., None], nrm, 0)
        out["image"].append(np.repeat(np.round(img * 255).astype(np.uint8)[..., None], 3, axis=-1))
        out["normals"].append(np.round(nrm * 127).astype(np.int8))
        out["mask"].append(valid)
        out["identity"].append(int(pair.subject[-2:]))
    return PairArrays(*(np.stack(out[k]) for k in ("image", "normals", "mask", "identity")))


def cached_yaleb_pairs(subjects, *, resolution: int, cache_dir: Path = DEFAULT_CACHE) -> PairArrays:
    """``yaleb_pairs``, kept in ``cache_dir`` under a key of the subjects, the resolution and the
    sources of this module, the photometric stereo and the crop rule."""
    here = Path(__file__).parent
    src = b"".join((here / f).read_bytes() for f in ("real_pairs.py", "photometric_stereo.py", "synthetic.py"))
    key = hashlib.sha1(repr((tuple(subjects), resolution, CROP_SCALE)).encode() + src).hexdigest()[:12]
    path = Path(cache_dir) / f"yaleb_pairs_{resolution}_{key}.npz"
    if path.exists():
        with np.load(path) as z:
            return PairArrays(z["image"], z["normals"], z["mask"], z["identity"])
    pairs = yaleb_pairs(subjects, resolution=resolution)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, image=pairs.image, normals=pairs.normals, mask=pairs.mask, identity=pairs.identity)
    os.replace(tmp, path)
    return pairs


def yaleb_training_pairs(*, resolution: int) -> PairArrays:
    return cached_yaleb_pairs(TRAIN_SUBJECTS, resolution=resolution)


def yaleb_validation_pairs(*, resolution: int) -> PairArrays:
    return cached_yaleb_pairs(VALIDATION_SUBJECTS, resolution=resolution)
