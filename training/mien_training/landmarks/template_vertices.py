"""Which template vertex each of MediaPipe's 468 face landmarks lies on, established once.

Method: render train identities of the corpus (``normals.synthetic``: neutral to moderate
expressions, |yaw| <= 25°, |pitch| <= 15°, soft light, colour) as the 192x192 crop MediaPipe's
landmark model expects, run that model (``landmarks.mediapipe_onnx``), and, for each landmark ℓ,
choose the face-area vertex v minimising the median over renders of the image distance between
v's projection and ℓ's prediction, over the renders where v is visible, normalised by the
render's inter-ocular distance (ICT landmarks 36 and 45). The residual median is kept per
landmark as its quality (in inter-ocular units and, with the 65 mm mean inter-ocular distance of
the template, approximately in mm).

Output (``write_mapping``): JSON ``{"source", "landmarks": [{"index", "vertex", "median_error_iod",
"median_error_mm", "visible_fraction"}...], "renders", "method"}``, 468 entries in MediaPipe order.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..normals.synthetic import SyntheticRenderer, SyntheticSettings
from ..report_files import TRAINING_ROOT
from .mediapipe_onnx import LandmarkModel

__all__ = ["MappingConfig", "establish_mapping", "write_mapping", "DEFAULT_OUT"]

DEFAULT_OUT = TRAINING_ROOT.parent / "assets" / "models" / "face-normals" / "mediapipe_landmarks.json"


@dataclass(frozen=True, kw_only=True)
class MappingConfig:
    renders: int = 48
    seed: int = 7
    max_yaw_deg: float = 25.0
    max_pitch_deg: float = 15.0
    crop_scale: float = 1.7
    min_face_score: float = 0.5


def establish_mapping(config: MappingConfig, *, model: LandmarkModel | None = None, progress: bool = True) -> dict:
    model = model or LandmarkModel()
    settings = SyntheticSettings(resolution=192, crop_rule="ict68", crop_scale=config.crop_scale, crop_jitter=0.0, grey_probability=0.0,
                                 harsh_light_probability=0.0, hair_probability=0.3, blur_sigma_px=(0.0, 0.0),
                                 noise_sigma=(0.0, 0.005), jpeg_probability=0.0)
    renderer = SyntheticRenderer(settings=settings)
    rng = np.random.default_rng(config.seed)
    names = renderer._names
    lm68 = renderer._landmarks
    dists, visible, kept = [], [], 0
    tried = 0
    while kept < config.renders and tried < config.renders * 3:
        tried += 1
        w = np.zeros(len(names))
        if rng.random() < 0.5:
            k = int(rng.integers(1, 3))
            w[rng.choice(len(names), size=k, replace=False)] = rng.uniform(0.1, 0.5, size=k)
        pose = (rng.uniform(-1, 1) * config.max_yaw_deg, rng.uniform(-1, 1) * config.max_pitch_deg,
                rng.uniform(-8, 8))
        pair = renderer.render(rng, weights=w, pose_deg=pose)
        pred = model.run(pair.image)
        if pred.face_score < config.min_face_score:
            continue
        vpx = pair.vertex_px.astype(np.float64)
        iod = float(np.linalg.norm(vpx[lm68[36]] - vpx[lm68[45]]))
        d = np.linalg.norm(vpx[None, :, :] - pred.points[:, None, :2], axis=2) / iod     # (468, 9409)
        dists.append(d.astype(np.float32))
        visible.append(pair.vertex_visible)
        kept += 1
        if progress and kept % 8 == 0:
            print(f"  {kept}/{config.renders} renders", flush=True)
    if kept < config.renders // 2:
        raise RuntimeError(f"the landmark model accepted only {kept} of {tried} renders")
    D = np.stack(dists)                 # (R, 468, V)
    vis = np.stack(visible)             # (R, V)
    D = np.where(vis[:, None, :], D, np.nan)
    enough = vis.mean(axis=0) >= 0.5
    med = np.nanmedian(D, axis=0)        # (468, V)
    med[:, ~enough] = np.inf
    best = np.argmin(med, axis=1)
    err = med[np.arange(len(best)), best]
    iod_mm = 65.0
    out = []
    for i, (v, e) in enumerate(zip(best.tolist(), err.tolist())):
        out.append({"index": i, "vertex": int(v), "median_error_iod": round(float(e), 4),
                    "median_error_mm": round(float(e) * iod_mm, 2), "visible_fraction": round(float(vis[:, v].mean()), 3)})
    return {"source": "MediaPipe face_landmark (mediapipe==0.10.14), 468 landmarks", "renders": kept,
            "method": __doc__.split("\n\n")[1].replace("\n", " "), "config": config.__dict__, "landmarks": out}


def write_mapping(mapping: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(mapping, indent=1) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Establish which template vertex each MediaPipe landmark lies on.")
    ap.add_argument("--renders", type=int, default=MappingConfig.renders)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = ap.parse_args(argv)
    m = establish_mapping(replace(MappingConfig(), renders=a.renders))
    write_mapping(m, a.out)
    e = np.array([x["median_error_mm"] for x in m["landmarks"]])
    print(f"{a.out}: {m['renders']} renders, landmark residual median {np.median(e):.2f} mm, p90 {np.percentile(e, 90):.2f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
