"""Face-model adapters of mien_training.evaluation (fast, CPU)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mien_training.evaluation.face_models import (GanFaceModel, LinearFaceModel, MultilinearFaceModel, REPO_ROOT,
                                                  decode_numpy, load_mae_bundle, sample_with_shared)

BUNDLE = REPO_ROOT / "assets" / "models" / "ict-mae"


@pytest.mark.skipif(not (BUNDLE / "multilinear.bin").is_file(), reason="ict-mae bundle not present")
def test_mae_torch_matches_onnx_decoder():
    ort = pytest.importorskip("onnxruntime")
    m = load_mae_bundle(BUNDLE)
    man = json.loads((BUNDLE / "manifest.json").read_text())
    assert m.factor_dims == {f["name"]: f["dim"] for f in man["factors"]}
    codes = m.sample_codes(4, generator=torch.Generator().manual_seed(3))
    ours = decode_numpy(m, codes)
    sess = ort.InferenceSession(str(BUNDLE / "decoder.onnx"))
    ref = sess.run(None, {k: v.numpy() for k, v in codes.items()})[0]
    assert ours.shape == ref.shape == (4, man["template"]["vertex_count"], 3)
    assert np.abs(ours - ref).max() < 1e-3          # mm (ONNX evaluates the same fp32 tensors)
    assert np.abs(ours - ref).max() < 1e-2 * np.abs(ours - ours.mean(0)).max()


def _tiny_multilinear(seed=0):
    rng = np.random.default_rng(seed)
    n, r, di, de = 30, 8, 5, 4
    return MultilinearFaceModel(name="t", mean=rng.normal(size=3 * n), basis=rng.normal(size=(3 * n, r)),
                                core=rng.normal(size=(r, di, de)), prior_mean={"identity": rng.normal(size=di),
                                                                               "expression": rng.normal(size=de)},
                                prior_std={"identity": rng.uniform(0.5, 2, di), "expression": rng.uniform(0.5, 2, de)})


def test_multilinear_decode_formula_subset_and_gradient():
    m = _tiny_multilinear()
    c = m.sample_codes(3, generator=torch.Generator().manual_seed(0))
    x = m.decode(c)
    wi, we = c["identity"].double().numpy(), c["expression"].double().numpy()
    core = m.core.double().numpy()
    y = np.einsum("rij,bi,bj->br", core, wi, we)
    ref = m.mean.double().numpy().reshape(1, -1) + y @ m.basis.double().numpy().reshape(-1, core.shape[0]).T
    assert np.allclose(x.double().numpy().reshape(3, -1), ref, atol=1e-3)
    idx = torch.tensor([4, 0, 17])
    assert torch.allclose(m.decode(c, vertices=idx), x[:, idx])
    u = {k: v.clone().requires_grad_(True) for k, v in m.to_normalized(c).items()}
    m.decode(m.to_raw(u)).sum().backward()
    assert all(v.grad is not None and v.grad.abs().sum() > 0 for v in u.values())


def test_normalized_raw_round_trip_and_prior_units():
    m = _tiny_multilinear()
    c = m.sample_codes(20000, generator=torch.Generator().manual_seed(1))
    u = m.to_normalized(c)
    back = m.to_raw(u)
    for k in c:
        assert torch.allclose(back[k], c[k], atol=1e-5)
        assert abs(float(u[k].mean())) < 0.05 and abs(float(u[k].std()) - 1) < 0.05   # prior -> N(0, I)


def test_sample_with_shared_copies_only_the_shared_factors():
    m = _tiny_multilinear()
    g = torch.Generator().manual_seed(2)
    a = m.sample_codes(3, generator=g)
    p = sample_with_shared(m, a, repeats=4, shared=("identity",), generator=g)
    assert torch.equal(p["identity"], a["identity"].repeat_interleave(4, 0))
    assert not torch.allclose(p["expression"], a["expression"].repeat_interleave(4, 0))


def test_gan_adapter_subset_matches_full_forward():
    from mien_training.gan.config import GeneratorConfig
    from mien_training.gan.generator import Generator

    torch.manual_seed(0)
    gen = Generator(reference=np.random.default_rng(0).normal(size=(40, 3)), config=GeneratorConfig())
    m = GanFaceModel(name="g", generator=gen)
    assert m.factor_dims == {"identity": 65, "expression": 20, "viseme": 10, "noise": 5}
    assert m.expression_factors == ("expression", "viseme") and m.nuisance_factors == ("noise",)
    c = m.sample_codes(5, generator=torch.Generator().manual_seed(0))
    full = m.decode(c)
    assert torch.allclose(full, gen(**c), atol=1e-6)
    idx = torch.tensor([3, 39, 0])
    assert torch.allclose(m.decode(c, vertices=idx), full[:, idx], atol=1e-5)


def test_gan_adapter_decodes_a_generator_with_its_output_subspace_on_vertex_subsets_too():
    """A generator trained with its output subspace: the adapter's row-subset decode (the landmark fit's) gives the
    projected faces, not fc2's unprojected rows."""
    from mien_training.gan.config import GeneratorConfig
    from mien_training.gan.generator import Generator

    torch.manual_seed(0)
    gen = Generator(reference=np.random.default_rng(0).normal(size=(40, 3)), config=GeneratorConfig())
    with torch.no_grad():
        gen.fc2.weight.normal_(0, 0.3)
    basis = np.linalg.qr(np.random.default_rng(2).normal(size=(120, 6)))[0]
    gen.set_output_subspace(mean=np.random.default_rng(3).normal(size=120), basis=basis)
    m = GanFaceModel(name="g", generator=gen)
    c = m.sample_codes(5, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        want = gen(**c)
    assert torch.allclose(m.decode(c), want, atol=1e-4)
    idx = torch.tensor([3, 39, 0])
    assert torch.allclose(m.decode(c, vertices=idx), want[:, idx], atol=1e-4)
    plain_rows = gen.reference[idx] + (gen.fc2(gen.act(gen.fc1(gen.latent(**c)))) * gen.scale).reshape(5, 40, 3)[:, idx]
    assert float((plain_rows - want[:, idx]).abs().max()) > 0.1     # the unprojected rows differ


def test_linear_decode_is_additive():
    rng = np.random.default_rng(0)
    n = 20
    m = LinearFaceModel(name="l", mean=rng.normal(size=(n, 3)), id_basis=np.linalg.qr(rng.normal(size=(3 * n, 4)))[0],
                        exp_basis=np.linalg.qr(rng.normal(size=(3 * n, 3)))[0],
                        prior_mean={"identity": np.zeros(4), "expression": np.zeros(3)},
                        prior_std={"identity": np.ones(4), "expression": np.ones(3)})
    c = m.sample_codes(2, generator=torch.Generator().manual_seed(0))
    z = {"identity": torch.zeros(2, 4), "expression": torch.zeros(2, 3)}
    x, x0 = m.decode(c), m.decode(z)
    xi = m.decode({"identity": c["identity"], "expression": z["expression"]})
    xe = m.decode({"identity": z["identity"], "expression": c["expression"]})
    assert torch.allclose(x - x0, (xi - x0) + (xe - x0), atol=1e-5)


def test_gan_adapter_slice_and_decode_numpy_region():
    from mien_training.gan.config import GeneratorConfig
    from mien_training.gan.generator import Generator

    torch.manual_seed(1)
    m = GanFaceModel(name="g", generator=Generator(reference=np.random.default_rng(1).normal(size=(40, 3)),
                                                   config=GeneratorConfig()))
    c = m.sample_codes(3, generator=torch.Generator().manual_seed(0))
    full = m.decode(c)
    assert torch.allclose(m.decode(c, vertices=slice(5, 25)), full[:, 5:25], atol=1e-5)
    assert np.allclose(decode_numpy(m, c, vertex_count=30, batch=2), full[:, :30].numpy(), atol=1e-5)
    mm = _tiny_multilinear()
    cm = mm.sample_codes(3, generator=torch.Generator().manual_seed(0))
    assert np.allclose(decode_numpy(mm, cm, vertex_count=7), mm.decode(cm)[:, :7].numpy(), atol=1e-5)


def test_fast_normal_map_matches_the_classifier_renderer():
    from mien_training.classifier.expression_classifier import NormalMapRenderer
    from mien_training.evaluation.render import fast_normal_map

    # a bumpy height field grid, triangulated
    k = 20
    yy, xx = np.mgrid[0:k, 0:k].astype(np.float64)
    v = np.stack([xx * 5, yy * 5, 3 * np.sin(xx / 3) * np.cos(yy / 4)], -1).reshape(-1, 3)
    q = (np.arange(k - 1)[:, None] * k + np.arange(k - 1)[None]).reshape(-1)
    tris = np.concatenate([np.stack([q, q + 1, q + k], 1), np.stack([q + 1, q + k + 1, q + k], 1)])
    r = NormalMapRenderer(tris, len(v), v, resolution=24)
    ref = r(v + 0.3)
    ours = fast_normal_map(r, v + 0.3)
    assert ref.shape == ours.shape == (3, 24, 24) and np.abs(ref).sum() > 10
    assert np.allclose(ours, ref, atol=1e-5)
