"""The example photo the README's ``mien normals`` line runs on: one render of a train
identity of the ICT-FaceKit corpus (MIT), soft light, colour, near-frontal, with a
background, written as a JPEG (``assets/examples/synthetic-face.jpg``).

It is made, not photographed, so it can ship with the project: the face model's own data,
rendered by ``normals.synthetic`` at a larger crop so that the face detector sees a face
in a picture rather than a tight crop.

    python -m mien_training.normals.example_photo --out ../assets/examples/synthetic-face.jpg
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image

from .synthetic import SyntheticRenderer, SyntheticSettings

__all__ = ["render_example"]


def render_example(*, seed: int = 3, resolution: int = 320) -> np.ndarray:
    """(R, R, 3) uint8 RGB: the example render."""
    settings = replace(SyntheticSettings(), resolution=resolution, crop_scale=2.0, crop_jitter=0.0,
                       grey_probability=0.0, harsh_light_probability=0.0, hair_probability=1.0,
                       blur_sigma_px=(0.0, 0.0), noise_sigma=(0.0, 0.0), jpeg_probability=0.0)
    renderer = SyntheticRenderer(settings=settings)
    rng = np.random.default_rng(seed)
    pair = renderer.render(rng, pose_deg=(12.0, -4.0, 2.0))
    return (np.clip(pair.image, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--resolution", type=int, default=320)
    args = ap.parse_args(argv)
    image = render_example(seed=args.seed, resolution=args.resolution)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(args.out, quality=92)
    print(f"wrote {args.out} ({image.shape[1]}x{image.shape[0]})")


if __name__ == "__main__":
    main()
