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


def test_a_saved_config_naming_removed_experiments_loads_only_while_they_are_off():
    """Configs written before the measured-worse experiments were removed name their settings: at the off value
    (the shipped card's table) they are dropped, switched on they are refused."""
    from mien_training.gan.config import REMOVED_SETTINGS

    cfg = GanConfig(ablation="no_laplacian")
    old = gan_config_to_dict(cfg)
    old["discriminator"].update(channels_last=False, class_cutout_px=0, generated_class_heads=[])
    old["loss"].update(lambda_2_identity=None, lambda_pair_expression=0.0, lambda_neutral=0.0, neutral_count=16,
                       lambda_nearest_mean=0.0, nearest_mean_temperature_mm2=1.0, nearest_mean_margin_quantile=None,
                       nearest_mean_expression_from="neutral_code", nearest_mean_factors=[])
    old["labels"].update(expression_other_kinds=[], expression_other_fraction=0.04)
    assert {k for sec in REMOVED_SETTINGS.values() for k in sec} == {
        k for sec in ("discriminator", "loss", "labels") for k in old[sec]} - {
        k for sec in ("discriminator", "loss", "labels") for k in gan_config_to_dict(cfg)[sec]}
    assert gan_config_from_dict(old) == cfg
    for sec, key, on in (("loss", "lambda_neutral", 1.0), ("loss", "lambda_nearest_mean", 0.5),
                         ("labels", "expression_other_kinds", ["arkit"]), ("loss", "lambda_2_identity", 0.1),
                         ("discriminator", "generated_class_heads", ["identity"]),
                         ("loss", "lambda_pair_expression", 1.0), ("discriminator", "class_cutout_px", 6),
                         ("discriminator", "channels_last", True)):
        bad = json.loads(json.dumps(old))
        bad[sec][key] = on
        with pytest.raises(ValueError, match=f"removed experiments: {sec}.{key}"):
            gan_config_from_dict(bad)


def test_a_checkpoint_of_another_corpus_is_refused(tmp_path):
    from mien_training.gan.checkpoint import CorpusMismatchError, load_checkpoint, require_same_corpus

    torch.set_num_threads(1)
    run(run_dir=tmp_path / "r", config=_tiny_config(steps=1), resume=False, data=_tiny_data())
    meta = load_checkpoint(tmp_path / "r" / "checkpoint.pt")[1]
    require_same_corpus(meta, "synthetic", what="r")                     # its own corpus: fine
    with pytest.raises(CorpusMismatchError, match="trained on corpus synthetic, but the corpus here is corpus-x"):
        require_same_corpus(meta, "corpus-x", what="r")


def test_a_checkpoint_without_the_pair_critic_cannot_resume_a_run_that_asks_for_it(tmp_path):
    torch.set_num_threads(1)
    run(run_dir=tmp_path / "c", config=_tiny_config(steps=1), resume=False, data=_tiny_data())
    with pytest.raises(ValueError, match="no identity pair critic state"):
        Trainer(config=_tiny_config(steps=2, pair=1.0), data=_tiny_data()).load(tmp_path / "c")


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
    return TrainData(vertices=verts, labels=labels, reference=verts[:30].mean(0), triangles=tris,
                     uv=harmonic_uv(pos, tris).uv, corpus_cache_key="synthetic")


def _tiny_config(ablation: str = "none", steps: int = 3, pair: float = 0.0) -> GanConfig:
    return GanConfig(generator=GeneratorConfig(hidden=32),
                     discriminator=DiscriminatorConfig(image_size=16),
                     loss=LossConfig(lambda_pair=pair, pair_count=3),
                     optim=OptimConfig(batch_size=8, steps=steps, threads=1, log_every=1, eval_every=2,
                                       checkpoint_every_s=1e9), ablation=ablation)


@pytest.mark.parametrize("ablation,pair", [("none", 0.0), ("no_expression_classifier", 0.0), ("none", 1.0)])
def test_one_training_step_updates_both_networks(ablation, pair):
    torch.set_num_threads(1)
    tr = Trainer(config=_tiny_config(ablation, pair=pair), data=_tiny_data())
    assert (tr.pair_critic is not None) == (pair > 0)
    g0 = [p.detach().clone() for p in tr.G.parameters()]
    d0 = [p.detach().clone() for p in tr.D.parameters()]
    p0 = [p.detach().clone() for p in tr.pair_critic.parameters()] if tr.pair_critic else []
    log = tr.train_step()
    if tr.pair_critic is not None:
        net = tr.pair_critic
        # every weight moves (the last bias cannot: E[P(fake)] - E[P(real)] does not depend on it)
        assert all(not torch.equal(a, b) for a, b in zip(p0[:-1], list(net.parameters())[:-1]))
        assert {"pair_wasserstein", "pair_gp", "adv_pair"} <= set(log)
        assert all(p.requires_grad for p in net.parameters())   # unfrozen after the G step
    else:
        assert not any(k.startswith(("pair_", "adv_pair")) for k in log)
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


@pytest.mark.parametrize("pair", [0.0, 1.0])
def test_resume_restores_the_exact_state(tmp_path, pair):
    torch.set_num_threads(1)
    data = _tiny_data()
    cfg = lambda steps: _tiny_config(steps=steps, pair=pair)  # noqa: E731
    a = run(run_dir=tmp_path / "a", config=cfg(4), resume=False, data=data)
    run(run_dir=tmp_path / "b", config=cfg(2), resume=False, data=data)
    b = run(run_dir=tmp_path / "b", config=cfg(4), resume=True, data=data)
    assert a.step == b.step == 4
    assert (a.pair_critic is None) == (b.pair_critic is None) == (pair == 0)
    if a.pair_critic is not None:
        for x, y in zip(a.pair_critic.state_dict().values(), b.pair_critic.state_dict().values()):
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
    for x, y in zip(a.pair_critic.state_dict().values(), c.pair_critic.state_dict().values()):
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


def test_generated_pairs_share_the_identity_code_only():
    tr = Trainer(config=_tiny_config(pair=1.0), data=_tiny_data())
    c = tr.pair_codes(5)
    assert torch.equal(c["identity"][0::2], c["identity"][1::2])
    assert not torch.equal(c["identity"][0], c["identity"][2])
    for f in ("expression", "viseme", "noise"):
        assert (c[f][0::2] != c[f][1::2]).any(1).all()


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
        _tiny_config(steps=steps, pair=1.0),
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
