"""The closed-form unit-tensor decoder (mae.unit_tensor), the rigs it is built from (corpus.rigs), the
exact presets (corpus.presets) and ALS from the contained additive model (mae.fitting)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mien_training.corpus.presets import SIGMA_SPAN, arkit_presets, expression_prior
from mien_training.corpus.rigs import IdentityRigs
from mien_training.mae.eval_models import LinearEval, MultilinearEval
from mien_training.mae.unit_tensor import fit_additive, fit_unit_tensor

NAMES = ("jawOpen", "mouthClose", "mouthSmile_L")


def _rigs(k=12, n=40, e=3, d=4, interaction=0.3, seed=0) -> IdentityRigs:
    """Neutrals affine in a d-dim identity code a, units = base units + interaction * a-linear terms."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(k, d))
    mean, modes = rng.normal(size=(n, 3)) * 50, rng.normal(size=(d, n, 3)) * 5
    base, inter = rng.normal(size=(e, n, 3)) * 3, rng.normal(size=(d, e, n, 3))
    neutral = mean + np.einsum("ki,ivc->kvc", a, modes)
    units = base[None] + interaction * np.einsum("ki,ievc->kevc", a, inter)
    return IdentityRigs(np.arange(k), neutral.astype(np.float32), units.astype(np.float32), NAMES[:e])


def _eval(model, n):
    t = model.decoder.numpy_tensors()
    return MultilinearEval("m", t["mean"], t["basis"], t["core"], region_vertices=n, constant_terms=True)


def test_unit_tensor_reproduces_every_training_rig_and_codes_are_the_weights():
    rigs = _rigs()
    k, e, n, _ = rigs.units.shape
    m = fit_unit_tensor(rigs, d_id=4, rank=4 + 3 + 12, interaction_ridge=0.0)
    dec = m.decoder
    assert dec.constant_terms and dec.core.shape == (19, 5, 4) and dec.d_exp == e
    rng = np.random.default_rng(1)
    w = rng.uniform(0, 1, size=(k, e))
    with torch.no_grad():
        x = dec(torch.as_tensor(m.identity_codes, dtype=torch.float32), torch.as_tensor(w, dtype=torch.float32)).double()
        x0 = dec(torch.as_tensor(m.identity_codes, dtype=torch.float32), torch.zeros(k, e)).double()
    want = np.stack([rigs.faces(i, w[i])[0] for i in range(k)])
    assert np.abs(x.numpy() - want).max() < 1e-3                       # mm: exact model, float32 weights
    assert np.abs(x0.numpy() - rigs.neutral).max() < 1e-3             # w_exp = 0 is each identity's neutral
    np.testing.assert_allclose(m.identity_codes.std(0), 1.0, atol=1e-9)


def test_the_vertex_mode_keeps_the_additive_part_exactly_whatever_the_rank():
    rigs = _rigs(interaction=0.5)
    m = fit_unit_tensor(rigs, d_id=4, rank=7, interaction_ridge=0.0)  # no room for interactions
    t = m.decoder.numpy_tensors()
    # the mean units (constant identity slice) are reproduced exactly
    units = (t["basis"].astype(np.float64) @ t["core"][:, 0, 1:].astype(np.float64)).T.reshape(3, -1, 3)
    np.testing.assert_allclose(units, rigs.units.mean(0), atol=1e-3)
    with pytest.raises(ValueError, match="additive"):
        fit_unit_tensor(rigs, d_id=4, rank=6)


def test_fit_from_the_additive_start_is_never_worse_than_the_additive_model():
    rigs = _rigs(k=15, interaction=0.4, seed=3)
    train = IdentityRigs(rigs.identity_ids[:12], rigs.neutral[:12], rigs.units[:12], rigs.names)
    n = rigs.neutral.shape[1]
    mae = _eval(fit_unit_tensor(train, d_id=4, rank=30, interaction_ridge=0.01), n)
    add = fit_additive(train.neutral, train.units.mean(0), train.identity_ids, d_id=4)
    lin = _eval(add, n)
    rng = np.random.default_rng(2)
    x = np.concatenate([rigs.faces(k, rng.uniform(0, 1, size=(4, 3))) for k in range(12, 15)]).reshape(12, -1)
    errs = {}
    for name, model in (("mae", mae), ("additive", lin)):
        w0 = model.fitter.additive_start(x)
        a, b = model.fit(x, w_id0=w0[0], w_exp0=w0[1], iters=20)
        errs[name] = np.linalg.norm(model.decode(a, b) - x.reshape(12, n, 3), axis=-1).mean()
        start = np.linalg.norm(model.decode(w0[0].numpy(), w0[1].numpy()) - x.reshape(12, n, 3), axis=-1).mean()
        assert errs[name] <= start + 1e-9
    assert errs["mae"] < 0.5 * errs["additive"], errs
    # the additive bundle form equals the plain additive model
    t = add.decoder.numpy_tensors()
    plain = LinearEval("l", t["mean"], t["basis"] @ t["core"][:, 1:, 0], t["basis"] @ t["core"][:, 0, 1:], region_vertices=n)
    assert np.abs(plain.decode(np.ones((1, 4)), np.ones((1, 3))) - lin.decode(np.ones((1, 4)), np.ones((1, 3)))).max() < 1e-3


def test_presets_are_exact_arkit_codes_and_the_prior_spans_the_data():
    names = ["jawOpen", "mouthClose", "mouthSmile_L", "mouthSmile_R"]
    ps = {p["name"]: p for p in arkit_presets(names, partial=True)}
    assert set(ps) == {"neutral", *names}                 # recipes needing other units are left out
    np.testing.assert_array_equal(ps["mouthSmile_L"]["code"], [0, 0, 1, 0])
    np.testing.assert_array_equal(ps["mouthClose"]["code"], [1, 1, 0, 0])
    np.testing.assert_array_equal(ps["neutral"]["code"], 0)
    with pytest.raises(KeyError):
        arkit_presets(names)
    mean, std = expression_prior(np.array([[0.2, 0, 1.0, 0.5], [0.8, 0.4, 0, 0.1]]))
    np.testing.assert_array_equal(mean, 0)
    np.testing.assert_allclose(std * SIGMA_SPAN, [0.8, 0.4, 1.0, 0.5])


def test_rigs_rebuild_the_corpus_samples(small_config):
    from mien_training.cached_corpus import load_cached_corpus
    from mien_training.corpus import build_corpus
    from mien_training.corpus.rigs import identity_rigs, rig_residual

    c = load_cached_corpus(small_config) or build_corpus(config=small_config)
    rigs = identity_rigs(c, [0, 1])
    assert rigs.units.shape == (2, 53, c.template.vertex_count, 3)
    res = rig_residual(c, rigs)
    assert len(res) > 10 and res.max() < 0.01              # mm: the per-sample alignment differs by microns
