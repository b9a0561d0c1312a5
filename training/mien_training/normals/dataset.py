"""The paired real data set: Yale B images with their photometric-stereo normal maps.

Objective: for a list of subjects, every (image, light) of those subjects with the subject's ground truth:

* ``image`` float32 (H, W) = (192, 168) in [0, 1] (grey level / 255, row 0 at the top);
* ``light_id`` (``A+035E-20``) and ``light`` (3,) unit direction in the camera frame (x to the image's
  right, y up in the image, z toward the viewer);
* ``normals`` float32 (H, W, 3), unit, in the same camera frame (y up although rows grow downward);
* ``mask`` bool (H, W): where the photometric stereo is trusted (``PhotometricStereoResult.mask``).

The normals are the same for all images of a subject (fixed pose): photometric stereo over all of the
subject's point-light images (``photometric_stereo``), cached per subject in
``training/runs/normals/yaleb_ps/<subject>.npz`` (float16 normals/albedo/residual, the mask, the gains;
about 0.3 MB each). A cache holds the key of its photometric-stereo config (with ``PS_VERSION``) and of
the input file names and sizes; one with another key is recomputed, so stale results are not used.

The ambient image (no point light) is not an item by default (``include_ambient``); it is subtracted
before photometric stereo where it has the cropped size (subjects 01-10; for the others the release ships
the uncropped 640x480 ambient frame, which is not used).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .. import TRAINING_ROOT
from .photometric_stereo import PhotometricStereoConfig, PhotometricStereoResult, photometric_stereo
from .yaleb import IMAGE_SHAPE, YaleImage, default_yaleb_path, list_images, load_image

__all__ = ["DEFAULT_PS_CACHE", "NormalPair", "subject_key", "subject_stack", "load_or_compute_ps",
           "YaleNormalsDataset"]

DEFAULT_PS_CACHE = TRAINING_ROOT / "runs" / "normals" / "yaleb_ps"


class NormalPair(NamedTuple):
    """One item: image (H, W) float32 in [0, 1], light id, normals (H, W, 3) float32, mask (H, W) bool,
    plus subject and light (3,)."""

    image: np.ndarray
    light_id: str
    normals: np.ndarray
    mask: np.ndarray
    subject: str
    light: np.ndarray | None


def subject_key(subject: str, root: Path, config: PhotometricStereoConfig, images: list[YaleImage] | None = None) -> str:
    """Cache key: the config's key and the subject's input files (names and sizes)."""
    ims = images if images is not None else list_images(subject, root, include_ambient=True)
    files = ";".join(f"{i.path.name}:{i.path.stat().st_size}" for i in ims)
    return config.key() + "-" + hashlib.sha256(files.encode()).hexdigest()[:8]


def subject_stack(subject: str, root: Path | None = None, *, images: list[YaleImage] | None = None):
    """The subject's point-light images (K, H, W) in [0, 1], lights (K, 3) and the cropped ambient image
    (H, W) or None; ``images`` restricts to a subset (point-light ones are used)."""
    root = Path(root) if root is not None else default_yaleb_path()
    all_ims = list_images(subject, root, include_ambient=True)
    pts = [i for i in (images if images is not None else all_ims) if not i.is_ambient]
    X = np.stack([load_image(i.path) for i in pts])
    L = np.stack([i.light for i in pts])
    amb = None
    for i in all_ims:
        if i.is_ambient:
            a = load_image(i.path)
            amb = a if a.shape == IMAGE_SHAPE else None
    return X, L, amb


def load_or_compute_ps(subject: str, root: Path | None = None, *, config: PhotometricStereoConfig | None = None,
                       cache_dir: Path | None = DEFAULT_PS_CACHE) -> PhotometricStereoResult:
    """The subject's photometric stereo over all its point-light images, from the cache when its key
    matches, else computed (and written when ``cache_dir`` is not None). Normals are renormalised after
    the float16 round trip."""
    root = Path(root) if root is not None else default_yaleb_path()
    cfg = config or PhotometricStereoConfig()
    ims = list_images(subject, root, include_ambient=True)
    key = subject_key(subject, root, cfg, ims)
    path = Path(cache_dir) / f"{subject}.npz" if cache_dir is not None else None
    if path is not None and path.is_file():
        with np.load(path) as z:
            if str(z["key"]) == key:
                n = z["normals"].astype(np.float32)
                n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
                return PhotometricStereoResult(normals=n, albedo=z["albedo"].astype(np.float32), mask=z["mask"],
                                               residual=z["residual"].astype(np.float32),
                                               lights_used=z["lights_used"], gains=z["gains"])
    X, L, amb = subject_stack(subject, root)
    res = photometric_stereo(X, L, ambient=amb, config=cfg)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, key=np.array(key), normals=res.normals.astype(np.float16),
                            albedo=res.albedo.astype(np.float16), mask=res.mask,
                            residual=res.residual.astype(np.float16), lights_used=res.lights_used, gains=res.gains)
        tmp.replace(path)
    return res


@dataclass
class YaleNormalsDataset:
    """Map-style data set over ``subjects`` (``len``, ``[i]`` -> ``NormalPair``; usable as a torch Dataset).
    Items are in subject order, then file-name order of the lights. Images are read on access; each
    subject's ground truth once (then kept)."""

    subjects: tuple[str, ...]
    root: Path | None = None
    config: PhotometricStereoConfig | None = None
    cache_dir: Path | None = DEFAULT_PS_CACHE
    include_ambient: bool = False

    def __post_init__(self) -> None:
        self.root = Path(self.root) if self.root is not None else default_yaleb_path()
        self.config = self.config or PhotometricStereoConfig()
        self.items: list[YaleImage] = [i for s in self.subjects
                                       for i in list_images(s, self.root, include_ambient=self.include_ambient)]
        self._gt: dict[str, PhotometricStereoResult] = {}

    def __len__(self) -> int:
        return len(self.items)

    def ground_truth(self, subject: str) -> PhotometricStereoResult:
        if subject not in self._gt:
            self._gt[subject] = load_or_compute_ps(subject, self.root, config=self.config, cache_dir=self.cache_dir)
        return self._gt[subject]

    def __getitem__(self, index: int) -> NormalPair:
        im = self.items[index]
        gt = self.ground_truth(im.subject)
        return NormalPair(image=load_image(im.path), light_id=im.light_id, normals=gt.normals, mask=gt.mask,
                          subject=im.subject, light=im.light)
