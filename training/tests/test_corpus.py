"""Corpus: recipes, template, splits, determinism, deformation transfer, GPA."""

from __future__ import annotations

import numpy as np
import pytest

from mien_training.config import CorpusConfig, SampleConfig, SplitConfig
from mien_training.corpus import KINDS, build_corpus, plan_samples
from mien_training.corpus.align import apply_rigid, generalized_procrustes, kabsch
from mien_training.corpus.expressions import (EMOTION_RECIPES, EMOTIONS, EXCLUSIVE_PAIRS, random_mixture,
                                              validate_recipe)
from mien_training.corpus.split import make_identities
from mien_training.corpus.template import make_template
from mien_training.corpus.transfer import identity_neutral, make_transfer_setup, transfer_rig, transfer_shapes
from mien_training.corpus.visemes import VISEME_NAMES, VISEME_RECIPES
from mien_training.augment import rotation_matrix


# ---------------------------------------------------------------------------- recipes
def test_recipes_use_only_ict_expression_names(ict):
    names = ict.expression_names
    assert len(names) == 53
    for emo, rec in EMOTION_RECIPES.items():
        assert emo in EMOTIONS
        validate_recipe(rec, names)
        assert all(0 < w <= 1 for w in rec.values())
    for vis, rec in VISEME_RECIPES.items():
        validate_recipe(rec, names)
    for a, b in EXCLUSIVE_PAIRS:
        assert a in names and b in names
    assert 12 <= len(VISEME_NAMES) + 1 <= 15      # + sil (== neutral)
    with pytest.raises(KeyError):
        validate_recipe({"tongueOut": 1.0}, names)


def test_random_mixture_respects_rules(ict):
    names = list(ict.expression_names)
    rng = np.random.default_rng(0)
    ic, io = names.index("mouthClose"), names.index("jawOpen")
    for _ in range(300):
        w = random_mixture(names, rng=rng, n_units=(3, 6), weight=(0.2, 1.0))
        active = set(np.nonzero(w)[0])
        assert 3 <= len(active - {io}) + (io in active) <= 7
        assert w.min() >= 0 and w.max() <= 1
        if w[ic] > 0:
            assert w[io] >= w[ic]
        for a, b in EXCLUSIVE_PAIRS:
            assert not (w[names.index(a)] > 0 and w[names.index(b)] > 0)


# ---------------------------------------------------------------------------- template
def test_template(ict):
    t = make_template(ict)
    assert t.positions.shape == (9409, 3) and t.positions.dtype == np.float32
    assert t.triangles.dtype == np.int32 and t.triangles.max() < 9409 and t.triangles.min() >= 0
    assert len(t.triangles) == 18461
    assert np.unique(t.triangles).size == 9409              # every vertex used
    assert t.uvs.shape == (9409, 2) and np.isfinite(t.uvs).all()
    assert t.landmarks.shape == (68,) and t.landmarks.max() < t.eval_vertex_count == 6706
    assert t.uv_conflicts.tolist() == [7529, 7548, 8152]
    assert np.abs(t.positions.mean(axis=0)).max() < 1e-3    # origin at the centroid
    # +y up: forehead above chin; +z out of the face: nose tip in front
    lm = t.positions[t.landmarks]
    assert lm[27, 1] > lm[8, 1] and lm[30, 2] > lm[0, 2]


# ---------------------------------------------------------------------------- splits, plan
def test_identity_split_streams_are_independent():
    a = make_identities(SplitConfig(n_train=5, n_val=2, n_test=3, n_extra_train=0, seed=1))
    b = make_identities(SplitConfig(n_train=5, n_val=2, n_test=3, n_extra_train=7, seed=1))
    np.testing.assert_array_equal(a.codes, b.codes[:10])          # extras never change test identities
    assert (b.split[10:] == "train").all() and not b.in_tensor[10:].any()
    c = make_identities(SplitConfig(n_train=5, n_val=2, n_test=3, n_extra_train=0, seed=2))
    assert not np.allclose(a.codes, c.codes)


def test_sample_plan_deterministic(ict):
    cfg = CorpusConfig.small()
    ids = make_identities(cfg.split)
    p1 = plan_samples(ids, config=cfg, arkit_names=ict.expression_names)
    p2 = plan_samples(ids, config=cfg, arkit_names=ict.expression_names)
    for f in ("identity_id", "expression_label", "kind", "emotion", "intensity", "expression_weights"):
        np.testing.assert_array_equal(getattr(p1, f), getattr(p2, f))
    cfg3 = CorpusConfig(split=cfg.split, samples=SampleConfig(**{**cfg.samples.__dict__, "seed": 99}))
    p3 = plan_samples(ids, config=cfg3, arkit_names=ict.expression_names)
    mix = p1.kind == "mixture"
    assert not np.array_equal(p1.expression_weights[mix], p3.expression_weights[p3.kind == "mixture"])


def test_corpus_shapes_and_labels(small_corpus):
    c = small_corpus
    n_samples = c.sample_count
    assert c.vertices.shape == (n_samples, 9409, 3) and c.vertices.dtype == np.float32
    for f in ("identity_id", "expression_label", "kind", "split", "emotion", "intensity"):
        assert getattr(c, f).shape == (n_samples,), f
    assert c.identity_weights.shape == (n_samples, 100) and c.expression_weights.shape == (n_samples, 53)
    np.testing.assert_allclose(c.identity_weights, c.identity_codes[c.identity_id].astype(np.float32))
    assert set(c.kind) <= set(KINDS)
    assert len(c.expression_names) == 25 + 53 + len(VISEME_NAMES)
    assert (c.expression_label[c.kind == "mixture"] == -1).all()
    assert (c.expression_label[c.kind != "mixture"] >= 0).all()
    assert ((c.emotion >= 0) == (c.kind == "tensor")).all()
    assert c.eval_vertex_count == 6706
    # the complete tensor is the first block, identity-major, labels 0..24
    t = c.tensor
    k = len(c.tensor_identity_ids)
    assert t.shape == (4, 25, 9409, 3)
    np.testing.assert_array_equal(c.expression_label[: k * 25], np.tile(np.arange(25), k))
    np.testing.assert_array_equal(c.identity_id[: k * 25], np.repeat(c.tensor_identity_ids, 25))
    assert (c.identity_split[c.tensor_identity_ids] == "train").all()
    assert np.isfinite(np.asarray(t[:, :, ::50])).all()
    # neutral of the tensor has all-zero expression weights; happiness_4 activates the smile
    assert (c.expression_weights[c.expression_label == 0] == 0).all()
    smile = list(c.arkit_names).index("mouthSmile_L")
    assert (c.expression_weights[c.expression_label == c.expression_names.index("happiness_4"), smile] == 1.0).all()


def test_splits_disjoint_by_identity(small_corpus):
    c = small_corpus
    per_split = {s: set(np.unique(c.identity_id[c.split == s]).tolist()) for s in ("train", "val", "test")}
    assert per_split["train"] and per_split["val"] and per_split["test"]
    assert not (per_split["train"] & per_split["val"]) and not (per_split["train"] & per_split["test"])
    assert not (per_split["val"] & per_split["test"])
    for i in np.unique(c.identity_id):
        assert len(set(c.split[c.identity_id == i])) == 1
        assert c.split[c.identity_id == i][0] == c.identity_split[i]
    cfg = c.config.split
    assert len(per_split["val"]) == cfg.n_val and len(per_split["test"]) == cfg.n_test
    assert len(per_split["train"]) == cfg.n_train + cfg.n_extra_train


def test_build_is_deterministic(ict_path):
    cfg = CorpusConfig(ict_path=ict_path, cache_dir=None,
                       split=SplitConfig(n_train=1, n_val=0, n_test=1, n_extra_train=0, seed=5),
                       samples=SampleConfig(arkit_per_identity=1, visemes_per_identity=1, mixtures_per_identity=1))
    a = build_corpus(config=cfg)
    b = build_corpus(config=cfg)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.expression_weights, b.expression_weights)
    np.testing.assert_array_equal(a.identity_codes, b.identity_codes)
    assert a.sample_count == 2 * (25 + 3)


# ---------------------------------------------------------------------------- deformation transfer
@pytest.fixture(scope="module")
def setup(ict):
    return make_transfer_setup(ict)


def test_transfer_onto_generic_neutral_reproduces_generic_expressions(setup):
    rig = transfer_rig(setup, setup.generic_neutral)
    assert np.abs(rig - setup.generic_deltas).max() < 1e-6
    shapes = setup.generic_neutral[None] + setup.generic_deltas[[26, 45]]    # jawOpen, mouthSmile_L
    out = transfer_shapes(setup, setup.generic_neutral, shapes)
    assert np.abs(out - shapes).max() < 1e-6


def test_transfer_onto_other_identity_is_nonzero_but_bounded(ict, setup):
    code = np.random.default_rng(3).standard_normal(100)
    target = identity_neutral(ict, code, vertex_count=setup.domain_vertex_count)
    rig = transfer_rig(setup, target)
    gen = setup.generic_deltas[:, :9409]
    diff = np.linalg.norm(rig[:, :9409] - gen, axis=2)              # (53, 9409)
    mag = np.linalg.norm(gen, axis=2)
    assert diff.mean() > 0.02                                        # identity-dependent
    assert diff.max() < 15.0                                         # bounded (mm)
    assert diff.mean() < 0.4 * mag.mean()                            # still the same expression
    # the pinned skull does not move; a zero expression stays the identity's neutral
    assert np.abs(rig[:, setup.pinned] - setup.generic_deltas[:, setup.pinned]).max() < 1e-9
    np.testing.assert_allclose(transfer_shapes(setup, target, setup.generic_neutral[None])[0], target, atol=1e-6)


# ---------------------------------------------------------------------------- GPA
def test_gpa_recovers_rigid_motions():
    rng = np.random.default_rng(0)
    base = rng.normal(size=(80, 3)) * 50.0
    n = 12
    rs = np.stack([rotation_matrix(yaw_deg=a, pitch_deg=b, roll_deg=c) for a, b, c in rng.uniform(-20, 20, (n, 3))])
    ts = rng.normal(size=(n, 3)) * 10
    noise = rng.normal(size=(n, 80, 3)) * 0.01
    pts = apply_rigid(base[None] + noise, rs, ts)
    res = generalized_procrustes(pts, reference=base, max_iter=100, tol_mm=1e-10)
    aligned = apply_rigid(pts, res.rotations, res.translations)
    assert np.abs(aligned - base[None]).max() < 0.1
    assert res.rms_to_mean.max() < 0.05
    # a fixed point: re-aligning the aligned samples to the mean changes nothing
    r2, t2 = kabsch(aligned, res.mean)
    assert np.abs(r2 - np.eye(3)).max() < 1e-6 and np.abs(t2).max() < 1e-5
    res2 = generalized_procrustes(pts, reference=base, max_iter=100, tol_mm=1e-10)
    np.testing.assert_array_equal(res.rotations, res2.rotations)     # deterministic


def test_corpus_rigid_vertices_are_aligned(ict, small_corpus):
    c = small_corpus
    rigid = np.asarray(c.stats["gpa"]["rigid_vertex_indices"])
    mean = np.asarray(c.stats["gpa"]["mean_rigid_points_mm"])
    assert len(rigid) > 100
    setup = make_transfer_setup(ict)
    gen = setup.generic_deltas[:, rigid]
    sel = np.linspace(0, c.sample_count - 1, 12).astype(int)
    for s in sel:
        nb = identity_neutral(ict, c.identity_codes[c.identity_id[s]], vertex_count=setup.domain_vertex_count)
        raw = nb[rigid] + np.einsum("j,jvc->vc", c.expression_weights[s].astype(np.float64), gen)
        al = apply_rigid(raw, c.rigid_rotation[s].astype(np.float64), c.rigid_translation[s].astype(np.float64))
        r, t = kabsch(al, mean)                       # already optimally aligned to the GPA mean
        assert np.abs(r - np.eye(3)).max() < 1e-5 and np.abs(t).max() < 1e-3
    # expressions do not re-centre a face: all samples of one identity share (almost) one transform
    for i in np.unique(c.identity_id):
        rows = np.nonzero(c.identity_id == i)[0]
        assert np.abs(c.rigid_rotation[rows] - c.rigid_rotation[rows[0]]).max() < 1e-3
        assert np.abs(c.rigid_translation[rows] - c.rigid_translation[rows[0]]).max() < 0.1


def test_corpus_expression_deltas_depend_on_identity(small_corpus):
    c = small_corpus
    t = np.asarray(c.tensor, np.float64)                               # (4, 25, n, 3)
    k = c.expression_names.index("happiness_4")
    d = t[:, k] - t[:, 0]                                              # delta per identity (aligned frame)
    diff = np.linalg.norm(d[0] - d[1], axis=1)
    mag = np.linalg.norm(d[0], axis=1)
    assert 0.05 < diff.mean() < 0.5 * mag.mean()


# ---------------------------------------------------------------------------- loaders
def test_facex_folder_loader(tmp_path):
    """The original ICT-FaceKit layout (FaceXModel/ of OBJs) loads like the packed npz."""
    from mien_training.corpus.ict import load_ict

    import json

    folder = tmp_path / "ICT-FaceKit" / "FaceXModel"
    folder.mkdir(parents=True)
    base = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.5]], float)

    def write(name, pos, faces=True):
        lines = [f"v {x} {y} {z}" for x, y, z in pos]
        if faces:
            lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "f 1/1 2/2 3/3 4/4"]
        (folder / f"{name}.obj").write_text("\n".join(lines) + "\n")

    write("generic_neutral_mesh", base)
    for k in range(3):
        write(f"identity{k:03d}", base + 0.1 * (k + 1))
    names = ["jawOpen", "mouthSmile_L"]
    for j, n in enumerate(names):
        write(n, base + [0, -0.2 * (j + 1), 0])
    (folder / "vertex_indices.json").write_text(json.dumps({
        "expressions": names, "idx_to_landmark_verts": [0, 1], "idx_to_rigid_verts": [3]}))
    m = load_ict(path=tmp_path / "ICT-FaceKit", cache_dir=tmp_path / "cache")
    assert m.source == "facex" and m.identity_modes.shape == (3, 4, 3) and m.expression_modes.shape == (2, 4, 3)
    np.testing.assert_allclose(m.neutral, base * 10)                        # cm -> mm
    np.testing.assert_allclose(m.identity_modes[1], np.full((4, 3), 2.0), atol=1e-5)
    np.testing.assert_allclose(m.expression_modes[1][:, 1], -4.0, atol=1e-5)
    assert m.expression_names == tuple(names) and m.mesh.triangles.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert list((tmp_path / "cache").glob("ict-facex-*.npz"))                 # parsed once, cached
    m2 = load_ict(path=folder, cache_dir=tmp_path / "cache")
    np.testing.assert_array_equal(m2.identity_modes, m.identity_modes)
