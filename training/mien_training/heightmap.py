"""Heightmap (encoder input), format v1 -- exactly docs/heightmap.md.

An orthographic depth image of a mesh in the model frame, looking down -z: pixel (i, j)
has its centre at ``x = cx + ((j + 0.5) / R - 0.5) E``, ``y = cy + (0.5 - (i + 0.5) / R) E``;
each triangle is rasterised over the pixel centres of its projected bounding box, in
float64; a centre is covered when its barycentric coordinates are all >= -1e-6 (both
orientations; |area| < 1e-12 mm^2 skipped); the front-most (largest) z wins;
``v = clamp((z - z_far) / (z_near - z_far), 0, 1)``, 0 where nothing covers. float32.

Vectorised per triangle bounding boxes (no Python loop over triangles): a 9409-vertex face
at 128 x 128 renders in a few milliseconds.

Command line::

    python -m mien_training.heightmap --write-fixture training/tests/fixtures/heightmap_case.json
    python -m mien_training.heightmap --benchmark
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from .config import HeightmapSpec

__all__ = ["HeightmapSpec", "BARYCENTRIC_EPS", "AREA_EPS_MM2", "pixel_centers", "rasterize", "rasterize_depth",
           "render_heightmap", "render_heightmaps", "depth_to_value", "default_heightmap_spec",
           "DEFAULT_HEIGHTMAP_SPEC", "fixture_case", "write_fixture"]

BARYCENTRIC_EPS = 1e-6
AREA_EPS_MM2 = 1e-12


def pixel_centers(spec: HeightmapSpec) -> tuple[np.ndarray, np.ndarray]:
    """x of each column (R,) and y of each row (R,), float64 mm."""
    r = spec.resolution
    e = float(spec.extent_mm)
    cx, cy = float(spec.center_mm[0]), float(spec.center_mm[1])
    k = np.arange(r, dtype=np.float64)
    xs = cx + ((k + 0.5) / r - 0.5) * e
    ys = cy + (0.5 - (k + 0.5) / r) * e
    return xs, ys


def rasterize_depth(vertices: np.ndarray, triangles: np.ndarray, *, spec: HeightmapSpec) -> np.ndarray:
    """Front-most z (R, R) float64 of the mesh at each pixel centre, -inf where uncovered."""
    return rasterize(vertices, triangles, spec=spec)[0]


def rasterize(vertices: np.ndarray, triangles: np.ndarray, *, spec: HeightmapSpec,
              attributes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Front-most z (R, R) float64 (-inf where uncovered) and, given per-vertex ``attributes``
    (n, k), their barycentric interpolation on the front-most triangle at each covered pixel
    centre (R, R, k) float64 (0 where uncovered; among exactly equal depths the later triangle);
    ``None`` without attributes or when nothing is covered."""
    r = int(spec.resolution)
    e = float(spec.extent_mm)
    cx, cy = float(spec.center_mm[0]), float(spec.center_mm[1])
    p = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    out = np.full(r * r, -np.inf)
    if t.size == 0:
        return out.reshape(r, r), None
    x0, y0, z0 = p[t[:, 0], 0], p[t[:, 0], 1], p[t[:, 0], 2]
    x1, y1, z1 = p[t[:, 1], 0], p[t[:, 1], 1], p[t[:, 1], 2]
    x2, y2, z2 = p[t[:, 2], 0], p[t[:, 2], 1], p[t[:, 2], 2]
    d = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)          # twice the signed area
    # bounding box of the projected triangle in continuous pixel coordinates
    xmin = np.minimum(np.minimum(x0, x1), x2)
    xmax = np.maximum(np.maximum(x0, x1), x2)
    ymin = np.minimum(np.minimum(y0, y1), y2)
    ymax = np.maximum(np.maximum(y0, y1), y2)
    with np.errstate(invalid="ignore"):
        j_lo = np.ceil(((xmin - cx) / e + 0.5) * r - 0.5)
        j_hi = np.floor(((xmax - cx) / e + 0.5) * r - 0.5)
        i_lo = np.ceil((0.5 - (ymax - cy) / e) * r - 0.5)
        i_hi = np.floor((0.5 - (ymin - cy) / e) * r - 0.5)
    j_lo = np.maximum(j_lo, 0)
    j_hi = np.minimum(j_hi, r - 1)
    i_lo = np.maximum(i_lo, 0)
    i_hi = np.minimum(i_hi, r - 1)
    ok = (0.5 * np.abs(d) >= AREA_EPS_MM2) & (j_hi >= j_lo) & (i_hi >= i_lo) & np.isfinite(d)
    ok &= np.isfinite(j_lo) & np.isfinite(i_lo) & np.isfinite(j_hi) & np.isfinite(i_hi)
    idx = np.nonzero(ok)[0]
    if idx.size == 0:
        return out.reshape(r, r), None
    w = (j_hi[idx] - j_lo[idx] + 1).astype(np.int64)
    h = (i_hi[idx] - i_lo[idx] + 1).astype(np.int64)
    cnt = w * h
    tri = np.repeat(np.arange(idx.size), cnt)
    start = np.cumsum(cnt) - cnt
    local = np.arange(int(cnt.sum()), dtype=np.int64) - np.repeat(start, cnt)
    jj = j_lo[idx].astype(np.int64)[tri] + local % w[tri]
    ii = i_lo[idx].astype(np.int64)[tri] + local // w[tri]
    px = cx + ((jj + 0.5) / r - 0.5) * e
    py = cy + (0.5 - (ii + 0.5) / r) * e
    g = idx[tri]
    ax, ay = x0[g], y0[g]
    dx, dy = px - ax, py - ay
    dd = d[g]
    b1 = (dx * (y2[g] - ay) - (x2[g] - ax) * dy) / dd
    b2 = ((x1[g] - ax) * dy - dx * (y1[g] - ay)) / dd
    b0 = 1.0 - b1 - b2
    cov = (b0 >= -BARYCENTRIC_EPS) & (b1 >= -BARYCENTRIC_EPS) & (b2 >= -BARYCENTRIC_EPS)
    z = b0 * z0[g] + b1 * z1[g] + b2 * z2[g]
    pix = (ii * r + jj)[cov]
    np.maximum.at(out, pix, z[cov])
    if attributes is None or pix.size == 0:
        return out.reshape(r, r), None
    win = np.nonzero(z[cov] >= out[pix])[0]                    # candidates that hold the front-most z
    gw = g[cov][win]
    att = np.asarray(attributes, dtype=np.float64)
    vals = (b0[cov][win, None] * att[t[gw, 0]] + b1[cov][win, None] * att[t[gw, 1]]
            + b2[cov][win, None] * att[t[gw, 2]])
    image = np.zeros((r * r, att.shape[1]))
    image[pix[win]] = vals
    return out.reshape(r, r), image.reshape(r, r, -1)


def depth_to_value(depth: np.ndarray, *, spec: HeightmapSpec) -> np.ndarray:
    """Map front-most z (-inf = uncovered) to heightmap values, float32."""
    v = (depth - spec.z_far_mm) / (spec.z_near_mm - spec.z_far_mm)
    v = np.where(np.isfinite(depth), np.clip(v, 0.0, 1.0), 0.0)
    return v.astype(np.float32)


def render_heightmap(vertices: np.ndarray, triangles: np.ndarray, *, spec: HeightmapSpec) -> np.ndarray:
    """Heightmap (R, R) float32 of one mesh (vertices (n, 3) mm, model frame)."""
    return depth_to_value(rasterize_depth(vertices, triangles, spec=spec), spec=spec)


def render_heightmaps(vertices: np.ndarray, triangles: np.ndarray, *, spec: HeightmapSpec) -> np.ndarray:
    """Heightmaps (B, R, R) float32 of a batch (B, n, 3) sharing one triangle list."""
    v = np.asarray(vertices)
    out = np.empty((v.shape[0], spec.resolution, spec.resolution), np.float32)
    for b in range(v.shape[0]):
        out[b] = render_heightmap(v[b], triangles, spec=spec)
    return out


# ------------------------------------------------------------------------------------------
# The bundle's default window, chosen from the aligned full corpus (CorpusConfig(), 8530
# samples): default_heightmap_spec(corpus, region="eval"). Every sample's evaluation region
# (narrow face, vertices 0-6705) fits with a margin of >= 4 % of the extent on each side;
# z_near is 15 mm in front of the most protruding point, z_far 10 mm behind the deepest
# narrow-face point. 2.11 mm per pixel at 128. The periphery of the full face area (neck,
# top of the forehead, ears of the widest heads) may fall outside: fitting the full area of
# every sample would need a 380 mm window (2.97 mm/px), see training/reports/corpus.md.
DEFAULT_HEIGHTMAP_SPEC = HeightmapSpec(resolution=128, center_mm=(-1.0, -17.0), extent_mm=270.0,
                                       z_near_mm=108.0, z_far_mm=-84.0)


def default_heightmap_spec(corpus=None, *, bbox_min=None, bbox_max=None, resolution: int = 128,
                           margin: float = 0.04, z_front_mm: float = 15.0, z_back_mm: float = 10.0,
                           region: str = "eval") -> HeightmapSpec:
    """Window fitted to a corpus' aligned samples (``corpus.stats["bbox_mm"]``) or to an
    explicit bounding box: square, centred on the (x, y) box, side = larger box side / (1 - 2
    margin) rounded up to 5 mm, centre rounded to 1 mm; z range with the given clearances,
    rounded outwards to 1 mm. ``region``: "eval" (vertices 0-6705, the bundle default) or
    "full" (the full face area 0-9408)."""
    if corpus is not None:
        bb = corpus.stats["bbox_mm"]
        bbox_min = bb[f"{region}_min"]
        bbox_max = bb[f"{region}_max"]
    lo = np.asarray(bbox_min, float)
    hi = np.asarray(bbox_max, float)
    c = np.round((lo[:2] + hi[:2]) / 2.0)
    half = np.maximum(np.abs(hi[:2] - c), np.abs(lo[:2] - c)).max()
    extent = 5.0 * math.ceil(2.0 * half / (1.0 - 2.0 * margin) / 5.0)
    return HeightmapSpec(resolution=resolution, center_mm=(float(c[0]), float(c[1])), extent_mm=float(extent),
                         z_near_mm=float(math.ceil(hi[2] + z_front_mm)), z_far_mm=float(math.floor(lo[2] - z_back_mm)))


# ------------------------------------------------------------------------------------------
# Fixture for the Rust twin test (mien_mesh::heightmap): a small procedural mesh, not ICT data.
FIXTURE_SPEC = HeightmapSpec(resolution=32, center_mm=(3.0, -2.0), extent_mm=100.0, z_near_mm=60.0,
                             z_far_mm=-10.0)


def fixture_case() -> dict:
    """A bumpy tilted sheet with a back-facing flap in front of part of it, a triangle partly
    outside the window, a degenerate (zero-area) triangle and a far-away triangle."""
    n = 9
    u = np.linspace(-38.3, 41.7, n)
    gx, gy = np.meshgrid(u, u * 0.93 - 1.1)
    gz = 25.0 * np.exp(-((gx - 4.0) ** 2 + (gy + 3.0) ** 2) / 600.0) + 0.15 * gx - 0.1 * gy + 5.0
    verts = [list(map(float, v)) for v in np.stack([gx.ravel(), gy.ravel(), gz.ravel()], 1)]
    tris = []
    for r in range(n - 1):
        for c in range(n - 1):
            a, b, cc, d = r * n + c, r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c
            if (r + c) % 2:
                tris += [[a, b, cc], [a, cc, d]]
            else:
                tris += [[a, b, d], [b, cc, d]]
    base = len(verts)
    verts += [[-20.3, 10.7, 40.2], [10.9, 25.3, 44.9], [-5.1, 33.9, 38.1]]   # flap, clockwise in xy (back face)
    tris += [[base, base + 1, base + 2]]
    verts += [[30.2, -45.1, 20.0], [80.4, -30.2, 35.0], [45.3, 10.6, 27.5]]    # partly outside the window
    tris += [[base + 3, base + 4, base + 5]]
    verts += [[0.0, 0.0, 59.0], [10.0, 10.0, 59.0], [20.0, 20.0, 59.0]]        # degenerate (collinear)
    tris += [[base + 6, base + 7, base + 8]]
    verts += [[-35.2, -40.1, -30.0], [-25.7, -41.3, -30.0], [-30.4, -32.2, -30.0]]  # behind z_far: value 0, covered
    tris += [[base + 9, base + 10, base + 11]]
    v = np.asarray(verts)
    t = np.asarray(tris)
    img = render_heightmap(v, t, spec=FIXTURE_SPEC)
    depth = rasterize_depth(v, t, spec=FIXTURE_SPEC)
    return {
        "format": "mien-heightmap-fixture", "format_version": 1,
        "description": "Procedural mesh (not ICT data) and its heightmap computed by "
                       "training/mien_training/heightmap.py (docs/heightmap.md v1). Regenerate with "
                       "`python -m mien_training.heightmap --write-fixture <path>`.",
        "spec": FIXTURE_SPEC.to_manifest(),
        "vertices": [[float(x) for x in row] for row in v],
        "triangles": [[int(x) for x in row] for row in t],
        "covered": [[bool(x) for x in row] for row in np.isfinite(depth)],
        "expected": [[float(x) for x in row] for row in img],
        "tolerance": 1e-6,
    }


def write_fixture(path: Path) -> dict:
    case = fixture_case()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(case, indent=None, separators=(",", ":")) + "\n")
    return case


def _benchmark() -> None:
    from .corpus.ict import load_ict
    from .corpus.template import make_template
    from . import default_ict_path

    ict = load_ict(path=default_ict_path())
    tpl = make_template(ict)
    spec = DEFAULT_HEIGHTMAP_SPEC
    render_heightmap(tpl.positions, tpl.triangles, spec=spec)
    ts = []
    for _ in range(20):
        t0 = time.perf_counter()
        img = render_heightmap(tpl.positions, tpl.triangles, spec=spec)
        ts.append(time.perf_counter() - t0)
    print(json.dumps({"vertices": int(len(tpl.positions)), "triangles": int(len(tpl.triangles)),
                      "resolution": spec.resolution, "median_s": float(np.median(ts)), "min_s": float(min(ts)),
                      "covered_fraction": float((img > 0).mean())}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write-fixture", type=Path, default=None, metavar="PATH")
    ap.add_argument("--benchmark", action="store_true", help="time the template at the default spec")
    a = ap.parse_args(argv)
    if a.write_fixture is not None:
        case = write_fixture(a.write_fixture)
        cov = np.asarray(case["covered"])
        print(f"wrote {a.write_fixture}: {len(case['vertices'])} vertices, {len(case['triangles'])} triangles, "
              f"{int(cov.sum())} covered pixels", file=sys.stderr)
    if a.benchmark:
        _benchmark()
    if a.write_fixture is None and not a.benchmark:
        ap.print_help()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
