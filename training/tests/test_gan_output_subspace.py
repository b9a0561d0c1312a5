"""The output-subspace projection (``mien_training.gan.output_subspace``) and the bundle reader
(``export.gan_bundle.load_bundle_generator``) it starts from: the rank found on validation faces,
the folded generator equal to the projection of the original, idempotence, bad input. Tiny
synthetic faces and generators; the shipped bundle where it is in the checkout."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

TRAINING = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(TRAINING))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from mien_training.bundles.gan import load_bundle_generator  # noqa: E402
from mien_training.bundles.ort import ort_session  # noqa: E402
from mien_training.export.gan_bundle import (factor_priors, label_presets, round_generator_fp16,  # noqa: E402
                                             write_gan_bundle)
from mien_training.export.output_subspace_bundle import _replace_section  # noqa: E402
from mien_training.gan.output_subspace import (OutputSubspaceConfig, fit_output_subspace,  # noqa: E402
                                               project_faces, project_generator, subspace_residual_rms)
from test_gan_export import DIMS, TINY, grid_template, stand_in_meta, tiny_generator  # noqa: E402

torch.set_num_threads(1)
REPO = TRAINING.parent


def low_rank_faces(*, n: int, rank: int, seed: int, noise_mm: float = 0.0, n_v: int = TINY) -> np.ndarray:
    """Faces mean + sum_k a_k B_k (mm) with a fixed random basis of ``rank`` directions (seed 0) and
    random coefficients (``seed``); optional isotropic noise."""
    basis = np.random.default_rng(0).standard_normal((rank, n_v * 3))
    mean = np.random.default_rng(1).normal(0, 30.0, n_v * 3)
    rng = np.random.default_rng(seed)
    coef = rng.standard_normal((n, rank)) * np.linspace(3.0, 0.5, rank)
    x = mean + coef @ basis + rng.normal(0, noise_mm, (n, n_v * 3))
    return x.reshape(n, n_v, 3).astype(np.float32)


def test_the_rank_is_the_data_rank_found_on_validation_faces():
    train = low_rank_faces(n=200, rank=12, seed=2, noise_mm=0.001)
    val = low_rank_faces(n=40, rank=12, seed=3, noise_mm=0.001)
    sub = fit_output_subspace(train, val, config=OutputSubspaceConfig(tolerance_mm=0.05))
    assert sub.rank == 12
    assert sub.val_rms_mm <= 0.05 and sub.train_rms_mm <= 0.05
    assert np.allclose(sub.basis.T @ sub.basis, np.eye(12), atol=1e-4)   # orthonormal columns
    # a face of the subspace is left where it is, one off it is moved onto it
    assert subspace_residual_rms(val, sub) < 0.01
    off = val + np.random.default_rng(4).normal(0, 1.0, val.shape).astype(np.float32)
    assert subspace_residual_rms(off, sub) > 0.9
    assert subspace_residual_rms(project_faces(off, sub), sub) < 1e-3


def test_a_tighter_tolerance_needs_more_rank_and_an_unreachable_one_is_an_error():
    train = low_rank_faces(n=120, rank=10, seed=2, noise_mm=0.05)   # vertex rms of the noise: 0.087 mm
    val = low_rank_faces(n=30, rank=10, seed=3, noise_mm=0.05)
    loose = fit_output_subspace(train, val, config=OutputSubspaceConfig(tolerance_mm=3.0))
    tight = fit_output_subspace(train, val, config=OutputSubspaceConfig(tolerance_mm=0.1))
    assert loose.rank < tight.rank == 10
    with pytest.raises(ValueError, match="no rank"):
        fit_output_subspace(train, val, config=OutputSubspaceConfig(tolerance_mm=0.01, max_rank=50))


def test_bad_faces_are_refused():
    train = low_rank_faces(n=30, rank=4, seed=2)
    val = low_rank_faces(n=5, rank=4, seed=3)
    bad = train.copy()
    bad[3, 7, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        fit_output_subspace(bad, val)
    with pytest.raises(ValueError, match="n_v"):
        fit_output_subspace(train, val[:, :100])


def _subspace_off_the_generator(gen):
    """Prior codes, their faces and a subspace that does not hold them (fitted on other low-rank faces around them)."""
    g = torch.Generator().manual_seed(0)
    codes = gen.sample_codes(batch=64, generator=g)
    with torch.no_grad():
        faces = gen(**codes)
    base = faces.numpy().mean(0) - low_rank_faces(n=1, rank=20, seed=6)[0]
    train = (base + low_rank_faces(n=300, rank=20, seed=5)).astype(np.float32)
    val = (base + low_rank_faces(n=40, rank=20, seed=7)).astype(np.float32)
    return codes, faces, fit_output_subspace(train, val, config=OutputSubspaceConfig(tolerance_mm=0.5))


def test_the_folded_generator_makes_the_projection_of_the_original():
    gen = tiny_generator()
    codes, faces, sub = _subspace_off_the_generator(gen)
    assert subspace_residual_rms(faces, sub) > 1.0              # the original is far off that subspace
    folded = project_generator(gen, sub)
    with torch.no_grad():
        out = folded(**codes)
    want = project_faces(faces, sub)
    assert float((out - want).abs().max()) < 2e-3               # float32 folding of ~100 mm faces
    assert subspace_residual_rms(out, sub) < 1e-3
    with torch.no_grad():                                       # P(P(x)) = P(x)
        again = project_generator(folded, sub)(**codes)
    assert float((again - out).abs().max()) < 2e-3
    # the original is untouched
    with torch.no_grad():
        assert torch.equal(gen(**codes), faces)
    with pytest.raises(ValueError, match="vertices"):
        small = fit_output_subspace(low_rank_faces(n=50, rank=5, seed=5, n_v=100), low_rank_faces(n=10, rank=5, seed=7, n_v=100),
                                    config=OutputSubspaceConfig(tolerance_mm=0.5))
        project_generator(gen, small)


def test_a_generator_with_its_output_subspace_projects_inside_the_network_and_folds_to_the_plain_mlp(tmp_path):
    from mien_training.gan.checkpoint import GanMeta, load_generator, save_checkpoint
    from mien_training.gan.config import GanConfig

    gen = tiny_generator()
    codes, faces, sub = _subspace_off_the_generator(gen)
    gen.set_output_subspace(mean=sub.mean, basis=sub.basis)
    assert gen.has_output_subspace
    with torch.no_grad():
        out = gen(**codes)
        disp = gen.displacements(**codes)
    assert float((out - project_faces(faces, sub)).abs().max()) < 2e-3
    assert subspace_residual_rms(out, sub) < 1e-3
    assert torch.allclose(out, gen.reference + disp)           # the Laplacian term sees the projected face
    # gradients reach fc2 only through the subspace: the loss of an off-subspace direction has none
    gen.zero_grad()
    off = torch.randn(out.shape[1:], generator=torch.Generator().manual_seed(3))
    off = off - project_faces(off[None] + torch.from_numpy(sub.mean.astype(np.float32)).reshape(-1, 3), sub)[0] \
        + torch.from_numpy(sub.mean.astype(np.float32)).reshape(-1, 3)
    (gen(**codes) * off).sum().backward()
    assert float(gen.fc2.weight.grad.abs().max()) < 1e-3 * float(off.abs().max()) * 64
    # folded: a plain MLP (no buffers) with the same faces, the original untouched
    rng = torch.get_rng_state()
    plain = gen.folded()
    assert torch.equal(torch.get_rng_state(), rng)             # folding draws no random numbers
    assert not plain.has_output_subspace and "output_basis" not in plain.state_dict()
    with torch.no_grad():
        assert float((plain(**codes) - out).abs().max()) < 2e-3
        assert torch.equal(gen(**codes), out)
    # a checkpoint keeps the subspace
    meta = GanMeta(config=GanConfig(generator=gen.config), step=1, label_names={}, fixed_codes={}, ablation="none",
                   corpus_cache_key="k")
    save_checkpoint(tmp_path / "run", meta=meta, generator=gen)
    back, _ = load_generator(tmp_path / "run")
    assert back.has_output_subspace
    with torch.no_grad():
        assert torch.equal(back(**codes), out)
    # bad subspaces are refused
    with pytest.raises(ValueError, match="orthonormal"):
        tiny_generator().set_output_subspace(mean=sub.mean, basis=sub.basis * 2)
    with pytest.raises(ValueError, match="must be mean"):
        tiny_generator().set_output_subspace(mean=sub.mean[:-3], basis=sub.basis)
    bad = sub.basis.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        tiny_generator().set_output_subspace(mean=sub.mean, basis=bad)


def test_a_bundle_generator_computes_what_onnx_runtime_computes(tmp_path):
    gen16, _ = round_generator_fp16(generator=tiny_generator(seed=3), n_vertices=TINY)
    names, codes = stand_in_meta()
    presets = label_presets(label_names=names, fixed_codes=codes, factor_dims=DIMS)
    out = _tiny_bundle(tmp_path)                 # the same generator, names and codes
    bg = load_bundle_generator(out)
    assert bg.generator.factor_dims == DIMS and bg.generator.scale == gen16.scale
    assert [p["name"] for p in bg.presets] == [p["name"] for p in presets]
    for a, b in zip(bg.generator.state_dict().values(), gen16.state_dict().values()):
        assert torch.equal(a, b)                                 # fp16 weights read back exactly
    rng = np.random.default_rng(0)
    c = {f: rng.standard_normal((5, d)).astype(np.float32) for f, d in DIMS.items()}
    y = ort_session(out / "decoder.onnx").run(None, c)[0]
    with torch.no_grad():
        t = bg.generator(*(torch.from_numpy(c[f]) for f in DIMS)).numpy()
    assert np.abs(y - t).max() < 1e-3


def test_a_bundle_that_is_not_a_gan_is_refused():
    with pytest.raises(ValueError, match="is not gan"):
        load_bundle_generator(REPO / "assets" / "models" / "ict-mae")


def test_the_shipped_bundle_reads_back():
    bundle = REPO / "assets" / "models" / "ict-gan"
    if not (bundle / "decoder.onnx").is_file():
        pytest.skip(f"{bundle} is not in this checkout")
    bg = load_bundle_generator(bundle)
    rng = np.random.default_rng(1)
    c = {f: rng.standard_normal((3, d)).astype(np.float32) for f, d in bg.generator.factor_dims.items()}
    y = ort_session(bundle / "decoder.onnx").run(None, c)[0]
    with torch.no_grad():
        t = bg.generator(*(torch.from_numpy(c[f]) for f in bg.generator.factor_dims)).numpy()
    assert np.abs(y - t).max() < 1e-3


def test_card_sections_are_replaced_or_inserted():
    card = "# m\n\nintro\n\n## A\n\nold a\n\n## B\n\nb\n"
    out = _replace_section(card, "## A", ["## A", "", "new a", ""])
    assert "new a" in out and "old a" not in out and out.index("## A") < out.index("## B")
    ins = _replace_section(card, "## X", ["## X", "", "x", ""], before="## B")
    assert ins.index("## A") < ins.index("## X") < ins.index("## B")
    assert _replace_section(card, "## Y", ["## Y", "y"]).rstrip().endswith("y")


def _tiny_bundle(tmp_path) -> Path:
    gen16, _ = round_generator_fp16(generator=tiny_generator(seed=3), n_vertices=TINY)
    names, codes = stand_in_meta()
    out = tmp_path / "tiny-gan"
    write_gan_bundle(out=out, generator=gen16, factor_dims=DIMS, template=grid_template(),
                     priors=factor_priors(factor_dims=DIMS),
                     presets=label_presets(label_names=names, fixed_codes=codes, factor_dims=DIMS),
                     bundle_id="tiny-gan", model_card="# t\n")
    return out


def test_a_damaged_bundle_is_a_clear_error(tmp_path):
    from mien_training.gan.evaluate import BundleRowError, load_bundle_rows

    out = _tiny_bundle(tmp_path)
    (out / "decoder.onnx").write_bytes(b"\x08\x07not a protobuf" * 10)
    with pytest.raises(ValueError, match="not a readable ONNX model"):
        load_bundle_generator(out)
    with pytest.raises(BundleRowError, match="--bundle GAN x="):
        load_bundle_rows([("GAN x", out)], log=lambda m: None)
    (out / "decoder.onnx").unlink()
    with pytest.raises(ValueError, match="missing"):
        load_bundle_generator(out)
    (out / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot be read"):
        load_bundle_generator(out)


def test_a_bad_metrics_row_stops_the_projection_before_anything_is_written(tmp_path):
    import json

    from mien_training.export.output_subspace_bundle import project_bundle

    out = _tiny_bundle(tmp_path)
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    metrics = tmp_path / "m.json"
    metrics.write_text(json.dumps({"results": {"other row": {}}}))
    with pytest.raises(ValueError, match="no row"):
        project_bundle(bundle=out, out=out, metrics_path=metrics, metrics_row="GAN (projected)", log=lambda m: None)
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
