"""Report on the UV layout used by the geometry mapping layer: ``reports/gan_uv.png`` + ``gan_uv.md``.

    python -m mien_training.gan.uv_report [--out-dir reports]

Compares the ICT UVs of the template (``Template.uvs``, one value per vertex) with the harmonic
parameterisation of ``uv_parameterization.harmonic_uv`` (cotangent and uniform weights): flipped
triangles, coverage of the 64 x 64 pixel centres, overlap (sum of uv triangle areas / covered
area at 256 x 256: 1 = no overlap), fraction of the image spent on the narrow face region
(triangles with all corners < eval_vertex_count), uv/3D area distortion. The PNG (dependency-
free writer) shows, per layout, the triangles drawn in uv space (outer boundary blue, holes red)
and below it the 64 x 64 coverage mask (white covered, red uncovered, grey: face region).
"""

from __future__ import annotations

import argparse
import struct
import zlib
from pathlib import Path

import numpy as np

from .geometry_mapping import locate_pixels
from .uv_parameterization import boundary_loops, flipped_triangles, harmonic_uv, signed_areas

__all__ = ["write_png", "uv_stats", "main"]


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG (zlib, no external dependency)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[i].tobytes() for i in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    Path(path).write_bytes(png)


def _draw_edges(img: np.ndarray, uv: np.ndarray, edges: np.ndarray, color) -> None:
    s = img.shape[0]
    p = np.stack([uv[:, 0] * (s - 1), (1 - uv[:, 1]) * (s - 1)], 1)
    a, b = p[edges[:, 0]], p[edges[:, 1]]
    n = int(np.ceil(np.linalg.norm(b - a, axis=1).max() * 2)) + 2
    t = np.linspace(0, 1, n)[None, :, None]
    q = np.rint(a[:, None] * (1 - t) + b[:, None] * t).astype(int).reshape(-1, 2)
    q = q[(q >= 0).all(1) & (q < s).all(1)]
    img[q[:, 1], q[:, 0]] = color


def _panel(uv, tris, *, loops, outer, size=640, mask=None, face_mask=None, scale=10):
    img = np.full((size, size, 3), 255, np.uint8)
    e = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), 1), axis=0)
    _draw_edges(img, uv, e, (150, 150, 150))
    for lp in loops:
        le = np.stack([lp, np.roll(lp, -1)], 1)
        _draw_edges(img, uv, le, (30, 60, 220) if lp is outer else (220, 30, 30))
    m = np.zeros((mask.shape[0], mask.shape[1], 3), np.uint8)
    m[mask] = (255, 255, 255)
    m[mask & face_mask] = (170, 170, 170)
    m[~mask] = (230, 40, 40)
    m = np.kron(m, np.ones((scale, scale, 1), np.uint8))
    pad = np.full((m.shape[0], size, 3), 255, np.uint8)
    pad[:, : m.shape[1]] = m
    return np.concatenate([img, np.full((8, size, 3), 255, np.uint8), pad], 0)


def uv_stats(uv: np.ndarray, tris: np.ndarray, pos: np.ndarray, *, eval_vertex_count: int, size: int = 64) -> dict:
    tri, _, mask = locate_pixels(uv, tris, size=size)
    _, _, mask256 = locate_pixels(uv, tris, size=256)
    a = signed_areas(uv, tris)
    a3 = 0.5 * np.linalg.norm(np.cross(pos[tris[:, 1]] - pos[tris[:, 0]], pos[tris[:, 2]] - pos[tris[:, 0]]), axis=1)
    ratio = np.abs(a) / np.maximum(a3, 1e-12) / (np.abs(a).sum() / a3.sum())
    face_tri = (tris < eval_vertex_count).all(1)
    face_pix = mask & face_tri[np.maximum(tri, 0)]
    outer = max(boundary_loops(tris), key=len)
    ob = uv[outer]
    on_square = float(np.mean(np.minimum(np.minimum(ob[:, 0], 1 - ob[:, 0]), np.minimum(ob[:, 1], 1 - ob[:, 1])) < 1e-9))
    return {"flipped": flipped_triangles(uv, tris), "coverage_64": float(mask.mean()),
            "uncovered_pixels_64": int((~mask).sum()), "overlap_ratio_256": float(np.abs(a).sum() / mask256.mean()),
            "face_region_fraction_64": float(face_pix.mean()), "outer_boundary_on_square": on_square,
            "area_distortion_p5_p95": (float(np.percentile(ratio, 5)), float(np.percentile(ratio, 95))),
            "mask": mask, "face_mask": face_pix}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).resolve().parents[2] / "reports")
    a = ap.parse_args(argv)
    from mien_training.config import CorpusConfig
    from mien_training.corpus.ict import load_ict
    from mien_training.corpus.template import make_template

    cc = CorpusConfig()
    tpl = make_template(load_ict(path=cc.ict_path, cache_dir=cc.cache_dir))
    pos = np.asarray(tpl.positions, np.float64)
    tris = np.asarray(tpl.triangles, np.int64)
    ev = int(tpl.eval_vertex_count)
    ict_uv = np.asarray(tpl.uvs, np.float64)
    cot = harmonic_uv(pos, tris, weights="cotangent")
    chosen = harmonic_uv(pos, tris, weights="auto")
    loops = boundary_loops(tris)
    outer = max(loops, key=len)
    st = {"ICT UVs": uv_stats(ict_uv, tris, pos, eval_vertex_count=ev),
          "harmonic, cotangent": uv_stats(cot.uv, tris, pos, eval_vertex_count=ev),
          f"harmonic, {chosen.weights} (chosen)": uv_stats(chosen.uv, tris, pos, eval_vertex_count=ev)}
    sa = signed_areas(cot.uv, tris)
    panels = [_panel(u, tris, loops=loops, outer=outer, mask=s["mask"], face_mask=s["face_mask"])
              for u, s in zip([ict_uv, chosen.uv], [st["ICT UVs"], st[f"harmonic, {chosen.weights} (chosen)"]])]
    sep = np.full((panels[0].shape[0], 16, 3), 255, np.uint8)
    a.out_dir.mkdir(parents=True, exist_ok=True)
    write_png(a.out_dir / "gan_uv.png", np.concatenate([panels[0], sep, panels[1]], 1))
    conflicts = [int(x) for x in np.asarray(getattr(tpl, "uv_conflicts", []))]
    rows = "\n".join(
        f"| {k} | {s['flipped']} | {s['coverage_64']:.4f} ({s['uncovered_pixels_64']} px uncovered) | "
        f"{s['overlap_ratio_256']:.4f} | {s['outer_boundary_on_square']:.2f} | {s['face_region_fraction_64']:.3f} | "
        f"{s['area_distortion_p5_p95'][0]:.2f} - {s['area_distortion_p5_p95'][1]:.2f} |" for k, s in st.items())
    md = f"""# GAN geometry-image UV layout

Generated by `python -m mien_training.gan.uv_report` (`mien_training/gan/uv_report.py`). Template:
{len(pos)} vertices, {len(tris)} triangles; boundary: one outer loop ({len(outer)} vertices) and
{len(loops) - 1} holes ({", ".join(str(len(lp)) for lp in loops if lp is not outer)} vertices: eyes and mouth).

![uv layouts](gan_uv.png)

Left: ICT UVs of the template; right: the chosen harmonic map. Top: triangles in uv space (outer
boundary blue, holes red); bottom: 64 x 64 pixel-centre coverage (white covered, grey covered by
the narrow face region = triangles with all corners < {ev}, red uncovered).

| layout | flipped triangles | coverage at 64x64 | overlap (area sum / covered, 256x256) | outer boundary on the square (fraction of its vertices) | image fraction on the narrow face | uv/3D area ratio p5 - p95 |
|---|---|---|---|---|---|---|
{rows}

## Decision

**Harmonic map, {chosen.weights} weights.** The ICT UVs are in fact nearly one-to-one on this face area
(no flipped triangle, overlap ratio close to 1; {len(conflicts)} vertices, {conflicts}, had two UV
values on two UDIM tiles in the OBJ and the corpus keeps one), but their outer boundary is not on the
square, so part of the 64 x 64 image is unused; the thesis (§5.4.1) maps the outer boundary onto the
unit square "to ensure full usage of the image domain", which the harmonic map does. The cotangent
(discrete harmonic) weights flip {cot.flipped} triangles (smallest signed area {sa.min():.2e}; all at the
mouth corners, where the lips fold into the mouth bag and obtuse angles make cotangent weights
negative), so Tutte's guarantee does not hold for them; the uniform (Tutte barycentric) weights are
provably flip-free for a convex boundary and give 0 flipped triangles, so `harmonic_uv(weights="auto")`
uses them. The holes are closed by a fan around a virtual centre vertex while solving; their
vertices are ordinary unknowns, and the pixels whose centre falls inside a (closed) hole are the
uncovered ones (mask 0, value 0 in the geometry image).

Trade-off (measured above): the uniform harmonic map spends a smaller part of the image on the
narrow face region than the ICT UVs (the neck/ear band along the square's perimeter is stretched,
and Tutte maps shrink the holes to a few pixels), and its uv/3D area ratio spreads more. We keep
it because it is the thesis' construction, is provably flip-free and uses the whole square; the
ICT layout is a reasonable alternative (``GeometryMapping`` accepts any one-to-one uv).
"""
    (a.out_dir / "gan_uv.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
