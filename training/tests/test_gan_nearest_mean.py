"""Nearest-class-mean judge of the GAN's label-code faces (gan/nearest_mean_judge.py) and its training term."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from gan_synthetic import ring_mesh
from mien_training.gan.config import DiscriminatorConfig, GanConfig, GeneratorConfig, LossConfig, OptimConfig
from mien_training.gan.labels import GanLabels
from mien_training.gan.nearest_mean_judge import NearestMeanJudge, class_means
from mien_training.gan.train import Trainer, TrainData, main
from mien_training.gan.uv_parameterization import harmonic_uv

IDS, EXPRS, VISEMES = 4, 3, 3


def _data() -> tuple[TrainData, np.ndarray, np.ndarray]:
    """Faces = neutral face of identity i + expression displacement e + viseme displacement v, exactly.

    Train: every (identity, expression) with viseme 0 and every (identity, viseme) with expression 0;
    class 0 of expression and viseme is the neutral face (named ``neutral`` / ``sil``). Returns the data,
    the (EXPRS, n_v, 3) expression and (VISEMES, n_v, 3) viseme displacements."""
    pos, tris = ring_mesh(hole=True)
    rng = np.random.default_rng(3)
    neutral = pos[None] + rng.normal(scale=2.0, size=(IDS, pos.shape[0], 3))
    de = np.concatenate([np.zeros((1,) + pos.shape), rng.normal(scale=1.0, size=(EXPRS - 1,) + pos.shape)])
    dv = np.concatenate([np.zeros((1,) + pos.shape), rng.normal(scale=0.5, size=(VISEMES - 1,) + pos.shape)])
    faces, ident, expr, vis = [], [], [], []
    for i in range(IDS):
        for e in range(EXPRS):
            faces.append(neutral[i] + de[e]); ident.append(i); expr.append(e); vis.append(0 if e == 0 else -1)
        for v in range(1, VISEMES):
            faces.append(neutral[i] + dv[v]); ident.append(i); expr.append(-1); vis.append(v)
    verts = np.asarray(faces, np.float32)
    n = len(faces)
    labels = GanLabels(train_index=np.arange(n), identity=np.asarray(ident), expression=np.asarray(expr),
                       viseme=np.asarray(vis), split=np.array(["train"] * n),
                       names={"identity": tuple(str(i) for i in range(IDS)),
                              "expression": ("neutral",) + tuple(f"e{k}" for k in range(1, EXPRS)),
                              "viseme": ("sil",) + tuple(f"v{k}" for k in range(1, VISEMES))})
    data = TrainData(vertices=verts, labels=labels, reference=verts.mean(0), triangles=tris,
                     uv=harmonic_uv(pos, tris).uv, corpus_cache_key="synthetic")
    return data, de.astype(np.float32), dv.astype(np.float32)


def _config(weight: float) -> GanConfig:
    return GanConfig(generator=GeneratorConfig(hidden=32), discriminator=DiscriminatorConfig(image_size=16),
                     loss=LossConfig(lambda_nearest_mean=weight),
                     optim=OptimConfig(batch_size=8, steps=3, threads=1, log_every=1, eval_every=2,
                                       checkpoint_every_s=1e9))


def test_class_means_average_each_labelled_class_and_refuse_an_empty_one():
    v = np.arange(5 * 2 * 3, dtype=np.float32).reshape(5, 2, 3)
    lab = np.array([0, 1, 0, -1, 2])                   # 2 = a critic-only class beyond `classes`
    m = class_means(v, lab, index=np.arange(5), classes=2, chunk=2)
    np.testing.assert_allclose(m[0], (v[0] + v[2]) / 2)
    np.testing.assert_allclose(m[1], v[1])
    with pytest.raises(ValueError, match=r"classes \[1\] have no labelled sample"):
        class_means(v, lab, index=np.array([0, 2, 3]), classes=2)


def test_expression_judges_need_a_neutral_face_for_every_labelled_identity():
    torch.set_num_threads(1)
    data, _, _ = _data()
    lab = data.labels
    vis = lab.viseme.copy()
    vis[np.nonzero((lab.viseme == 0) & (lab.identity == 2))[0]] = -1      # identity 2 loses its neutral face
    exp = lab.expression.copy()
    exp[np.nonzero((lab.expression == 0) & (lab.identity == 2))[0]] = -1
    broken = dataclasses.replace(data, labels=dataclasses.replace(lab, viseme=vis, expression=exp))
    with pytest.raises(ValueError, match=r"identities \[2\] have labelled expression faces but no neutral face"):
        Trainer(config=_config(1.0), data=broken)


def test_judge_logits_are_minus_the_mean_squared_distance_over_tau():
    rng = np.random.default_rng(0)
    c = (100.0 + rng.normal(size=(5, 40, 3))).astype(np.float32)   # far from the origin, as faces are
    j = NearestMeanJudge(centres=c, temperature_mm2=2.0)
    x = torch.from_numpy((100.0 + rng.normal(size=(7, 40, 3))).astype(np.float32))
    brute = -((x[:, None].double() - torch.from_numpy(c)[None].double()) ** 2).sum(-1).mean(-1) / 2.0
    torch.testing.assert_close(j(x).double(), brute, atol=1e-3, rtol=1e-4)
    assert torch.equal(j(torch.from_numpy(c)).argmax(1), torch.arange(5))   # each centre is its own class
    with pytest.raises(ValueError, match="NaN"):
        NearestMeanJudge(centres=np.full((2, 3, 3), np.nan, np.float32), temperature_mm2=1.0)
    with pytest.raises(ValueError, match="temperature"):
        NearestMeanJudge(centres=c, temperature_mm2=0.0)


def test_judge_gradient_moves_a_face_towards_its_class():
    rng = np.random.default_rng(1)
    c = rng.normal(size=(3, 20, 3)).astype(np.float32)
    j = NearestMeanJudge(centres=c, temperature_mm2=1.0)
    x = torch.from_numpy(c[1] * 0.5 + c[2] * 0.5)[None].requires_grad_(True)
    ce = torch.nn.functional.cross_entropy(j(x), torch.tensor([0]))
    (g,) = torch.autograd.grad(ce, x)
    x2 = x.detach() - 0.05 * g
    d_before = ((x.detach() - torch.from_numpy(c[0])) ** 2).sum()
    d_after = ((x2 - torch.from_numpy(c[0])) ** 2).sum()
    assert d_after < d_before
    assert torch.nn.functional.cross_entropy(j(x2), torch.tensor([0])) < ce


def test_trainer_judges_identity_faces_and_expression_displacements():
    torch.set_num_threads(1)
    data, de, dv = _data()
    tr = Trainer(config=_config(1.0), data=data)
    assert set(tr.judges) == {"identity", "expression", "viseme"}
    # the real labelled faces, judged as the generated ones are: every one nearest its own class
    assert {f: r["accuracy"] for f, r in tr.judge_on_real.items()} == {"identity": 1.0, "expression": 1.0, "viseme": 1.0}
    for f, truth in (("expression", de), ("viseme", dv)):
        np.testing.assert_allclose((tr.judges[f].centres + tr.judges[f].origin).numpy(),
                                   truth.reshape(truth.shape[0], -1), atol=1e-5)
    codes, cls, _ = tr.sample_codes(phase="expression", batch=6)
    with torch.no_grad():
        faces = tr.G(**codes)
        disp = tr.judged_faces(phase="expression", codes=codes, faces=faces)
        codes0 = dict(codes, expression=tr.fixed_codes["expression"][0].expand(6, -1))
        torch.testing.assert_close(disp, faces - tr.G(**codes0))
        # a face made with the neutral code is no displacement at all
        assert torch.count_nonzero(tr.judged_faces(phase="expression", codes=codes0, faces=tr.G(**codes0))) == 0
        assert torch.equal(tr.judged_faces(phase="identity", codes=codes, faces=faces), faces)


def test_nearest_mean_term_adds_exactly_its_weighted_cross_entropy_and_no_random_draw():
    torch.set_num_threads(1)
    data, _, _ = _data()
    a, b = Trainer(config=_config(0.0), data=data), Trainer(config=_config(0.5), data=data)
    assert a.judges == {}
    for _ in range(3):                                   # identity, expression, viseme phases
        la, lb = a.train_step(), b.train_step()
        assert la["phase"] == lb["phase"]
        assert "cls_nearest_mean" not in la and lb["cls_nearest_mean"] > 0
        assert 0.0 <= lb["acc_nearest_mean"] <= 1.0
        if la["phase"] == "identity":                    # same state until the first G step differs
            assert la["loss_d"] == lb["loss_d"]
            assert lb["loss_g"] - la["loss_g"] == pytest.approx(0.5 * lb["cls_nearest_mean"], rel=1e-4)
    assert torch.equal(a.gen.get_state(), b.gen.get_state())   # the judge draws no random number


def test_nearest_mean_weight_may_change_on_resume(tmp_path):
    torch.set_num_threads(1)
    run_dir = tmp_path / "r"
    from mien_training.gan.train import run
    data, _, _ = _data()
    run(run_dir=run_dir, config=_config(0.0), resume=False, data=data)
    cfg = dataclasses.replace(_config(1.0), optim=dataclasses.replace(_config(1.0).optim, steps=4))
    tr = run(run_dir=run_dir, config=cfg, resume=True, data=data)
    assert tr.step == 4 and set(tr.judges) == {"identity", "expression", "viseme"}
    with pytest.raises(SystemExit):
        main(["--run", str(run_dir), "--lambda-nearest-mean", "1"])   # exists, no --resume


def test_a_checkpoint_of_another_corpus_is_refused(tmp_path):
    from mien_training.gan.checkpoint import CorpusMismatchError, load_checkpoint, require_same_corpus
    from mien_training.gan.train import run

    torch.set_num_threads(1)
    data, _, _ = _data()
    run(run_dir=tmp_path / "r", config=dataclasses.replace(_config(0.0), optim=dataclasses.replace(
        _config(0.0).optim, steps=1)), resume=False, data=data)
    meta = load_checkpoint(tmp_path / "r" / "checkpoint.pt")[1]
    require_same_corpus(meta, "synthetic", what="r")                     # its own corpus: fine
    with pytest.raises(CorpusMismatchError, match="trained on corpus synthetic, but the corpus here is corpus-x"):
        require_same_corpus(meta, "corpus-x", what="r")


def test_smoothed_cross_entropy_is_minimal_at_the_target_margin():
    from mien_training.gan.nearest_mean_judge import margins, smoothing_for_margin

    for k, m in ((7, 5.7), (15, 1.1), (200, 26.0)):
        eps = smoothing_for_margin(m, classes=k)
        s = torch.tensor(m, dtype=torch.float64, requires_grad=True)
        logits = torch.cat([s[None], torch.zeros(k - 1, dtype=torch.float64)])[None]
        ce = torch.nn.functional.cross_entropy(logits, torch.tensor([0]), label_smoothing=eps)
        (g,) = torch.autograd.grad(ce, s)
        assert abs(float(g)) < 1e-9                              # stationary at the margin ...
        for off in (-1.0, 1.0):                                  # ... and a minimum: both sides are higher
            lo = torch.cat([torch.tensor([m + off], dtype=torch.float64), torch.zeros(k - 1, dtype=torch.float64)])[None]
            assert torch.nn.functional.cross_entropy(lo, torch.tensor([0]), label_smoothing=eps) > ce
    assert margins(np.array([[3.0, 1.0, 2.5], [0.0, 1.0, -1.0]]), np.array([0, 2])).tolist() == [0.5, -2.0]
    with pytest.raises(ValueError, match="margin must be > 0"):
        smoothing_for_margin(-0.5, classes=7)


def test_margin_quantile_sets_one_smoothing_per_judge_from_the_real_faces():
    torch.set_num_threads(1)
    data, _, _ = _data()
    cfg = _config(1.0)
    tr = Trainer(config=dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, nearest_mean_margin_quantile=0.5)),
                 data=data)
    assert set(tr.judge_smoothing) == {"identity", "expression", "viseme"}
    assert all(0.0 < e < 1.0 for e in tr.judge_smoothing.values())
    log = tr.train_step()
    assert np.isfinite(log["cls_nearest_mean"])
    with pytest.raises(ValueError, match=r"in \(0, 1\)"):
        Trainer(config=dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, nearest_mean_margin_quantile=1.5)),
                data=data)


def test_linear_neutralizer_recovers_the_expression_of_additive_faces():
    from mien_training.gan.linear_neutralizer import LinearNeutralizer, fit_linear_neutralizer

    # faces = neutral_i + expression_e with independent random identity and expression directions
    rng = np.random.default_rng(0)
    n_v, ids, exprs = 30, 12, 6
    id_basis, ex_basis = rng.normal(size=(4, n_v * 3)), rng.normal(size=(3, n_v * 3))
    neutral = 50.0 + rng.normal(size=(ids, 4)) @ id_basis
    ex = np.concatenate([np.zeros((1, 3)), rng.normal(size=(exprs - 1, 3))]) @ ex_basis
    faces = (neutral[:, None] + ex[None]).reshape(ids * exprs, n_v, 3).astype(np.float32)
    rows = np.arange(ids * exprs)
    neutral_row = (rows // exprs) * exprs                       # expression 0 = the neutral face
    fit = fit_linear_neutralizer(faces, index=rows, neutral_of=neutral_row, components=7, ridge=1e-9)
    assert fit.residual_mm < 1e-3 and fit.neutral_rms_mm < 1e-3
    e = LinearNeutralizer(fit)(torch.from_numpy(faces)).numpy().reshape(ids, exprs, -1)
    np.testing.assert_allclose(e, np.broadcast_to(ex[None], e.shape), atol=1e-3)
    with pytest.raises(ValueError, match="at least 7 faces"):
        fit_linear_neutralizer(faces, index=rows[:5], neutral_of=neutral_row[:5], components=7)


def test_trainer_can_judge_expressions_through_the_neutralizer():
    torch.set_num_threads(1)
    data, de, _ = _data()
    cfg = _config(1.0)
    tr = Trainer(config=dataclasses.replace(cfg, loss=dataclasses.replace(
        cfg.loss, nearest_mean_expression_from="neutralizer", nearest_mean_margin_quantile=0.5)), data=data)
    assert tr.neutralizer is not None and tr.neutralizer_fit["residual_mm"] < 1e-2
    codes, _, _ = tr.sample_codes(phase="expression", batch=4)
    with torch.no_grad():
        faces = tr.G(**codes)
        torch.testing.assert_close(tr.judged_faces(phase="expression", codes=codes, faces=faces), tr.neutralizer(faces))
    # the neutral class' centre is (about) no expression, the others the true displacements
    np.testing.assert_allclose((tr.judges["expression"].centres + tr.judges["expression"].origin).numpy(),
                               de.reshape(de.shape[0], -1), atol=1e-2)
    assert np.isfinite(tr.train_step()["loss_g"])
    with pytest.raises(ValueError, match="nearest_mean_expression_from"):
        Trainer(config=dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, nearest_mean_expression_from="x")),
                data=data)


def test_fitting_the_neutralizer_leaves_the_global_random_state_alone():
    from mien_training.gan.linear_neutralizer import fit_linear_neutralizer

    data, _, _ = _data()
    lab = data.labels
    neutral = {int(lab.identity[i]): int(i) for i in np.nonzero(lab.viseme == 0)[0]}
    rows = np.arange(len(lab.identity))
    before = torch.random.get_rng_state()
    a = fit_linear_neutralizer(data.vertices, index=rows, neutral_of=np.array([neutral[int(i)] for i in lab.identity]),
                               components=8)
    assert torch.equal(torch.random.get_rng_state(), before)
    b = fit_linear_neutralizer(data.vertices, index=rows, neutral_of=np.array([neutral[int(i)] for i in lab.identity]),
                               components=8)
    np.testing.assert_array_equal(a.weights, b.weights)            # the fit is deterministic


def test_the_judge_can_be_limited_to_some_factors():
    torch.set_num_threads(1)
    data, _, _ = _data()
    cfg = _config(1.0)
    only = lambda fs: dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, nearest_mean_factors=fs))  # noqa: E731
    tr = Trainer(config=only(("identity",)), data=data)
    assert set(tr.judges) == {"identity"} and tr.neutralizer is None
    logs = [tr.train_step() for _ in range(2)]                     # identity, then expression phase
    assert "cls_nearest_mean" in logs[0] and "cls_nearest_mean" not in logs[1]
    with pytest.raises(ValueError, match="not class heads"):
        Trainer(config=only(("jaw",)), data=data)


def test_judge_options_are_checked_by_the_command_line(tmp_path, capsys):
    from mien_training.gan.config import parse_labelled_factors, parse_open_unit_interval

    assert parse_labelled_factors("viseme, expression") == ("expression", "viseme")   # LABELLED_FACTORS order
    assert parse_labelled_factors("") == ()
    for bad in ("identity,smile", "noise", "expression,expression"):
        with pytest.raises(ValueError):
            parse_labelled_factors(bad)
    assert parse_open_unit_interval("0.5") == 0.5
    for bad in ("0", "1", "1.5", "-0.1", "half", "nan"):
        with pytest.raises(ValueError):
            parse_open_unit_interval(bad)
    # argparse refuses them before any data is loaded, with the parser's own message
    for argv, msg in ((["--nearest-mean-factors", "identity,smile"], "unknown factor(s) smile"),
                      (["--nearest-mean-margin-quantile", "1.5"], "not strictly between 0 and 1"),
                      (["--factor-dims", "identity=5"], "factor dims must name")):
        with pytest.raises(SystemExit) as e:
            main(["--run", str(tmp_path / "never"), *argv])
        assert e.value.code == 2 and msg in capsys.readouterr().err
    assert not (tmp_path / "never").exists()


def test_a_report_trainer_may_skip_the_judges_and_loads_the_same_networks(tmp_path):
    from mien_training.gan.train import run

    torch.set_num_threads(1)
    data, _, _ = _data()
    run(run_dir=tmp_path / "r", config=_config(1.0), resume=False, data=data)
    with_j = Trainer(config=_config(1.0), data=data)
    without = Trainer(config=_config(1.0), data=data, with_judges=False)
    assert set(with_j.judges) == {"identity", "expression", "viseme"} and without.judges == {}
    for tr in (with_j, without):
        tr.load(tmp_path / "r" / "checkpoint.pt")
    assert all(torch.equal(a, b) for a, b in zip(with_j.G.state_dict().values(), without.G.state_dict().values()))
    assert torch.equal(with_j.gen.get_state(), without.gen.get_state())
