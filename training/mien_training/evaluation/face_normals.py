"""Face normals from one photo (issue 26 / thesis ch. 6): the evaluation on real Yale B ground truth.

Evaluates normal estimators on the validation subjects of ``normals.split`` (6 subjects never used for
training), on **every point-light image** of them (the ambient image, which has no point light, is left
out): 383 images of 192 x 168. Ground truth is each subject's photometric-stereo normal map over all its
point-light images (``normals.photometric_stereo``, cached by ``normals.dataset``), over its face mask.
Metrics are ``normal_metrics`` (Table 6.1: mean +- std over images of the per-image mean angular error, and
% of pooled face pixels under 20/25/30 deg; a pixel a method leaves unpredicted counts as 90 deg).

The estimators (``NormalEstimator``: a name and a callable image (H, W) float32 in [0, 1] -> normals
(H, W, 3) in the camera frame, or a ``NormalPrediction`` with an optional mask of the pixels it predicts)
available now are the baselines:

* ``constant``: the normal (0, 0, 1) everywhere (a flat face looking at the camera);
* ``mean-face``: the mean of the 17 *training* subjects' photometric-stereo normals per pixel (the crops
  are aligned), over the pixels in each subject's face mask, renormalised ((0, 0, 1) where no subject has
  one).

Later methods (the cross-modal network, its ablations, the landmark-fitted coarse face) plug in as further
``NormalEstimator`` s (``evaluate_estimators``).

The report also measures how good the ground truth is, on the validation subjects: the re-rendering error
of photometric stereo (mean |I - g l . b| over each face pixel's usable lights, in grey levels of 255),
and a noise floor of the metric: photometric stereo over half of the lights (two disjoint halves,
alternating in (azimuth, elevation) order) against all lights, and half against half.

    python -m mien_training.evaluation.face_normals --out reports/face_normals.md     # + .json
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from ..normals.dataset import DEFAULT_PS_CACHE, YaleNormalsDataset, load_or_compute_ps, subject_stack
from ..normals.photometric_stereo import PS_VERSION, PhotometricStereoConfig, photometric_stereo
from ..normals.split import TRAIN_SUBJECTS, VALIDATION_SUBJECTS
from ..normals.yaleb import CITATIONS, IMAGE_SHAPE, default_yaleb_path, list_images
from ..report_files import TRAINING_ROOT, shown_path, write_markdown_and_json
from .normal_metrics import THRESHOLDS_DEG, NormalErrorAccumulator, NormalMetrics, angular_error_deg

__all__ = ["NormalPrediction", "NormalEstimator", "FunctionEstimator", "ConstantNormal", "MeanFaceNormal",
           "evaluate_estimator", "evaluate_estimators", "ground_truth_quality", "render_report", "main"]

DEFAULT_OUT = TRAINING_ROOT / "reports" / "face_normals.md"


@dataclass
class NormalPrediction:
    """An estimator's output: normals (H, W, 3) in the camera frame (need not be unit) and optionally the
    mask (H, W) bool of the pixels it predicts (face pixels outside it count as 90 deg)."""

    normals: np.ndarray
    mask: np.ndarray | None = None


@runtime_checkable
class NormalEstimator(Protocol):
    """What the evaluation calls: ``name`` (the report's row) and image (H, W) float32 in [0, 1] ->
    normals (H, W, 3) or a ``NormalPrediction``."""

    name: str

    def __call__(self, image: np.ndarray) -> NormalPrediction | np.ndarray: ...


@dataclass
class FunctionEstimator:
    """Any function image -> normals / ``NormalPrediction`` as an estimator with a name."""

    name: str
    fn: Callable[[np.ndarray], NormalPrediction | np.ndarray]

    def __call__(self, image: np.ndarray) -> NormalPrediction | np.ndarray:
        return self.fn(image)


@dataclass
class ConstantNormal:
    """(0, 0, 1) everywhere: the face as a plane facing the camera."""

    name: str = "constant (0, 0, 1)"

    def __call__(self, image: np.ndarray) -> np.ndarray:
        out = np.zeros((*np.shape(image)[:2], 3), np.float32)
        out[..., 2] = 1.0
        return out


@dataclass
class MeanFaceNormal:
    """The per-pixel mean of subjects' ground-truth normals (over each one's face mask), renormalised;
    the same map for every image."""

    normals: np.ndarray
    name: str = "mean face (training subjects)"

    @classmethod
    def from_subjects(cls, subjects, root: Path | None = None, *, config: PhotometricStereoConfig | None = None,
                      cache_dir: Path | None = DEFAULT_PS_CACHE) -> "MeanFaceNormal":
        acc = np.zeros((*IMAGE_SHAPE, 3))
        for s in subjects:
            gt = load_or_compute_ps(s, root, config=config, cache_dir=cache_dir)
            acc += np.where(gt.mask[..., None], gt.normals, 0.0)
        norm = np.linalg.norm(acc, axis=-1, keepdims=True)
        n = np.where(norm > 1e-9, acc / np.maximum(norm, 1e-12), np.array([0.0, 0.0, 1.0]))
        return cls(normals=n.astype(np.float32))

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return self.normals


class CoarseFaceNormal:
    """The landmark-fitted coarse face's normals (``normals.coarse_face``), per image: MediaPipe
    landmarks on the photo (the app's tight-crop procedure), the ICT linear model fitted to them,
    its normals rasterised in the photo; pixels it does not cover count as not predicted."""

    name = "landmark-fitted coarse face"

    def __init__(self):
        from ..landmarks.mediapipe_onnx import LandmarkModel
        from ..normals.coarse_face import CoarseFaceFitter

        self.landmarks = LandmarkModel()
        self.fitter = CoarseFaceFitter()

    def __call__(self, image: np.ndarray) -> NormalPrediction:
        lm = self.landmarks.run_tight_crop(image)
        face = self.fitter.fit(lm.points)
        n, covered = self.fitter.normal_map(face, np.shape(image)[:2])
        return NormalPrediction(normals=n, mask=covered)


class NetworkNormal:
    """A trained network (``normals.train`` run) through the app's crop (``normals.predict``)."""

    def __init__(self, name: str, checkpoint: Path):
        from ..normals.predict import NetworkPredictor

        self.name = name
        self.predictor = NetworkPredictor(checkpoint)

    def __call__(self, image: np.ndarray) -> NormalPrediction:
        out = self.predictor(image)
        return NormalPrediction(normals=out.normals, mask=np.linalg.norm(out.normals, axis=-1) > 0)


NETWORK_RUNS = {
    "network (cross-modal, deactivable skips)": "cross_modal_deactivable",
    "network with ordinary skip connections": "cross_modal_standard",
    "image-to-normal branch alone": "image_to_normal_deactivable",
}
"""Report row → run folder under ``training/runs/normals/`` (``python -m mien_training.normals.train``)."""


def _as_prediction(out) -> NormalPrediction:
    return out if isinstance(out, NormalPrediction) else NormalPrediction(normals=np.asarray(out))


def evaluate_estimator(estimator: NormalEstimator, dataset: YaleNormalsDataset) -> NormalMetrics:
    """The estimator's ``NormalMetrics`` over every item of the data set."""
    acc = NormalErrorAccumulator()
    for i in range(len(dataset)):
        item = dataset[i]
        p = _as_prediction(estimator(item.image))
        acc.add(p.normals, item.normals, item.mask, pred_mask=p.mask)
    return acc.result()


def evaluate_estimators(estimators: list[NormalEstimator], dataset: YaleNormalsDataset) -> dict[str, NormalMetrics]:
    return {e.name: evaluate_estimator(e, dataset) for e in estimators}


def _halves(subject: str, root: Path) -> tuple[list, list]:
    """The subject's point-light images in two disjoint halves, alternating in (azimuth, elevation) order."""
    pts = sorted(list_images(subject, root), key=lambda i: (i.azimuth_deg, i.elevation_deg))
    return pts[0::2], pts[1::2]


def ground_truth_quality(subjects, root: Path | None = None, *, config: PhotometricStereoConfig | None = None,
                         cache_dir: Path | None = DEFAULT_PS_CACHE) -> dict:
    """Per subject and pooled over ``subjects``: face pixels, re-rendering error (grey levels of 255, mean
    over face pixels), the lights' estimated gain range, and the angular difference (deg, over the
    all-lights face mask) of photometric stereo on half the lights against all lights and half against half
    (mean, median, % under 20 deg)."""
    root = Path(root) if root is not None else default_yaleb_path()
    cfg = config or PhotometricStereoConfig()
    per, pooled = {}, {"residual": [], "half_vs_all": [], "half_vs_half": []}
    gains: dict[str, list[float]] = {}
    for s in subjects:
        gt = load_or_compute_ps(s, root, config=cfg, cache_dir=cache_dir)
        for im, g in zip(list_images(s, root), gt.gains):          # gains are in list_images order
            gains.setdefault(im.light_id, []).append(float(g))
        m = gt.mask
        halves = []
        for h in _halves(s, root):
            X, L, amb = subject_stack(s, root, images=h)
            halves.append(photometric_stereo(X, L, ambient=amb, config=cfg).normals)
        e_a = angular_error_deg(halves[0], gt.normals)[m]
        e_b = angular_error_deg(halves[1], gt.normals)[m]
        e_ab = angular_error_deg(halves[0], halves[1])[m]
        res = 255.0 * gt.residual[m]
        per[s] = {"face_pixels": int(m.sum()), "face_fraction": float(m.mean()), "residual_grey": float(res.mean()),
                  "lights_used_median": float(np.median(gt.lights_used[m])),
                  "gain_min": float(gt.gains.min()), "gain_max": float(gt.gains.max()),
                  "half_vs_all_mean_deg": float(np.concatenate([e_a, e_b]).mean()),
                  "half_vs_half_mean_deg": float(e_ab.mean())}
        pooled["residual"].append(res)
        pooled["half_vs_all"] += [e_a, e_b]
        pooled["half_vs_half"].append(e_ab)
    r = np.concatenate(pooled["residual"])
    ha = np.concatenate(pooled["half_vs_all"])
    hh = np.concatenate(pooled["half_vs_half"])
    mean_gain = {k: float(np.mean(v)) for k, v in sorted(gains.items())}
    return {"subjects": per, "mean_gain_per_light": mean_gain,
            "residual_grey_mean": float(r.mean()), "residual_grey_median": float(np.median(r)),
            "half_vs_all_mean_deg": float(ha.mean()), "half_vs_all_median_deg": float(np.median(ha)),
            "half_vs_all_percent_under_20": float(100 * (ha < 20).mean()),
            "half_vs_half_mean_deg": float(hh.mean()), "half_vs_half_median_deg": float(np.median(hh)),
            "half_vs_half_percent_under_20": float(100 * (hh < 20).mean())}


def _gain_bands(mean_gain: dict[str, float]) -> str:
    """Mean of the lights' gains per band of |azimuth|, as text."""
    from ..normals.yaleb import parse_light_name

    bands = ((0, 35), (50, 95), (110, 130))
    az = {k: abs(parse_light_name(f"yaleB01_P00{k}.pgm")[1]) for k in mean_gain}
    parts = []
    for lo, hi in bands:
        v = [g for k, g in mean_gain.items() if lo <= az[k] <= hi]
        parts.append(f"{np.mean(v):.2f} for |A| {lo}–{hi}°")
    return ", ".join(parts)


def _row(name: str, m: NormalMetrics) -> str:
    pct = " | ".join(f"{p:.1f} %" for p in m.percent_under)
    return f"| {name} | {m.images} | {m.mean_deg:.1f} ± {m.std_deg:.1f} | {pct} |"


def render_report(results: dict[str, NormalMetrics], quality: dict, *, n_lights: dict[str, int], cfg: PhotometricStereoConfig,
                  command: str, seconds: float, missing: list[str] | None = None) -> str:
    q = quality
    val = ", ".join(VALIDATION_SUBJECTS)
    lines = [
        "# Face normals from one photo: the network and its baselines on real faces (Yale B)",
        "",
        f"Generated by `{command}` ({seconds:.0f} s). Issue 26 / thesis ch. 6, metrics of Table 6.1.",
        "",
        "**Data.** The cropped Extended Yale Face Database B (research use): 23 subjects, frontal pose, about 64 "
        "point lights each, greyscale 192 x 168, crops aligned to the face. Split by subject "
        "(`mien_training.normals.split`): 17 training subjects, 6 validation subjects "
        f"({val}); evaluated on every point-light image of the validation subjects "
        f"({sum(n_lights.values())} images; the ambient image is left out). Light directions from the file names in "
        "mien's camera frame (x right, y up, z toward the viewer); a positive azimuth lights the image's left "
        "(checked on the images, `normals.yaleb.azimuth_sign_check`).",
        "",
        "**Ground truth.** Per subject, robust Lambertian photometric stereo over all its point-light images "
        "(`mien_training.normals.photometric_stereo`, version "
        f"{PS_VERSION}, config key `{cfg.key()}`): shadowed (grey level ≤ {cfg.shadow * 255:.0f}) and saturated "
        f"(≥ {cfg.saturation * 255:.0f}) pixels and measurements the fit puts in attached shadow dropped, "
        f"Cauchy-reweighted least squares, each lamp's relative intensity estimated from the data (gains "
        f"{min(v['gain_min'] for v in q['subjects'].values()):.2f}–{max(v['gain_max'] for v in q['subjects'].values()):.2f} "
        "on these subjects). The mean gain rises with the lamp's azimuth "
        f"({_gain_bands(q['mean_gain_per_light'])}): the calibration also absorbs the skin's departure from the "
        "cosine law under grazing light, not only the lamps' brightness. "
        "The face mask keeps pixels with enough usable "
        "lights, plausible albedo and small residual (eyes, nostrils, the lips' parting and much of the dark brows and hair "
        "fall out): "
        f"{np.mean([v['face_fraction'] for v in q['subjects'].values()]) * 100:.0f} % of the crop on average "
        "on the validation subjects.",
        "",
        "**How good the ground truth is** (validation subjects, over the face mask):",
        "",
        f"* re-rendering error of photometric stereo: mean |I − g l·b| over each pixel's usable lights "
        f"{q['residual_grey_mean']:.1f} grey levels of 255 (median pixel {q['residual_grey_median']:.1f});",
        f"* photometric stereo on half of the lights against all lights: mean {q['half_vs_all_mean_deg']:.1f}°, "
        f"median {q['half_vs_all_median_deg']:.1f}°, {q['half_vs_all_percent_under_20']:.1f} % of pixels under 20°;",
        f"* half against the other half (disjoint light sets): mean {q['half_vs_half_mean_deg']:.1f}°, median "
        f"{q['half_vs_half_median_deg']:.1f}°, {q['half_vs_half_percent_under_20']:.1f} % under 20°. "
        "This is a noise floor of the metric: differences between methods much smaller than it are not "
        "resolved by this ground truth. It does not capture errors common to all lights (non-Lambertian skin, "
        "the lamps' nominal directions).",
        "",
        "**Metrics** (`mien_training.evaluation.normal_metrics`): angular error per face pixel; mean ± std over "
        "images of the per-image mean; % of face pixels pooled over all images under 20°, 25°, 30°. A pixel "
        "a method does not predict (zero, NaN, outside its own mask) counts as 90°. The figures are not those of "
        "the thesis' Table 6.1 (Photoface, other crops and poses): here every face is frontal in one aligned "
        "crop, so a per-pixel mean face is already a strong baseline (a photo in the app has no such alignment).",
        "",
        "**Methods.** The networks (`mien_training.normals`, thesis §6.2; `training/README.md` for their "
        "training) see each photo as the app does (`docs/face-normals.md`): MediaPipe's landmarks on the whole "
        "picture, refined once, the crop rule's square (1.1 x the landmarks' box, 128 x 128), the output mapped "
        "back to the photo. The three rows are the ablation of thesis Figure 6.6, same data and steps: the "
        "cross-modal network with deactivable skips, the same with ordinary skip "
        "connections (the normal autoencoder has skips too), and the image-to-normal branch alone (no normal "
        "or image autoencoding); `assets/models/face-normals/` ships the best of the three (its model card "
        "says which). The landmark-fitted coarse face: the ICT linear model (40 identity modes, 53 "
        "expression units) and a scaled-orthographic camera fitted to the same landmarks "
        "(`normals.coarse_face`), its normals rasterised; pixels it does not cover count as 90°.",
        "",
        "| method | images | mean ± std (°) | < 20° | < 25° | < 30° |",
        "|---|---|---|---|---|---|",
        *(_row(name, m) for name, m in results.items()),
        "",
        *([f"Not in this run: {'; '.join(missing)}.", ""] if missing else []),
        "Per validation subject (ground truth): "
        + "; ".join(f"{s} {v['face_pixels']} face px, residual {v['residual_grey']:.1f}, half/all "
                    f"{v['half_vs_all_mean_deg']:.1f}°" for s, v in q["subjects"].items()) + ".",
        "",
        "**Credit.** Extended Yale Face Database B: " + "; ".join(CITATIONS) + ".",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mien_training.evaluation.face_normals",
                                 description="Face-normal baselines on the Yale B validation subjects (issue 26).")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="report markdown (JSON next to it)")
    ap.add_argument("--data", type=Path, default=None, help="cropped Yale B folder (default ../shared/data/yaleb-cropped)")
    ap.add_argument("--cache-dir", type=Path, default=DEFAULT_PS_CACHE, help="photometric-stereo cache")
    ap.add_argument("--runs", type=Path, default=TRAINING_ROOT / "runs" / "normals",
                    help="folder of the trained networks' runs (each <run>/final.pt)")
    ap.add_argument("--baselines-only", action="store_true", help="skip the coarse face and the networks")
    args = ap.parse_args(argv)
    root = args.data or default_yaleb_path()
    if not root.is_dir():
        print(f"error: Yale B data not found at {root}", file=sys.stderr)
        return 2
    t0 = time.time()
    cfg = PhotometricStereoConfig()
    val = YaleNormalsDataset(VALIDATION_SUBJECTS, root=root, config=cfg, cache_dir=args.cache_dir)
    estimators: list = []
    missing: list[str] = []
    if not args.baselines_only:
        for row, run in NETWORK_RUNS.items():
            final = args.runs / run / "final.pt"
            if final.exists():
                estimators.append(NetworkNormal(row, final))
            else:
                missing.append(f"{row} ({shown_path(final)} not trained)")
        estimators.append(CoarseFaceNormal())
    estimators += [MeanFaceNormal.from_subjects(TRAIN_SUBJECTS, root, config=cfg, cache_dir=args.cache_dir),
                   ConstantNormal()]
    results = evaluate_estimators(estimators, val)
    quality = ground_truth_quality(VALIDATION_SUBJECTS, root, config=cfg, cache_dir=args.cache_dir)
    n_lights = {s: len(list_images(s, root)) for s in VALIDATION_SUBJECTS}
    command = "python -m mien_training.evaluation.face_normals" + (
        "" if args.out.resolve() == DEFAULT_OUT.resolve() else f" --out {args.out}")
    md = render_report(results, quality, n_lights=n_lights, cfg=cfg, command=command, seconds=time.time() - t0,
                       missing=missing)
    data = {"validation_subjects": list(VALIDATION_SUBJECTS), "train_subjects": list(TRAIN_SUBJECTS),
            "images_per_subject": n_lights, "ps_version": PS_VERSION, "ps_config_key": cfg.key(),
            "thresholds_deg": list(THRESHOLDS_DEG),
            "results": {k: v.as_dict() for k, v in results.items()}, "ground_truth_quality": quality}
    write_markdown_and_json(args.out, markdown=md, data=data)
    print(md)
    print(f"wrote {shown_path(args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
