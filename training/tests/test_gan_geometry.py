"""GAN: harmonic UV parameterisation, geometry mapping layer (eq. 5.5), Laplacian (eq. 5.12)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gan_synthetic import ring_mesh
from mien_training.classifier.render import rasterize
from mien_training.gan.geometry_mapping import GeometryMapping
from mien_training.gan.losses import LaplacianRegularizer, cotangent_laplacian
from mien_training.gan.uv_parameterization import boundary_loops, flipped_triangles, harmonic_uv


@pytest.fixture(scope="module")
def template():
    """The corpus template (positions, triangles); skips where ../shared / the corpus is absent."""
    from conftest import _ict_dir
    if _ict_dir() is None:
        pytest.skip("ICT Face Model (../shared/data/ict-facekit) not present: template tests skipped")
    from mien_training.corpus.ict import load_ict
    from mien_training.corpus.template import make_template
    t = make_template(load_ict(path=_ict_dir()))
    return np.asarray(t.positions, np.float64), np.asarray(t.triangles, np.int64)


def _check_harmonic(pos, tris):
    h = harmonic_uv(pos, tris)
    uv = h.uv
    assert h.flipped == 0 and flipped_triangles(uv, tris) == 0
    assert uv.min() >= 0.0 and uv.max() <= 1.0
    ob = uv[h.outer_loop]
    on_edge = np.minimum(np.minimum(ob[:, 0], 1 - ob[:, 0]), np.minimum(ob[:, 1], 1 - ob[:, 1]))
    assert np.abs(on_edge).max() < 1e-12          # the outer loop lies on the square's perimeter
    inner = np.setdiff1d(np.arange(len(pos)), h.outer_loop)
    ib = uv[inner]
    assert np.minimum(np.minimum(ib[:, 0], 1 - ib[:, 0]), np.minimum(ib[:, 1], 1 - ib[:, 1])).min() > 0
    # all four corners of the square are reached by the boundary polygon's extent
    assert np.allclose(ob.min(0), 0) and np.allclose(ob.max(0), 1)
    return h


def test_harmonic_uv_synthetic_grid_with_hole():
    pos, tris = ring_mesh(hole=True)
    assert len(boundary_loops(tris)) == 2
    h = _check_harmonic(pos, tris)
    assert len(h.hole_loops) == 1


def test_harmonic_uv_template(template):
    pos, tris = template
    h = _check_harmonic(pos, tris)
    assert len(h.hole_loops) == 3          # mouth and two eyes


def _compare_with_rasterizer(uv, tris, pos, size):
    gm = GeometryMapping(uv=uv, triangles=tris, size=size)
    img = gm(torch.tensor(pos[None], dtype=torch.float64))[0].numpy().transpose(1, 2, 0)
    xy = np.c_[uv, np.zeros(len(uv))]
    zb, att = rasterize(xy, tris, resolution=size, center_mm=(0.5, 0.5), extent_mm=1.0, attributes=pos)
    cov = np.isfinite(zb)
    mine = gm.mask.numpy() > 0
    # the two rules (tolerances 1e-9 vs 1e-6) may differ only on pixel centres lying on an edge
    assert (cov != mine).sum() <= max(1, size * size // 1000)
    both = cov & mine
    assert both.sum() > 0.9 * size * size * cov.mean()
    assert np.abs(img[both] - att[both]).max() < 1e-6 * max(1.0, np.abs(pos).max())
    assert np.all(img[~mine] == 0)
    return gm


def test_geometry_mapping_matches_independent_rasterizer_synthetic():
    pos, tris = ring_mesh(hole=True)
    uv = harmonic_uv(pos, tris).uv
    gm = _compare_with_rasterizer(uv, tris, pos, 32)
    assert gm.coverage < 1.0     # the hole is not covered


def test_geometry_mapping_matches_independent_rasterizer_template(template):
    pos, tris = template
    uv = harmonic_uv(pos, tris).uv
    gm = _compare_with_rasterizer(uv, tris, pos, 64)
    assert gm.coverage > 0.99


def test_geometry_mapping_gradient_reaches_vertices():
    pos, tris = ring_mesh(hole=False)
    uv = harmonic_uv(pos, tris).uv
    gm = GeometryMapping(uv=uv, triangles=tris, size=16)
    v = torch.tensor(pos[None], dtype=torch.float64, requires_grad=True)
    w = torch.randn(1, 3, 16, 16, dtype=torch.float64)
    (gm(v) * w).sum().backward()
    # expected gradient: each pixel spreads its weight to its triangle's corners by barycentrics
    exp = np.zeros_like(pos)
    vi = gm.vertex_index.numpy()
    bw = gm.weight.numpy()
    ww = w[0].numpy().reshape(3, -1).T
    for k in range(3):
        np.add.at(exp, vi[:, k], bw[:, k:k + 1] * ww)
    assert np.allclose(v.grad[0].numpy(), exp, atol=1e-10)
    assert (np.abs(v.grad[0].numpy()).sum(1) > 0).mean() > 0.3


def test_laplacian_of_constant_displacement_is_zero_and_of_noise_is_not():
    pos, tris = ring_mesh(hole=True)
    reg = LaplacianRegularizer(positions=pos, triangles=tris, unit_mm=1.0)
    const = torch.tensor([[1.5, -2.0, 0.25]], dtype=torch.float32).expand(2, len(pos), 3).contiguous()
    assert reg(const).item() < 1e-10
    noise = torch.randn(2, len(pos), 3)
    assert reg(noise).item() > 1e-2


def test_cotangent_laplacian_is_exact_for_linear_fields_on_a_plane():
    pos, tris = ring_mesh(hole=False, bump=0.0)
    r, c, v, mass = cotangent_laplacian(pos, tris)
    n = len(pos)
    lap = np.zeros((n, n))
    np.add.at(lap, (r, c), v)
    f = 0.3 * pos[:, 0] - 0.7 * pos[:, 1] + 2.0
    interior = np.setdiff1d(np.arange(n), boundary_loops(tris)[0])
    assert np.abs(lap[interior] @ f).max() < 1e-9
    ob = pos[boundary_loops(tris)[0], :2]
    poly = 0.5 * abs(np.sum(ob[:, 0] * np.roll(ob[:, 1], -1) - np.roll(ob[:, 0], -1) * ob[:, 1]))
    assert mass.sum() == pytest.approx(poly)   # lumped areas add up to the mesh area (mm^2)


def test_area_weighted_laplacian_weighs_vertices_by_their_area():
    pos, tris = ring_mesh(hole=True)
    _, _, _, mass = cotangent_laplacian(pos, tris)
    area = LaplacianRegularizer(positions=pos, triangles=tris, unit_mm=1.0, weighting="area")
    vertex = LaplacianRegularizer(positions=pos, triangles=tris, unit_mm=1.0, weighting="vertex")
    d = torch.randn(3, len(pos), 3, generator=torch.Generator().manual_seed(0))
    per = area.per_vertex(d).numpy()
    assert area(d).item() == pytest.approx(float((per * mass / mass.sum()).sum()), rel=1e-5)
    assert vertex(d).item() == pytest.approx(float(per.mean()), rel=1e-5)
    const = torch.tensor([[1.5, -2.0, 0.25]]).expand(2, len(pos), 3).contiguous()
    assert area(const).item() < 1e-10
    # noise on the innermost ring (the smallest vertex areas): the vertex average counts it far
    # more than the area weighting, which counts each vertex by the surface it stands for
    inner = torch.zeros(1, len(pos), 3)
    inner[0, :16] = torch.randn(16, 3, generator=torch.Generator().manual_seed(1))
    assert vertex(inner).item() > 2.0 * area(inner).item()
    with pytest.raises(ValueError, match="weighting"):
        LaplacianRegularizer(positions=pos, triangles=tris, weighting="uniform")


def test_configs_saved_before_the_area_weighting_read_as_the_vertex_average():
    from mien_training.gan.config import GanConfig, gan_config_from_dict, gan_config_to_dict
    new = gan_config_to_dict(GanConfig())
    assert gan_config_from_dict(new).loss.laplacian_weighting == "area"
    old = {**new, "loss": {k: v for k, v in new["loss"].items() if k != "laplacian_weighting"}}
    old["loss"]["laplacian_unit_mm"] = 20.0
    lc = gan_config_from_dict(old).loss
    assert (lc.laplacian_weighting, lc.laplacian_unit_mm) == ("vertex", 20.0)
