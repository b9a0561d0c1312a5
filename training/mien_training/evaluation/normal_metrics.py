"""Metrics of face-normal estimation (issue 26 / thesis ch. 6, Table 6.1): one implementation of each.

Normals are (H, W, 3) arrays in one frame (mien's camera frame: x to the image's right, y up in the image,
z toward the viewer); ground truth is unit, a prediction need not be (it is normalised here). The region is
the ground truth's face mask (H, W) bool.

* ``angular_error_deg``: per pixel, the angle in degrees between the prediction and the ground truth,
  arccos of the clipped cosine, in [0, 180]. **A prediction that is no direction** -- zero length,
  non-finite (NaN/inf) or, where the method gives its own mask, outside that mask -- **counts as 90 deg**:
  the expected error of a direction drawn uniformly on the sphere, i.e. "no information". So a method
  cannot improve its figures by abstaining on hard pixels, and a method that abstains everywhere scores
  the same as a random guess on average (the constant (0, 0, 1) baseline does far better on faces).
* per image: the mean of those errors over the face mask (``image_error``);
* aggregate (``NormalMetrics``, ``summarize``): mean +- std over images of the per-image mean (std with
  ddof 0, the spread of the images), and the percentage of face pixels, pooled over all images, with an
  error under 20, 25 and 30 deg (strictly below the threshold) -- the columns of Table 6.1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["THRESHOLDS_DEG", "NO_PREDICTION_DEG", "angular_error_deg", "ImageError", "image_error",
           "NormalMetrics", "summarize", "NormalErrorAccumulator"]

THRESHOLDS_DEG = (20.0, 25.0, 30.0)
NO_PREDICTION_DEG = 90.0


def angular_error_deg(pred: np.ndarray, truth: np.ndarray, *, pred_mask: np.ndarray | None = None) -> np.ndarray:
    """Angle (H, W) in degrees between predicted and true normals (H, W, 3); pixels where the prediction
    is zero, non-finite or outside ``pred_mask`` get ``NO_PREDICTION_DEG``."""
    p = np.asarray(pred, np.float64)
    t = np.asarray(truth, np.float64)
    if p.shape != t.shape or p.shape[-1] != 3:
        raise ValueError(f"prediction {p.shape} and truth {t.shape} must both be (H, W, 3)")
    finite = np.isfinite(p).all(-1)
    p = np.where(finite[..., None], p, 0.0)
    pn = np.linalg.norm(p, axis=-1)
    tn = np.linalg.norm(t, axis=-1)
    valid = finite & (pn > 1e-12) & (tn > 1e-12)
    if pred_mask is not None:
        valid &= np.asarray(pred_mask, bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = (p * t).sum(-1) / (pn * tn)
    ang = np.degrees(np.arccos(np.clip(np.where(valid, cos, 0.0), -1.0, 1.0)))
    return np.where(valid, ang, NO_PREDICTION_DEG)


@dataclass(frozen=True)
class ImageError:
    """One image: its face pixels, their mean error (deg) and how many are under each threshold."""

    pixels: int
    mean_deg: float
    under: tuple[int, ...]


def image_error(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray, *, pred_mask: np.ndarray | None = None,
                thresholds: tuple[float, ...] = THRESHOLDS_DEG) -> ImageError:
    """The image's figures over the face ``mask`` (which must not be empty)."""
    m = np.asarray(mask, bool)
    if not m.any():
        raise ValueError("empty face mask")
    e = angular_error_deg(pred, truth, pred_mask=pred_mask)[m]
    return ImageError(pixels=int(e.size), mean_deg=float(e.mean()), under=tuple(int((e < t).sum()) for t in thresholds))


@dataclass(frozen=True)
class NormalMetrics:
    """The Table 6.1 row: images, mean and std (deg) over images of the per-image mean error, and the
    percentage of pooled face pixels under each threshold (``percent_under[i]`` for ``thresholds[i]``)."""

    images: int
    pixels: int
    mean_deg: float
    std_deg: float
    percent_under: tuple[float, ...]
    thresholds: tuple[float, ...] = THRESHOLDS_DEG

    def as_dict(self) -> dict:
        return {"images": self.images, "pixels": self.pixels, "mean_deg": self.mean_deg, "std_deg": self.std_deg,
                **{f"percent_under_{t:g}": p for t, p in zip(self.thresholds, self.percent_under)}}


def summarize(errors: list[ImageError], thresholds: tuple[float, ...] = THRESHOLDS_DEG) -> NormalMetrics:
    """Aggregate per-image figures (all computed with ``thresholds``)."""
    if not errors:
        raise ValueError("no images")
    means = np.array([e.mean_deg for e in errors])
    pixels = sum(e.pixels for e in errors)
    under = np.array([e.under for e in errors]).sum(0)
    return NormalMetrics(images=len(errors), pixels=int(pixels), mean_deg=float(means.mean()),
                         std_deg=float(means.std()), percent_under=tuple(float(100.0 * u / pixels) for u in under),
                         thresholds=tuple(thresholds))


@dataclass
class NormalErrorAccumulator:
    """Adds images one at a time (``add``) and gives the ``NormalMetrics`` of all so far (``result``)."""

    thresholds: tuple[float, ...] = THRESHOLDS_DEG
    errors: list[ImageError] = field(default_factory=list)

    def add(self, pred: np.ndarray, truth: np.ndarray, mask: np.ndarray, *, pred_mask: np.ndarray | None = None) -> ImageError:
        e = image_error(pred, truth, mask, pred_mask=pred_mask, thresholds=self.thresholds)
        self.errors.append(e)
        return e

    def result(self) -> NormalMetrics:
        return summarize(self.errors, self.thresholds)
