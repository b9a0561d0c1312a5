"""Picture of the output subspace projection (``gan.output_subspace``): prior samples of a source GAN
bundle (top row) and of its projected bundle (bottom row), the same codes in each column, drawn as
normal-direction renders of the evaluation region (``evaluation.render``, orthographic, front view).

    cd training
    python -m mien_training.gan.output_subspace_figure --source runs/bundles/ict-gan-source \\
        --projected ../assets/models/ict-gan --out reports/gan_output_subspace.png

Also prints the rms vertex distance (evaluation region, mm) between the two faces of each column.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

__all__ = ["comparison_image", "main"]


def comparison_image(*, source: torch.nn.Module, projected: torch.nn.Module, triangles: np.ndarray,
                     template: np.ndarray, region: int, count: int = 4, seed: int = 3,
                     resolution: int = 256) -> tuple[np.ndarray, list[float]]:
    """(2 resolution, count resolution, 3) uint8 image and the per-column rms distance (mm)."""
    from ..evaluation.render import RenderConfig, make_renderer, render_batch

    codes = source.sample_codes(batch=count, generator=torch.Generator().manual_seed(seed))
    with torch.no_grad():
        xa, xb = source(**codes).numpy(), projected(**codes).numpy()
    r = make_renderer(triangles=triangles, template=template, config=RenderConfig(resolution=resolution, region=region))
    rows = []
    for x in (xa, xb):
        n = render_batch(r, x)                                   # (count, 3, res, res) unit normals in [-1, 1]
        rgb = ((np.transpose(n, (0, 2, 3, 1)) * 0.5 + 0.5).clip(0, 1) * 255).astype(np.uint8)
        rows.append(np.concatenate(list(rgb), axis=1))
    dist = np.sqrt(((xa[:, :region] - xb[:, :region]) ** 2).sum(-1).mean(1))
    return np.concatenate(rows, axis=0), [float(d) for d in dist]


def main(argv: list[str] | None = None) -> int:
    from ..evaluation.data import load_eval_corpus
    from ..export.gan_bundle import load_bundle_generator
    from .uv_report import write_png

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", type=Path, required=True)
    p.add_argument("--projected", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--count", type=int, default=4)
    p.add_argument("--seed", type=int, default=3)
    a = p.parse_args(argv)
    try:
        src, prj = load_bundle_generator(a.source).generator, load_bundle_generator(a.projected).generator
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    c = load_eval_corpus()
    img, dist = comparison_image(source=src, projected=prj, triangles=c.triangles, template=c.template,
                                 region=c.region, count=a.count, seed=a.seed)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(a.out, img)
    print(f"wrote {a.out}; rms distance per column (mm): " + ", ".join(f"{d:.2f}" for d in dist))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
