"""Baselines (HOSVD, HOOI, linear) and the metrics built on them."""

from __future__ import annotations

import numpy as np
import pytest

from mien_training.baselines import (MultilinearModel, Prior, fit_hooi, fit_hosvd, fit_linear_from_tensor)
from mien_training.evaluation.generalization import generalization
from mien_training.evaluation.priors import code_prior, medoid
from mien_training.evaluation.specificity import TrainingIndex, prior_specificity
from mien_training.evaluation.transfer import ground_truth_transfer_error, transfer_expressions


def synthetic_tensor(rng, i=7, e=6, n=30, rank=(3, 3)):
    """Low-rank multilinear data plus a little noise: (I, E, n, 3)."""
    a = rng.normal(size=(i, rank[0]))
    b = rng.normal(size=(e, rank[1]))
    core = rng.normal(size=(3 * n, rank[0], rank[1]))
    x = np.einsum("pab,ia,eb->iep", core, a, b) + 0.05 * rng.normal(size=(i, e, 3 * n)) + 7.0
    return x.reshape(i, e, n, 3)


def test_hosvd_error_decreases_with_rank_and_is_exact_at_full_rank(rng):
    t = synthetic_tensor(rng)
    errs = [fit_hosvd(t, rank_id=r, rank_exp=r, rank_vertex=3 * r).relative_error for r in (1, 2, 3, 4, 5)]
    assert all(b <= a + 1e-12 for a, b in zip(errs, errs[1:]))
    full = fit_hosvd(t, rank_id=7, rank_exp=6, rank_vertex=42)
    assert full.relative_error < 1e-6
    m = full.model
    rec = m.decode(np.repeat(full.w_id_train, 6, axis=0), np.tile(full.w_exp_train, (7, 1))).reshape(t.shape)
    np.testing.assert_allclose(rec, t, atol=1e-8)
    assert m.core.shape == (42, 7, 6) and m.basis.shape == (90, 42)
    np.testing.assert_allclose(m.basis.T @ m.basis, np.eye(42), atol=1e-8)


def test_hosvd_on_corpus_tensor(small_corpus):
    t = np.asarray(small_corpus.tensor)[:, :, ::4]           # every 4th vertex keeps it fast
    i, e = t.shape[:2]
    errs = [fit_hosvd(t, rank_id=r_id, rank_exp=r_exp, rank_vertex=r_v).relative_error
            for r_id, r_exp, r_v in ((1, 2, 5), (2, 5, 20), (3, 10, 40), (4, 20, 80))]
    assert all(b < a for a, b in zip(errs, errs[1:]))
    assert fit_hosvd(t, rank_id=i, rank_exp=e, rank_vertex=i * e).relative_error < 1e-6


def test_hooi_not_worse_than_hosvd(rng):
    t = synthetic_tensor(rng, rank=(4, 4))
    h = fit_hosvd(t, rank_id=2, rank_exp=2, rank_vertex=4)
    o = fit_hooi(t, rank_id=2, rank_exp=2, rank_vertex=4, max_iter=50)
    assert o.relative_error <= h.relative_error + 1e-12
    assert o.model.core.shape == (4, 2, 2) and o.iterations >= 1


@pytest.mark.parametrize("kind", ["hosvd", "hooi"])
def test_multilinear_fit_recovers_generated_sample(rng, kind):
    t = synthetic_tensor(rng)
    fit = fit_hosvd if kind == "hosvd" else fit_hooi
    res = fit(t, rank_id=3, rank_exp=3, rank_vertex=9)
    m = res.model
    w_id = res.w_id_train[2] * 1.3
    w_exp = res.w_exp_train[4] * 0.8 + 0.1 * res.w_exp_train[1]
    x = m.decode(w_id, w_exp)
    f = m.fit(x, n_iter=100)
    np.testing.assert_allclose(np.outer(f.w_id[0], f.w_exp[0]), np.outer(w_id, w_exp), atol=1e-6)
    np.testing.assert_allclose(m.decode(f.w_id, f.w_exp), x, atol=1e-6)
    # shared identity across several expressions
    xs = m.decode(np.repeat(w_id[None], 3, axis=0), res.w_exp_train[[0, 3, 5]])
    g = m.fit(xs, identity_groups=np.zeros(3, int), n_iter=200)
    assert np.allclose(g.w_id, g.w_id[0])
    np.testing.assert_allclose(m.decode(g.w_id, g.w_exp), xs, atol=1e-5)


def test_uncompressed_multilinear_model_matches_compressed(rng):
    t = synthetic_tensor(rng)
    m = fit_hosvd(t, rank_id=3, rank_exp=3, rank_vertex=9).model
    u = MultilinearModel(mean=m.mean, core=m.full_core(), basis=None, prior_id=m.prior_id, prior_exp=m.prior_exp)
    wi, we = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    np.testing.assert_allclose(u.decode(wi, we), m.decode(wi, we), atol=1e-9)
    x = m.decode(wi[:1], we[:1])
    np.testing.assert_allclose(u.decode(*(lambda f: (f.w_id, f.w_exp))(u.fit(x))), x, atol=1e-6)


def test_linear_fit_recovers_codes(rng):
    t = synthetic_tensor(rng, i=8, e=5)
    res = fit_linear_from_tensor(t, rank_id=5, rank_exp=4)
    m = res.model
    w_id, w_exp = res.w_id_train[3], res.w_exp_train[6]
    x = m.decode(w_id, w_exp)
    f = m.fit(x)
    np.testing.assert_allclose(f.w_id[0], w_id, atol=1e-8)
    np.testing.assert_allclose(f.w_exp[0], w_exp, atol=1e-8)
    g = m.fit(np.concatenate([x, m.decode(w_id, res.w_exp_train[1])]), identity_groups=[0, 0], n_iter=500)
    np.testing.assert_allclose(g.w_id[0], w_id, atol=1e-4)
    # at full identity rank, a training neutral is its identity code with a zero expression code
    full = fit_linear_from_tensor(t, rank_id=7, rank_exp=4)
    np.testing.assert_allclose(full.model.decode(full.w_id_train[0], np.zeros(4))[0], t[0, 0], atol=1e-8)


def test_regularisation_pulls_towards_prior(rng):
    t = synthetic_tensor(rng)
    m = fit_hosvd(t, rank_id=3, rank_exp=3, rank_vertex=9).model
    x = m.mean[None] + rng.normal(size=(1,) + m.mean.shape) * 3.0      # far from the model
    free = m.fit(x, reg_weight=0.0)
    reg = m.fit(x, reg_weight=10.0)
    dz = lambda w, p: np.linalg.norm((w - p.mean) / p.std)
    assert dz(reg.w_id[0], m.prior_id) < dz(free.w_id[0], m.prior_id)


# ---------------------------------------------------------------------------- metrics
def test_generalization_and_transfer_are_zero_on_model_data(rng):
    t = synthetic_tensor(rng)
    res = fit_hosvd(t, rank_id=3, rank_exp=3, rank_vertex=9)
    m = res.model
    w_id = res.w_id_train[:4]
    w_exp = res.w_exp_train[:3]
    grid = transfer_expressions(m, w_id=w_id, w_exp=w_exp)            # (4, 3, n, 3)
    x = grid.reshape(-1, *grid.shape[2:])
    ident = np.repeat(np.arange(4), 3)
    expr = np.tile(np.arange(3), 4)
    g = generalization(m, vertices=x, eval_vertex_count=20)
    assert g.median_mm < 1e-5 and g.sample_count == 12
    tr = ground_truth_transfer_error(m, vertices=x, identity=ident, expression=expr, eval_vertex_count=20,
                                     reg_weight=0.0, n_iter=200)
    # exact fits; transfers are not exact: a multilinear fit has a per-identity scale
    # ambiguity (s w_id, w_exp / s) that only the prior (eq. 3.11) can pin down
    assert tr.pairs == 4 * 3 * 3 and tr.self_median_mm < 1e-4
    # additive data under an additive model: transfer is exact
    a, b = rng.normal(size=(5, 2)), rng.normal(size=(4, 3))
    ua, ub = rng.normal(size=(60, 2)), rng.normal(size=(60, 3))
    add = (5.0 + (a @ ua.T)[:, None] + (np.r_[np.zeros((1, 3)), b[1:]] @ ub.T)[None]).reshape(5, 4, 20, 3)
    lin = fit_linear_from_tensor(add, rank_id=2, rank_exp=3).model
    tr = ground_truth_transfer_error(lin, vertices=add.reshape(-1, 20, 3), identity=np.repeat(np.arange(5), 4),
                                     expression=np.tile(np.arange(4), 5), eval_vertex_count=20, reg_weight=0.0,
                                     n_iter=300)
    assert tr.pairs == 5 * 4 * 4 and tr.median_mm < 1e-4 and tr.self_median_mm < 1e-4


def test_specificity_and_priors(rng):
    codes = np.r_[rng.normal(size=(50, 2)), rng.normal(size=(5, 2)) + 10]
    labels = np.r_[np.zeros(50, int), np.ones(5, int)]
    p = code_prior(codes, labels=labels)
    meds = np.stack([medoid(codes[:50]), medoid(codes[50:])])
    np.testing.assert_allclose(p.mean, meds.mean(0))                  # imbalance-corrected
    assert isinstance(p, Prior) and (p.std > 0).all()
    train = rng.normal(size=(40, 25, 3))
    samp = train[:5] + 0.01 * rng.normal(size=(5, 25, 3))
    exact = TrainingIndex(train, np.arange(40), region=25, stride=1).nearest(samp, candidates=40)
    approx = TrainingIndex(train, np.arange(40), region=25, stride=2).nearest(samp, candidates=5)
    np.testing.assert_allclose(exact, approx)
    assert exact.max() < 0.05
    t = synthetic_tensor(rng)
    res = fit_hosvd(t, rank_id=3, rank_exp=3, rank_vertex=9)
    faces = t.reshape(-1, *t.shape[2:])
    s = prior_specificity(lambda a, b: res.model.decode(a, b, vertex_count=30), res.model.prior_id,
                          res.model.prior_exp, TrainingIndex(faces, np.arange(len(faces)), region=30, stride=8), n=50)
    assert 0 < s.mean_mm < 50 and s.per_sample_mm.shape == (50,)
