"""Heightmap (docs/heightmap.md v1), its Rust-twin fixture and augmentation."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from mien_training.augment import AugmentConfig, augment_mesh, augmented_heightmap, corrupt_heightmap
from mien_training.config import HeightmapSpec
from mien_training.heightmap import (DEFAULT_HEIGHTMAP_SPEC, fixture_case, pixel_centers, rasterize_depth,
                                     render_heightmap, render_heightmaps)

from conftest import FIXTURES

SPEC = HeightmapSpec(resolution=16, center_mm=(1.0, -2.0), extent_mm=40.0, z_near_mm=50.0, z_far_mm=-10.0)


def quad(x0, x1, y0, y1, z=lambda x, y: 0.0 * x):
    v = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    v = np.c_[v, z(v[:, 0], v[:, 1])]
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_pixel_centres_follow_the_spec():
    xs, ys = pixel_centers(SPEC)
    assert xs[0] == pytest.approx(1.0 - 20.0 + 1.25) and ys[0] == pytest.approx(-2.0 + 20.0 - 1.25)
    assert np.all(np.diff(xs) > 0) and np.all(np.diff(ys) < 0)      # row 0 at the top


def test_plane_at_known_z_gives_constant_value():
    v, t = quad(-100, 100, -100, 100, z=lambda x, y: 0 * x + 20.0)
    img = render_heightmap(v, t, spec=SPEC)
    assert img.dtype == np.float32 and img.shape == (16, 16)
    assert np.all(img == np.float32((20.0 + 10.0) / 60.0))


def test_tilted_plane_gives_linear_ramp():
    v, t = quad(-100, 100, -100, 100, z=lambda x, y: 0.3 * x - 0.2 * y + 15.0)
    img = render_heightmap(v, t, spec=SPEC).astype(np.float64)
    xs, ys = pixel_centers(SPEC)
    expect = (0.3 * xs[None, :] - 0.2 * ys[:, None] + 15.0 + 10.0) / 60.0
    np.testing.assert_allclose(img, expect, atol=1e-6)
    assert np.abs(np.diff(img, 2, axis=1)).max() < 1e-6 and np.abs(np.diff(img, 2, axis=0)).max() < 1e-6


def test_uncovered_pixels_are_zero_and_clamping():
    v, t = quad(-5, 6, -8, 3, z=lambda x, y: 0 * x + 200.0)            # in front of z_near: clamps to 1
    img = render_heightmap(v, t, spec=SPEC)
    depth = rasterize_depth(v, t, spec=SPEC)
    cov = np.isfinite(depth)
    assert 0 < cov.sum() < 256
    assert np.all(img[~cov] == 0.0) and np.all(img[cov] == 1.0)
    v2, t2 = quad(-100, 100, -100, 100, z=lambda x, y: 0 * x - 50.0)    # behind z_far: 0 but covered
    assert np.all(render_heightmap(v2, t2, spec=SPEC) == 0.0)
    assert np.isfinite(rasterize_depth(v2, t2, spec=SPEC)).all()


def test_back_faces_front_most_and_degenerate():
    v, t = quad(-100, 100, -100, 100, z=lambda x, y: 0 * x + 5.0)
    a = render_heightmap(v, t, spec=SPEC)
    b = render_heightmap(v, t[:, ::-1], spec=SPEC)                     # reversed orientation
    np.testing.assert_array_equal(a, b)
    v2, t2 = quad(-3, 4, -4, 2, z=lambda x, y: 0 * x + 30.0)
    both_v = np.concatenate([v, v2])
    both_t = np.concatenate([t, t2 + 4])
    img = render_heightmap(both_v, both_t, spec=SPEC)
    img_rev = render_heightmap(both_v, both_t[::-1], spec=SPEC)        # order does not matter
    np.testing.assert_array_equal(img, img_rev)
    assert img.max() == np.float32(40.0 / 60.0) and img.min() == np.float32(15.0 / 60.0)
    degenerate = np.array([[0, 0, 40.0], [5, 5, 40.0], [10, 10, 40.0]])
    img2 = render_heightmap(np.concatenate([v, degenerate]), np.concatenate([t, [[4, 5, 6]]]), spec=SPEC)
    np.testing.assert_array_equal(img2, a)


def test_batch_and_empty():
    v, t = quad(-100, 100, -100, 100, z=lambda x, y: 0.1 * x)
    b = render_heightmaps(np.stack([v, v + [0, 0, 5]]), t, spec=SPEC)
    assert b.shape == (2, 16, 16) and (b[1] > b[0]).all()
    assert np.all(render_heightmap(v, np.zeros((0, 3), int), spec=SPEC) == 0)


def test_rust_twin_fixture_is_current():
    path = FIXTURES / "heightmap_case.json"
    assert path.is_file(), "regenerate: python -m mien_training.heightmap --write-fixture tests/fixtures/heightmap_case.json"
    case = json.loads(path.read_text())
    fresh = fixture_case()
    assert case["spec"] == fresh["spec"]
    # the fixture's mesh is made with numpy's trigonometry, whose last bit differs between CPUs / builds
    # (seen: 18.840169797139296 vs ...303 mm on an AMD EPYC): equal to 1e-9 mm, the image to float32 rounding
    assert case["triangles"] == fresh["triangles"]
    np.testing.assert_allclose(np.asarray(case["vertices"]), np.asarray(fresh["vertices"]), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(case["expected"], np.float32), np.asarray(fresh["expected"], np.float32),
                               rtol=0, atol=1e-5)
    spec = HeightmapSpec.from_manifest(case["spec"])
    img = render_heightmap(np.asarray(case["vertices"]), np.asarray(case["triangles"]), spec=spec)
    np.testing.assert_array_equal(img, np.asarray(case["expected"], np.float32))
    cov = np.asarray(case["covered"])
    assert 0 < cov.sum() < cov.size and (img[~cov] == 0).all()


def test_speed_9409_vertex_mesh_at_128():
    g = np.linspace(-90, 90, 97)
    xx, yy = np.meshgrid(g, g * 1.5)
    v = np.stack([xx.ravel(), yy.ravel(), 40 * np.cos(xx.ravel() / 60) * np.cos(yy.ravel() / 90)], 1)
    r, c = np.meshgrid(np.arange(96), np.arange(96), indexing="ij")
    a = (r * 97 + c).ravel()
    t = np.concatenate([np.stack([a, a + 1, a + 98], 1), np.stack([a, a + 98, a + 97], 1)])
    assert len(v) == 9409
    render_heightmap(v, t, spec=DEFAULT_HEIGHTMAP_SPEC)
    ts = []
    for _ in range(3):
        t0 = time.perf_counter()
        render_heightmap(v, t, spec=DEFAULT_HEIGHTMAP_SPEC)
        ts.append(time.perf_counter() - t0)
    assert min(ts) < 0.2


def test_default_spec_fits_the_corpus(small_corpus):
    s = DEFAULT_HEIGHTMAP_SPEC
    assert HeightmapSpec.from_manifest(s.to_manifest()) == s
    bb = small_corpus.stats["bbox_mm"]
    lo, hi = np.asarray(bb["eval_min"]), np.asarray(bb["eval_max"])
    half = s.extent_mm / 2
    margin = 0.04 * s.extent_mm
    assert lo[0] > s.center_mm[0] - half + margin and hi[0] < s.center_mm[0] + half - margin
    assert lo[1] > s.center_mm[1] - half + margin and hi[1] < s.center_mm[1] + half - margin
    assert s.z_far_mm < lo[2] and hi[2] < s.z_near_mm
    tri = small_corpus.template.triangles
    narrow = tri[(tri < small_corpus.eval_vertex_count).all(axis=1)]
    for k in (0, small_corpus.sample_count - 1):
        img = render_heightmap(np.asarray(small_corpus.vertices[k]), narrow, spec=s)
        assert img[[0, -1]].max() == 0 and img[:, [0, -1]].max() == 0    # the narrow face stays inside
        assert (img > 0).mean() > 0.2


# ---------------------------------------------------------------------------- augmentation
def _face():
    g = np.linspace(-70, 70, 41)
    xx, yy = np.meshgrid(g, g * 1.4)
    v = np.stack([xx.ravel(), yy.ravel(), 50 - (xx.ravel() ** 2 + 0.5 * yy.ravel() ** 2) / 150], 1)
    r, c = np.meshgrid(np.arange(40), np.arange(40), indexing="ij")
    a = (r * 41 + c).ravel()
    return v, np.concatenate([np.stack([a, a + 1, a + 42], 1), np.stack([a, a + 42, a + 41], 1)])


def test_augmentation_is_seeded_and_bounded():
    v, t = _face()
    spec = HeightmapSpec(resolution=64, center_mm=(0, 0), extent_mm=260, z_near_mm=80, z_far_mm=-60)
    cfg = AugmentConfig()
    a, am = augmented_heightmap(v, t, spec=spec, rng=np.random.default_rng(7), config=cfg)
    b, bm = augmented_heightmap(v, t, spec=spec, rng=np.random.default_rng(7), config=cfg)
    np.testing.assert_array_equal(a, b)
    assert am.extras == bm.extras and am.angles_deg == bm.angles_deg
    c, _ = augmented_heightmap(v, t, spec=spec, rng=np.random.default_rng(8), config=cfg)
    assert not np.array_equal(a, c)
    rng = np.random.default_rng(0)
    for _ in range(40):
        m = augment_mesh(v, t, rng=rng, config=cfg)
        assert max(abs(x) for x in m.angles_deg) <= 10.0 and sum(x != 0 for x in m.angles_deg) <= 1
        assert 0.95 <= m.scale <= 1.05
        np.testing.assert_allclose(m.vertices[: len(v)], v @ (m.scale * m.rotation).T)
        assert a.dtype == np.float32 and 0 <= a.min() and a.max() <= 1


def test_extra_geometry_and_holes():
    v, t = _face()
    spec = HeightmapSpec(resolution=64, center_mm=(0, -30), extent_mm=320, z_near_mm=80, z_far_mm=-80)
    clean = render_heightmap(v, t, spec=spec)
    on = AugmentConfig(p_neck=1.0, p_shoulders=1.0, p_hair=1.0, p_holes=0.0, depth_noise_mm=0.0, max_rotation_deg=0.0,
                       scale_range=(1.0, 1.0))
    img, m = augmented_heightmap(v, t, spec=spec, rng=np.random.default_rng(1), config=on)
    assert set(m.extras) == {"neck", "shoulders", "hair"}
    assert (img > 0).sum() > (clean > 0).sum()                          # neck/shoulders below the face
    holes = AugmentConfig(p_holes=1.0, depth_noise_mm=0.0)
    h = corrupt_heightmap(clean, rng=np.random.default_rng(2), config=holes, spec=spec)
    assert (h == 0).sum() > (clean == 0).sum() and ((h == clean) | (h == 0)).all()
    noisy = corrupt_heightmap(clean, rng=np.random.default_rng(3), config=AugmentConfig(p_holes=0.0), spec=spec)
    assert (noisy[clean == 0] == 0).all() and np.abs(noisy - clean).max() > 0


def test_rasterize_attributes_interpolate_the_front_most_surface():
    """Interpolated vertex positions reproduce the pixel centres and the depth image (so the
    attribute comes from the front-most of two stacked surfaces); 0 where nothing covers."""
    from mien_training.heightmap import rasterize
    rng = np.random.default_rng(1)
    g = np.stack(np.meshgrid(np.linspace(-40, 40, 15), np.linspace(-50, 50, 17), indexing="xy"), -1).reshape(-1, 2)
    front = np.concatenate([g + rng.normal(scale=1.5, size=g.shape), 20 * np.cos(g[:, :1] / 30) + rng.normal(size=(len(g), 1))], 1)
    back = front - [0.0, 0.0, 30.0]
    grid = np.asarray([[a, a + 1, a + 15] for i in range(16) for j in range(14) for a in [i * 15 + j]]
                      + [[a + 1, a + 16, a + 15] for i in range(16) for j in range(14) for a in [i * 15 + j]])
    v = np.concatenate([back, front])
    tris = np.concatenate([grid, grid + len(back)])              # the back surface is drawn first
    spec = HeightmapSpec(resolution=48, center_mm=(2.0, -3.0), extent_mm=120.0, z_near_mm=40.0, z_far_mm=-10.0)
    depth, att = rasterize(v, tris, spec=spec, attributes=v)
    assert np.array_equal(depth, rasterize_depth(v, tris, spec=spec))
    cov = np.isfinite(depth)
    assert 100 < cov.sum() < cov.size
    xs, ys = pixel_centers(spec)
    np.testing.assert_allclose(att[..., 0][cov], np.broadcast_to(xs[None, :], cov.shape)[cov], atol=1e-9)
    np.testing.assert_allclose(att[..., 1][cov], np.broadcast_to(ys[:, None], cov.shape)[cov], atol=1e-9)
    np.testing.assert_allclose(att[..., 2][cov], depth[cov], atol=1e-9)
    assert (att[~cov] == 0).all()
    assert rasterize(v, tris, spec=spec)[1] is None

