"""GAN: generator shapes, labels, losses, one training step, checkpoint resume (exact), load_generator."""

from __future__ import annotations

import dataclasses
import json
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from gan_synthetic import ring_mesh
from mien_training.gan.checkpoint import load_generator
from mien_training.gan.config import (DiscriminatorConfig, GanConfig, GeneratorConfig, LossConfig, OptimConfig,
                                      gan_config_from_dict, gan_config_to_dict)
from mien_training.gan.generator import Generator
from mien_training.gan.labels import GanLabels, king_zeng_weights, select_labels
from mien_training.gan.losses import feature_loss, weighted_cross_entropy
from mien_training.gan.train import Trainer, TrainData, run
from mien_training.gan.uv_parameterization import harmonic_uv


def test_generator_shapes_and_reference():
    ref = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    g = Generator(reference=ref)
    assert g.factor_dims == {"identity": 65, "expression": 20, "viseme": 10, "noise": 5}
    assert list(g.factor_dims) == ["identity", "expression", "viseme", "noise"]
    codes = g.sample_codes(batch=4, generator=torch.Generator().manual_seed(0))
    v = g(**codes)
    assert v.shape == (4, 50, 3) and v.dtype == torch.float32
    assert torch.allclose(v, g.reference + g.displacements(**codes))
    with torch.no_grad():
        g.fc2.weight.zero_()
    assert torch.allclose(g(**codes), torch.as_tensor(ref).expand(4, -1, -1))   # zero displacement = reference
    with pytest.raises(ValueError):
        g(codes["identity"][:, :10], codes["expression"], codes["viseme"], codes["noise"])


def test_config_round_trip():
    cfg = GanConfig(ablation="no_laplacian", optim=OptimConfig(keep_steps=(5, 10)))
    assert gan_config_from_dict(gan_config_to_dict(cfg)) == cfg
    with pytest.raises(ValueError):
        GanConfig(ablation="nope")


def test_king_zeng_weights_and_losses():
    w = king_zeng_weights(np.array([10, 30, 0, 60]))
    assert w[2] == 0
    assert np.allclose(w[[0, 1, 3]] * np.array([10, 30, 60]), 100 / 3)   # each class gets the same total weight
    logits = torch.tensor([[2.0, 0.0], [0.0, 2.0], [5.0, -5.0]])
    lab = torch.tensor([0, 0, -1])
    ce = weighted_cross_entropy(logits, lab)
    assert ce.item() == pytest.approx(float(torch.nn.functional.cross_entropy(logits[:2], lab[:2])))
    assert weighted_cross_entropy(logits, torch.full((3,), -1)).item() == 0.0
    f = torch.randn(6, 8)
    same = f.repeat_interleave(2, 0)
    assert feature_loss(same).item() == pytest.approx(0.0, abs=1e-6)
    assert feature_loss(torch.stack([f[0], -f[0]])).item() == pytest.approx(2.0)


def test_select_labels_on_a_fake_corpus():
    n = 400
    rng = np.random.default_rng(0)
    split = np.array(["train"] * 300 + ["val"] * 50 + ["test"] * 50)
    emo = rng.integers(-1, 7, n)
    inten = np.where(emo > 0, rng.integers(1, 5, n), 0)
    kind = np.where(emo >= 0, "tensor", np.where(rng.random(n) < 0.5, "viseme", "mixture"))
    names = ["neutral"] + [f"viseme:{v}" for v in ("PP", "FF", "aa")]
    lab = np.where(kind == "viseme", rng.integers(1, 4, n), np.where(emo == 0, 0, -1))
    corpus = SimpleNamespace(split=split, identity_id=rng.integers(0, 20, n), emotion=emo, intensity=inten,
                             kind=kind, expression_label=lab, expression_names=names)
    from mien_training.gan.config import LabelConfig
    L = select_labels(corpus, config=LabelConfig(expression_label_fraction=0.05))
    tr = split == "train"
    assert (L.expression[tr] >= 0).sum() == 15
    e = L.expression >= 0
    assert np.all(L.expression[e] == emo[e])
    assert np.all((emo[e] == 0) | (inten[e] >= 3))
    assert np.all(L.expression[~tr] == np.where((emo[~tr] == 0) | ((emo[~tr] > 0) & (inten[~tr] >= 3)), emo[~tr], -1))
    assert np.all(L.viseme[emo == 0] == 0)
    vis = kind == "viseme"
    assert np.all(L.names["viseme"][k] == names[j].split(":")[1] for k, j in zip(L.viseme[vis], lab[vis]))
    assert np.all(L.identity[~tr] == -1) and np.all(L.identity[tr] >= 0)
    assert len(L.names["expression"]) == 7 and len(L.names["viseme"]) == 15


def test_critic_only_other_class_labels_the_given_kinds_and_leaves_the_rest():
    n = 400
    rng = np.random.default_rng(0)
    split = np.array(["train"] * 300 + ["val"] * 50 + ["test"] * 50)
    emo = np.where(rng.random(n) < 0.5, rng.integers(0, 7, n), -1)
    inten = np.where(emo > 0, rng.integers(1, 5, n), 0)
    kind = np.where(emo >= 0, "tensor", rng.choice(["viseme", "mixture", "arkit"], n))
    corpus = SimpleNamespace(split=split, identity_id=rng.integers(0, 20, n), emotion=emo, intensity=inten,
                             kind=kind, expression_label=np.where(emo == 0, 0, -1), expression_names=["neutral"])
    from mien_training.gan.config import LabelConfig
    from mien_training.gan.labels import OTHER_EXPRESSION
    base = select_labels(corpus, config=LabelConfig(expression_label_fraction=0.05))
    L = select_labels(corpus, config=LabelConfig(expression_label_fraction=0.05,
                                                 expression_other_kinds=("arkit", "mixture"),
                                                 expression_other_fraction=0.1))
    other = len(L.names["expression"])
    assert L.names == base.names and L.critic_only == {"expression": (OTHER_EXPRESSION,)} and base.critic_only == {}
    assert L.class_count("expression") == 8 and base.class_count("expression") == 7
    assert L.head_names("expression")[-1] == OTHER_EXPRESSION
    # the seven classes are labelled exactly as without the option; 'other' only on the given kinds
    keep = L.expression != other
    assert np.array_equal(L.expression[keep], base.expression[keep]) and np.all(base.expression[~keep] == -1)
    assert set(kind[~keep]) == {"arkit", "mixture"}
    tr = split == "train"
    assert (L.expression[tr] == other).sum() == 30                 # 0.1 of the 300 train samples
    held = ~tr & np.isin(kind, ["arkit", "mixture"])
    assert np.all(L.expression[held] == other)                      # every held-out one
    assert L.counts("expression").shape == (8,) and L.counts("expression")[-1] == 30
    assert np.all(king_zeng_weights(L.counts("expression")) > 0)
    with pytest.raises(ValueError, match="not corpus kinds"):
        select_labels(corpus, config=LabelConfig(expression_other_kinds=("blendshape",)))


def test_critic_only_class_widens_the_head_but_not_the_label_codes():
    torch.set_num_threads(1)
    d = _tiny_data()
    lab = d.labels
    expr = lab.expression.copy()
    expr[(expr < 0) & (np.arange(expr.size) % 2 == 1)] = len(lab.names["expression"])   # some 'other' faces
    d = dataclasses.replace(d, labels=dataclasses.replace(lab, expression=expr, critic_only={"expression": ("other",)}))
    tr = Trainer(config=_tiny_config(), data=d)
    assert tr.n_classes["expression"] == 8 and tr.fixed_codes["expression"].shape[0] == 7
    assert tr.class_weights["expression"].shape == (8,) and float(tr.class_weights["expression"][-1]) > 0
    out, _ = tr.D.critic(tr.D.image(torch.from_numpy(d.vertices[:2])), heads=("expression",))
    assert out["expression"].shape == (2, 8)
    codes, cls, _ = tr.sample_codes(phase="expression", batch=64)
    assert int(cls.max()) < 7                                       # never a generator target
    tr.train_step(); tr.train_step()                                 # identity, expression phases
    assert tr.step == 2


def _tiny_data(seed: int = 0) -> TrainData:
    pos, tris = ring_mesh(hole=True)
    rng = np.random.default_rng(seed)
    n = 40
    ident = np.repeat(np.arange(8), 5)
    verts = (pos[None] + rng.normal(scale=0.5, size=(8, 1, 3))[ident]
             + rng.normal(scale=0.2, size=(n, pos.shape[0], 3))).astype(np.float32)
    expr = np.where(np.arange(n) % 5 == 0, np.arange(n) % 7, -1)
    vis = np.where(np.arange(n) % 3 == 0, np.arange(n) % 15, -1)
    split = np.array(["train"] * 30 + ["val"] * 10)
    labels = GanLabels(train_index=np.arange(30), identity=np.where(split == "train", ident, -1),
                       expression=expr, viseme=vis, split=split,
                       names={"identity": tuple(str(i) for i in range(6)),
                              "expression": tuple(f"e{i}" for i in range(7)),
                              "viseme": tuple(f"v{i}" for i in range(15))})
    # corpus expression labels: 4 per identity, each identity at most once per label, one unlabelled
    pair_label = np.where(np.arange(n) % 5 == 4, -1, np.arange(n) % 5)
    return TrainData(vertices=verts, labels=labels, reference=verts[:30].mean(0), triangles=tris,
                     uv=harmonic_uv(pos, tris).uv, corpus_cache_key="synthetic", pair_expression_label=pair_label)


def _tiny_config(ablation: str = "none", steps: int = 3, cutout: int = 0, pair: float = 0.0,
                 pair_exp: float = 0.0, neutral: float = 0.0) -> GanConfig:
    return GanConfig(generator=GeneratorConfig(hidden=32),
                     discriminator=DiscriminatorConfig(image_size=16, class_cutout_px=cutout),
                     loss=LossConfig(lambda_pair=pair, pair_count=3, lambda_pair_expression=pair_exp,
                                     lambda_neutral=neutral, neutral_count=4),
                     optim=OptimConfig(batch_size=8, steps=steps, threads=1, log_every=1, eval_every=2,
                                       checkpoint_every_s=1e9), ablation=ablation)


def _neutral_data() -> TrainData:
    """``_tiny_data`` with class 0 named as the corpus names it: expression ``neutral``, viseme ``sil``."""
    d = _tiny_data()
    names = dict(d.labels.names, expression=("neutral",) + d.labels.names["expression"][1:],
                 viseme=("sil",) + d.labels.names["viseme"][1:])
    return dataclasses.replace(d, labels=dataclasses.replace(d.labels, names=names))


@pytest.mark.parametrize("ablation,cutout,pair,pair_exp", [
    ("none", 0, 0.0, 0.0), ("no_expression_classifier", 0, 0.0, 0.0), ("none", 6, 0.0, 0.0),
    ("none", 0, 1.0, 0.0), ("none", 0, 0.0, 1.0), ("none", 0, 1.0, 1.0)])
def test_one_training_step_updates_both_networks(ablation, cutout, pair, pair_exp):
    torch.set_num_threads(1)
    tr = Trainer(config=_tiny_config(ablation, cutout=cutout, pair=pair, pair_exp=pair_exp), data=_tiny_data())
    assert set(tr.side_critics) == {k for k, w in (("identity", pair), ("expression", pair_exp)) if w > 0}
    g0 = [p.detach().clone() for p in tr.G.parameters()]
    d0 = [p.detach().clone() for p in tr.D.parameters()]
    p0 = {k: [p.detach().clone() for p in net.parameters()] for k, net in tr.side_critics.items()}
    log = tr.train_step()
    tags = {"identity": "pair", "expression": "pair_exp"}
    for kind, net in tr.side_critics.items():
        # every weight moves (the last bias cannot: E[P(fake)] - E[P(real)] does not depend on it)
        assert all(not torch.equal(a, b) for a, b in zip(p0[kind][:-1], list(net.parameters())[:-1]))
        t = tags[kind]
        assert {f"{t}_wasserstein", f"{t}_gp", f"adv_{t}"} <= set(log)
        assert all(p.requires_grad for p in net.parameters())   # unfrozen after the G step
    assert tr.step == 1
    assert all(np.isfinite(v) for v in log.values() if isinstance(v, float))
    assert any(not torch.equal(a, b) for a, b in zip(g0, tr.G.parameters()))
    assert any(not torch.equal(a, b) for a, b in zip(d0, tr.D.parameters()))
    assert ("expression" in tr.D.critic.heads) == (ablation != "no_expression_classifier")
    ev = tr.evaluate()
    assert 0.0 <= ev["acc_fake_identity"] <= 1.0


def test_pairs_share_exactly_one_factor_code():
    tr = Trainer(config=_tiny_config(), data=_tiny_data())
    codes, cls, masks = tr.sample_codes(phase="identity", batch=8)
    assert torch.equal(codes["identity"], tr.fixed_codes["identity"][cls])
    assert set(masks) == {"expression", "viseme"}
    for f, m in masks.items():
        c = codes[f][m]
        assert torch.equal(c[0::2], c[1::2])                      # the pair shares factor f
        other = "viseme" if f == "expression" else "expression"
        assert not torch.equal(codes[other][m][0::2], codes[other][m][1::2])
    assert (masks["expression"] | masks["viseme"]).all() and not (masks["expression"] & masks["viseme"]).any()


@pytest.mark.parametrize("pair,pair_exp", [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)])
def test_resume_restores_the_exact_state(tmp_path, pair, pair_exp):
    torch.set_num_threads(1)
    data = _tiny_data()
    cfg = lambda steps: _tiny_config(steps=steps, pair=pair, pair_exp=pair_exp)  # noqa: E731
    a = run(run_dir=tmp_path / "a", config=cfg(4), resume=False, data=data)
    run(run_dir=tmp_path / "b", config=cfg(2), resume=False, data=data)
    b = run(run_dir=tmp_path / "b", config=cfg(4), resume=True, data=data)
    assert a.step == b.step == 4
    assert set(a.side_critics) == set(b.side_critics)
    for kind in a.side_critics:
        for x, y in zip(a.side_critics[kind].state_dict().values(), b.side_critics[kind].state_dict().values()):
            assert torch.equal(x, y)
    for x, y in zip(a.G.state_dict().values(), b.G.state_dict().values()):
        assert torch.equal(x, y)
    for x, y in zip(a.D.state_dict().values(), b.D.state_dict().values()):
        assert torch.equal(x, y)
    g, meta = load_generator(tmp_path / "b")
    assert meta.step == 4 and meta.ablation == "none" and meta.corpus_cache_key == "synthetic"
    assert meta.fixed_codes["identity"].shape == (6, 65) and meta.fixed_codes["viseme"].shape == (15, 10)
    assert meta.label_names["expression"][0] == "e0"
    codes = g.sample_codes(batch=2)
    with torch.no_grad():
        assert torch.equal(g(**codes), b.G(**codes))
    with pytest.raises(SystemExit):
        run(run_dir=tmp_path / "b", config=_tiny_config(steps=5), resume=False, data=data)
    # each start and resume is one history record with the step it started from and its settings
    hist = [json.loads(x) for x in (tmp_path / "b" / "history.jsonl").read_text().splitlines()]
    assert [(h["kind"], h["step"], h["resumed"]) for h in hist] == [("start", 0, False), ("start", 2, True)]
    assert hist[0]["config"]["optim"]["steps"] == 2 and hist[1]["config"]["optim"]["steps"] == 4
    assert hist[0]["output_subspace"] is None and hist[1]["threads"] == 1


def test_a_fork_without_changes_continues_exactly_like_the_source_run(tmp_path):
    torch.set_num_threads(1)
    data = _tiny_data()
    a = run(run_dir=tmp_path / "a", config=_tiny_config(steps=4, pair=1.0), resume=False, data=data)
    run(run_dir=tmp_path / "b", config=_tiny_config(steps=2, pair=1.0), resume=False, data=data)
    c = run(run_dir=tmp_path / "c", config=_tiny_config(steps=4, pair=1.0), resume=False, data=data,
            fork_from=tmp_path / "b" / "checkpoint.pt")
    assert c.step == 4
    for x, y in zip(a.G.state_dict().values(), c.G.state_dict().values()):
        assert torch.equal(x, y)
    for x, y in zip(a.D.state_dict().values(), c.D.state_dict().values()):
        assert torch.equal(x, y)
    for x, y in zip(a.side_critics["identity"].state_dict().values(), c.side_critics["identity"].state_dict().values()):
        assert torch.equal(x, y)
    # the fork's history: the source's records before the fork step, then where it came from, then its start
    hist = [json.loads(x) for x in (tmp_path / "c" / "history.jsonl").read_text().splitlines()]
    assert [(h["kind"], h["step"]) for h in hist] == [("start", 0), ("origin", 2), ("start", 2)]
    assert hist[0]["note"].startswith(f"(source run {tmp_path / 'b'})")
    assert hist[1]["source"] == str(tmp_path / "b" / "checkpoint.pt") and "ablation here none" in hist[1]["note"]
    assert hist[2]["resumed"] is True
    with pytest.raises(SystemExit):                       # a fork starts a new run only
        run(run_dir=tmp_path / "c", config=_tiny_config(steps=5), resume=True, data=data,
            fork_from=tmp_path / "b" / "checkpoint.pt")
    from mien_training.gan.train import main
    with pytest.raises(SystemExit) as e:                  # a missing source: a usage error before anything is made
        main(["--run", str(tmp_path / "d"), "--fork-from", str(tmp_path / "nowhere" / "checkpoint.pt")])
    assert e.value.code == 2 and not (tmp_path / "d").exists()


def test_a_fork_into_no_expression_classifier_drops_that_head_and_keeps_the_other_moments(tmp_path):
    torch.set_num_threads(1)
    data = _tiny_data()
    src = run(run_dir=tmp_path / "src", config=_tiny_config(steps=2), resume=False, data=data)
    before = {n: src.opt_d.state[p]["exp_avg_sq"].clone() for n, p in src.D.named_parameters()}
    tr = Trainer(config=_tiny_config("no_expression_classifier", steps=3), data=data, fit_output_subspace=False)
    tr.load(tmp_path / "src" / "checkpoint.pt", fork=True)
    names = [n for n, _ in tr.D.named_parameters()]
    assert not any(".expression." in n for n in names) and any(".expression." in n for n in before)
    for n, p in tr.D.named_parameters():               # every kept parameter: its value and its own Adam moments
        assert torch.equal(p.detach(), dict(src.D.named_parameters())[n].detach())
        assert torch.equal(tr.opt_d.state[p]["exp_avg_sq"], before[n])
    tr.train_step()                                    # and it trains on
    assert tr.step == 3
    # a fork cannot add the head back
    from mien_training.gan.fork import ForkError
    run(run_dir=tmp_path / "abl", config=_tiny_config("no_expression_classifier", steps=2), resume=False, data=data)
    back = Trainer(config=_tiny_config(steps=3), data=data, fit_output_subspace=False)
    with pytest.raises(ForkError, match="drop a head, not add one"):
        back.load(tmp_path / "abl" / "checkpoint.pt", fork=True)


def test_square_cutout_zeroes_one_square_per_image_inside_the_image():
    from mien_training.gan.discriminator import square_cutout
    img = torch.ones(5, 3, 16, 16)
    out = square_cutout(img, side=6, generator=torch.Generator().manual_seed(0))
    zero = (out == 0).all(1)                                    # (B, n, n): all channels cut together
    assert (zero.sum((1, 2)) == 36).all()                       # exactly one 6x6 square per image
    for z in zero:
        r, c = torch.nonzero(z, as_tuple=True)
        assert int(r.max() - r.min()) == 5 and int(c.max() - c.min()) == 5
    assert torch.equal(out[~zero[:, None].expand_as(out)], img[~zero[:, None].expand_as(img)])
    assert torch.equal(square_cutout(img, side=0), img) and img.min() == 1.0   # off / input untouched


def test_same_identity_pairs_are_two_different_samples_of_one_identity():
    from mien_training.gan.pair_critic import pair_input, same_identity_pairs
    ident = np.array([0, 0, 0, 1, 2, 2, 3, -1, 3, 2])
    train = np.array([0, 1, 2, 3, 4, 5, 6, 8, 9])         # identity 1 has one sample: never drawn
    idx = same_identity_pairs(identity=ident, train_index=train, pairs=400, generator=torch.Generator().manual_seed(0))
    a, b = idx[0::2], idx[1::2]
    assert np.isin(idx, train).all() and (a != b).all() and (ident[a] == ident[b]).all()
    assert 3 not in idx
    seen = {(int(x), int(y)) for x, y in zip(a, b)}
    # every ordered pair of distinct same-identity samples is drawn (0-1-2, 4-5-9, 6-8): 6 + 6 + 2
    assert len(seen) == 14
    with pytest.raises(ValueError):
        same_identity_pairs(identity=np.arange(4), train_index=np.arange(4), pairs=1, generator=torch.Generator())
    img = torch.arange(4 * 3 * 2 * 2, dtype=torch.float32).reshape(4, 3, 2, 2)
    p = pair_input(img)
    assert p.shape == (2, 6, 2, 2) and torch.equal(p[1, :3], img[2]) and torch.equal(p[1, 3:], img[3])


def test_same_label_pairs_skip_unlabelled_samples_and_single_labels():
    from mien_training.gan.pair_critic import same_label_pairs
    lab = np.array([-1, -1, 5, 5, 7, 2, 2, 2])           # -1 twice: unlabelled, never a pair; 7 alone
    idx = same_label_pairs(label=lab, train_index=np.arange(8), pairs=300, generator=torch.Generator().manual_seed(1))
    a, b = idx[0::2], idx[1::2]
    assert (a != b).all() and (lab[a] == lab[b]).all() and (lab[idx] >= 0).all() and 4 not in idx
    assert len({(int(x), int(y)) for x, y in zip(a, b)}) == 2 + 6
    with pytest.raises(ValueError):
        same_label_pairs(label=np.array([-1, -1, 3]), train_index=np.arange(3), pairs=1, generator=torch.Generator())


def test_real_expression_pairs_are_two_identities_with_one_label():
    tr = Trainer(config=_tiny_config(pair_exp=1.0), data=_tiny_data())
    d = tr.data
    x = tr.real_pairs(50, kind="expression")
    # recover the drawn samples from their vertices (every tiny sample is distinct)
    flat = d.vertices.reshape(len(d.vertices), -1)
    idx = np.array([int(np.nonzero((flat == v.numpy().reshape(-1)).all(1))[0][0]) for v in x])
    a, b = idx[0::2], idx[1::2]
    assert np.isin(idx, tr.train_index).all()
    assert (d.pair_expression_label[a] == d.pair_expression_label[b]).all() and (d.pair_expression_label[idx] >= 0).all()
    ident = d.labels.identity
    assert (ident[a] != ident[b]).all()


def test_generated_expression_pairs_share_the_expression_and_viseme_codes_only():
    tr = Trainer(config=_tiny_config(pair_exp=1.0), data=_tiny_data())
    c = tr.pair_codes(5, kind="expression")
    for f in ("expression", "viseme"):
        assert torch.equal(c[f][0::2], c[f][1::2]) and not torch.equal(c[f][0], c[f][2])
    for f in ("identity", "noise"):
        assert (c[f][0::2] != c[f][1::2]).any(1).all()


def test_expression_pair_critic_needs_the_corpus_expression_labels():
    import dataclasses
    data = dataclasses.replace(_tiny_data(), pair_expression_label=None)
    with pytest.raises(ValueError, match="pair_expression_label"):
        Trainer(config=_tiny_config(pair_exp=1.0), data=data)


def test_generated_pairs_share_the_identity_code_only():
    tr = Trainer(config=_tiny_config(pair=1.0), data=_tiny_data())
    c = tr.pair_codes(5)
    assert torch.equal(c["identity"][0::2], c["identity"][1::2])
    assert not torch.equal(c["identity"][0], c["identity"][2])
    for f in ("expression", "viseme", "noise"):
        assert (c[f][0::2] != c[f][1::2]).any(1).all()


# ---------------------------------------------------------------- neutral anchor critic
def test_neutral_train_index_is_the_train_samples_labelled_neutral_or_sil():
    from mien_training.gan.neutral_critic import neutral_train_index
    d = _neutral_data()
    # expression 0 on samples 0 and 35 (35 is val), viseme 0 on 0, 15 and 30 (30 is val)
    assert neutral_train_index(d.labels).tolist() == [0, 15]
    with pytest.raises(ValueError, match="labelled neutral"):
        neutral_train_index(_tiny_data().labels)         # no class is called neutral / sil


def test_generated_neutral_faces_carry_the_neutral_and_sil_label_codes_only():
    tr = Trainer(config=_tiny_config(neutral=1.0), data=_neutral_data())
    c = tr.neutral_face_codes(5)
    assert torch.equal(c["expression"], tr.fixed_codes["expression"][0].expand(5, -1))
    assert torch.equal(c["viseme"], tr.fixed_codes["viseme"][0].expand(5, -1))
    for f in ("identity", "noise"):                      # from the prior, one per face
        assert not torch.equal(c[f][0], c[f][1])
    real = tr.real_neutral_faces(20)
    d = tr.data
    # every real face is one of the two labelled neutral train faces
    dist = torch.cdist(real.reshape(20, -1), torch.from_numpy(d.vertices[[0, 15]]).reshape(2, -1))
    assert torch.all(dist.min(1).values == 0)


def test_a_training_step_moves_the_neutral_critic():
    torch.set_num_threads(1)
    tr = Trainer(config=_tiny_config(neutral=1.0), data=_neutral_data())
    assert set(tr.side_critics) == {"neutral"}
    net = tr.side_critics["neutral"]
    p0 = [p.detach().clone() for p in net.parameters()]
    g0 = [p.detach().clone() for p in tr.G.parameters()]
    log = tr.train_step()
    # every weight moves but the last bias (E[N(fake)] - E[N(real)] does not depend on it)
    assert all(not torch.equal(a, b) for a, b in zip(p0[:-1], list(net.parameters())[:-1]))
    assert {"neutral_wasserstein", "neutral_gp", "adv_neutral"} <= set(log)
    assert all(np.isfinite(log[k]) for k in ("neutral_wasserstein", "neutral_gp", "adv_neutral"))
    assert all(p.requires_grad for p in net.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(g0, tr.G.parameters()))


def test_resume_restores_the_neutral_critic(tmp_path):
    torch.set_num_threads(1)
    data = _neutral_data()
    cfg = lambda steps, neutral=1.0: _tiny_config(steps=steps, pair=1.0, neutral=neutral)  # noqa: E731
    a = run(run_dir=tmp_path / "a", config=cfg(4), resume=False, data=data)
    run(run_dir=tmp_path / "b", config=cfg(2), resume=False, data=data)
    b = run(run_dir=tmp_path / "b", config=cfg(4), resume=True, data=data)
    for x, y in zip(a.side_critics["neutral"].state_dict().values(), b.side_critics["neutral"].state_dict().values()):
        assert torch.equal(x, y)
    for x, y in zip(a.G.state_dict().values(), b.G.state_dict().values()):
        assert torch.equal(x, y)
    # a checkpoint without the critic cannot resume a run that asks for it
    run(run_dir=tmp_path / "c", config=cfg(1, neutral=0.0), resume=False, data=data)
    with pytest.raises(ValueError, match="no neutral critic state"):
        Trainer(config=cfg(2), data=data).load(tmp_path / "c")


def test_lambda_2_identity_weights_only_the_identity_phase_classification():
    torch.set_num_threads(1)
    base = _tiny_config()
    off = dataclasses.replace(base, loss=dataclasses.replace(base.loss, lambda_2_identity=0.0))
    a, b = Trainer(config=base, data=_tiny_data()), Trainer(config=off, data=_tiny_data())
    la, lb = a.train_step(), b.train_step()              # step 0 is an identity phase
    assert la["phase"] == lb["phase"] == "identity" and la["loss_d"] == lb["loss_d"]
    assert la["cls_fake"] == lb["cls_fake"] > 0
    assert la["loss_g"] - lb["loss_g"] == pytest.approx(la["cls_fake"], rel=1e-5)


def test_factor_dims_option_parses_the_thesis_widths_and_rejects_the_rest():
    from mien_training.gan.config import parse_factor_dims

    dims = parse_factor_dims("identity=50, expression=50,viseme=50,noise=5")
    assert dims == (("identity", 50), ("expression", 50), ("viseme", 50), ("noise", 5))
    for bad in ("identity=50,expression=50,viseme=50", "expression=50,identity=50,viseme=50,noise=5",
                "identity=50,expression=0,viseme=50,noise=5", "identity=5x,expression=5,viseme=5,noise=5",
                "identity,expression=5,viseme=5,noise=5", ""):
        with pytest.raises(ValueError):
            parse_factor_dims(bad)


def test_a_run_with_other_factor_widths_trains_resumes_and_loads(tmp_path):
    from mien_training.gan.config import parse_factor_dims

    torch.set_num_threads(1)
    dims = parse_factor_dims("identity=7,expression=9,viseme=4,noise=3")
    cfg = lambda steps: dataclasses.replace(  # noqa: E731
        _tiny_config(steps=steps, pair=1.0, pair_exp=1.0),
        generator=GeneratorConfig(hidden=32, factor_dims=dims))
    data = _tiny_data()
    run(run_dir=tmp_path / "r", config=cfg(2), resume=False, data=data)
    tr = run(run_dir=tmp_path / "r", config=cfg(3), resume=True, data=data)
    assert tr.step == 3 and tr.G.factor_dims == dict(dims)
    assert tr.fixed_codes["expression"].shape == (7, 9) and tr.fixed_codes["viseme"].shape == (15, 4)
    g, meta = load_generator(tmp_path / "r")
    assert meta.config.generator.factor_dims == dims
    codes = g.sample_codes(batch=2)
    assert codes["identity"].shape == (2, 7)
    with torch.no_grad():
        assert torch.equal(g(**codes), tr.G(**codes))
    from mien_training.gan.train import main
    with pytest.raises(SystemExit) as e:     # widths cannot change on resume: refused before any loading
        main(["--run", str(tmp_path / "r"), "--resume", "--factor-dims", "identity=8,expression=9,viseme=4,noise=3"])
    assert e.value.code == 2


def test_generated_class_widens_the_head_and_enters_the_critic_loss_only(tmp_path):
    torch.set_num_threads(1)
    base = _tiny_config()
    cfg = dataclasses.replace(base, discriminator=dataclasses.replace(base.discriminator,
                                                                      generated_class_heads=("identity",)))
    a, b = Trainer(config=base, data=_tiny_data()), Trainer(config=cfg, data=_tiny_data())
    assert a.n_classes["identity"] == 6 and b.n_classes["identity"] == 7      # + "generated"
    assert b.n_classes["expression"] == a.n_classes["expression"] and b.fixed_codes["identity"].shape[0] == 6
    la, lb = a.train_step(), b.train_step()
    assert "cls_generated_identity" not in la and lb["cls_generated_identity"] > 0
    # the critic's loss gains lambda_c * CE(fakes -> generated) on the last critic step
    assert lb["loss_d"] == pytest.approx(
        lb["wasserstein"] * -1 + cfg.loss.gp_weight * lb["gp"]
        + cfg.loss.lambda_c * (lb["cls_real_identity"] + lb["cls_real_expression"] + lb["cls_real_viseme"]
                               + lb["cls_generated_identity"]), rel=1e-4)
    with pytest.raises(ValueError, match="not class heads"):
        Trainer(config=dataclasses.replace(cfg, ablation="no_expression_classifier", discriminator=dataclasses.replace(
            cfg.discriminator, generated_class_heads=("expression",))), data=_tiny_data())
    run(run_dir=tmp_path / "r", config=dataclasses.replace(cfg, optim=dataclasses.replace(cfg.optim, steps=2)),
        resume=False, data=_tiny_data())
    from mien_training.gan.train import main
    with pytest.raises(SystemExit) as e:     # the heads cannot change on resume
        main(["--run", str(tmp_path / "r"), "--resume", "--generated-class", ""])
    assert e.value.code == 2


def test_a_plain_run_forked_with_an_output_subspace_trains_in_it_and_resumes(tmp_path):
    """``--output-subspace-tolerance`` on a plain checkpoint: the fork starts from its weights, every face it
    makes afterwards lies in the training faces' subspace, resume is exact, and a plain run is refused a
    resume of the projected checkpoint."""
    from mien_training.gan.output_subspace import OutputSubspaceConfig, fit_output_subspace, subspace_residual_rms

    torch.set_num_threads(1)
    data = _tiny_data()
    plain = _tiny_config(steps=2)
    run(run_dir=tmp_path / "p", config=plain, resume=False, data=data)
    sub_cfg = lambda steps: dataclasses.replace(  # noqa: E731
        _tiny_config(steps=steps), generator=GeneratorConfig(hidden=32, output_subspace_tolerance_mm=0.45))
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        shutil.copyfile(tmp_path / "p" / "checkpoint.pt", tmp_path / name / "checkpoint.pt")
    p, _ = load_generator(tmp_path / "p")
    tr = Trainer(config=sub_cfg(2), data=data)
    tr.load(tmp_path / "a" / "checkpoint.pt")              # the fork: plain weights, the subspace attached
    assert tr.step == 2 and tr.output_subspace_fit["training_faces"] == 30
    assert tr.output_subspace_fit["validation_faces"] == 10
    assert torch.equal(tr.G.fc2.weight, p.fc2.weight)
    a = run(run_dir=tmp_path / "a", config=sub_cfg(4), resume=True, data=data)
    run(run_dir=tmp_path / "b", config=sub_cfg(3), resume=True, data=data)
    b = run(run_dir=tmp_path / "b", config=sub_cfg(4), resume=True, data=data)
    for x, y in zip(a.G.state_dict().values(), b.G.state_dict().values()):
        assert torch.equal(x, y)
    sub = fit_output_subspace(data.vertices[:30], data.vertices[30:], config=OutputSubspaceConfig(tolerance_mm=0.45))
    g, meta = load_generator(tmp_path / "a")
    assert g.has_output_subspace and meta.config.generator.output_subspace_tolerance_mm == 0.45
    codes = g.sample_codes(batch=16, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        faces, before = g(**codes), p(**codes)
        assert float((g.folded()(**codes) - faces).abs().max()) < 1e-3
    assert subspace_residual_rms(faces, sub) < 1e-3 < subspace_residual_rms(before, sub)
    with pytest.raises(ValueError, match="output subspace"):
        Trainer(config=_tiny_config(), data=data).load(tmp_path / "a" / "checkpoint.pt")
    # a resume takes the saved subspace instead of fitting it again
    again = Trainer(config=sub_cfg(4), data=data, fit_output_subspace=False)
    assert not again.G.has_output_subspace
    again.load(tmp_path / "a" / "checkpoint.pt")
    assert again.output_subspace_fit is None and torch.equal(again.G.output_basis, a.G.output_basis)
