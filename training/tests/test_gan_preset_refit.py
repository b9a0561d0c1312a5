"""``gan.preset_refit`` on a tiny synthetic GAN bundle (400-vertex grid, hidden 32, written by the
exporter): the closed-form objective equals the decoded one, Adam lowers it, the codes stay finite and
within the prior bound, ``--write`` changes only the refit presets' codes, and the parity fixture follows.
Fast (a few seconds), no corpus needed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mien_training.bundles.gan import FACTORS, GanTemplate, load_bundle_generator
from mien_training.bundles.ort import ort_session
from mien_training.export.gan_bundle import factor_priors, label_presets, round_generator_fp16, write_gan_bundle
from mien_training.export.gan_parity import parity_cases, write_parity_fixture
from mien_training.gan import preset_refit as pr
from mien_training.gan.config import GeneratorConfig
from mien_training.gan.generator import Generator

torch.set_num_threads(1)
DIMS = {"identity": 65, "expression": 20, "viseme": 10, "noise": 5}
EMOTIONS = ["neutral", "anger", "happiness"]
VISEMES = ["sil", "PP", "aa"]
SIDE = 20
N = SIDE * SIDE
EVAL = 300


def _template() -> GanTemplate:
    ij = np.stack(np.meshgrid(np.arange(SIDE), np.arange(SIDE), indexing="ij"), -1).reshape(-1, 2)
    tris = [[i * SIDE + j, (i + 1) * SIDE + j, i * SIDE + j + 1] for i in range(SIDE - 1) for j in range(SIDE - 1)]
    return GanTemplate(positions=np.concatenate([ij * 5.0, np.zeros((N, 1))], 1), triangles=np.asarray(tris),
                       uvs=ij / (SIDE - 1.0), landmarks=np.arange(0, 68 * 3, 3), eval_vertex_count=EVAL)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny GAN bundle and data fields: each refit preset's field is its displacement at a target code
    (reachable at the prior-mean identity) that differs from the preset's shipped code."""
    out = tmp_path_factory.mktemp("refit") / "tiny-gan"
    g = torch.Generator().manual_seed(0)
    gen = Generator(reference=_template().positions, config=GeneratorConfig(hidden=32))
    with torch.no_grad():
        for p in gen.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * (0.3 if p.ndim > 1 else 0.1))
    gen16, _ = round_generator_fp16(generator=gen.eval(), n_vertices=N)
    rng = np.random.default_rng(1)
    names = {"identity": [f"t{k}" for k in range(6)], "expression": EMOTIONS, "viseme": VISEMES}
    codes = {"identity": rng.standard_normal((6, 65)), "expression": rng.standard_normal((3, 20)),
             "viseme": rng.standard_normal((3, 10))}
    presets = label_presets(label_names=names, fixed_codes=codes, factor_dims=DIMS)
    priors = factor_priors(factor_dims=DIMS)
    write_gan_bundle(out=out, generator=gen16, factor_dims=DIMS, template=_template(), priors=priors, presets=presets,
                     bundle_id="tiny-gan", model_card="# tiny\n")
    bg = load_bundle_generator(out)
    fields = {}
    for p in bg.presets:
        if p["name"] in ("anger", "happiness", "viseme_PP", "viseme_aa"):
            target = np.clip(rng.standard_normal(DIMS[p["factor"]]) * 1.5, -2.5, 2.5)
            ref = pr.reference_codes(bg, bg.priors["identity"][0][None])
            alt = dict(ref, **{p["factor"]: target[None]})
            with torch.no_grad():
                x0, x1 = (bg.generator(*(torch.from_numpy(c[f]).float() for f in FACTORS))[0].double().numpy()
                          for c in (ref, alt))
            fields[p["name"]] = x1 - x0
    fields["neutral"] = fields["anger"]          # never refit, whatever the data says
    return {"out": out, "bg": bg, "fields": fields, "gen16": gen16, "priors": priors, "presets": presets}


def test_targets_leave_the_reference_presets_and_identities_alone(tiny):
    t = pr.refit_targets(tiny["bg"].presets, tiny["fields"])
    assert [p["name"] for p in t] == ["anger", "happiness", "viseme_PP", "viseme_aa"]
    assert [p["factor"] for p in t] == ["expression", "expression", "viseme", "viseme"]


def test_objective_is_the_decoded_mean_squared_vertex_error(tiny):
    bg, fields = tiny["bg"], tiny["fields"]
    cfg = pr.RefitConfig(identities=3)
    ids = pr.refit_identities(bg, cfg)
    assert ids.shape == (4, 65) and np.all(ids[0] == 0)
    for factor in ("expression", "viseme"):
        ps = [p for p in pr.refit_targets(bg.presets, fields) if p["factor"] == factor]
        prob = pr.build_problem(bg, ps, fields, eval_vertices=EVAL, identities=ids)
        z = prob.init + np.random.default_rng(2).standard_normal(prob.init.shape)
        got = pr.objective(prob, torch.from_numpy(z), cfg, with_penalty=False).numpy()
        want = [pr.decoded_objective(bg, p, z[j], fields[p["name"]], eval_vertices=EVAL, identities=ids)
                for j, p in enumerate(ps)]
        np.testing.assert_allclose(got, want, rtol=1e-5)
        # the hinge: nothing inside the bound, (excess in sigma)^2 * weight outside
        far = np.zeros_like(z)
        far[:, 0] = 4.0
        pen = pr.objective(prob, torch.from_numpy(far), cfg) - pr.objective(prob, torch.from_numpy(far), cfg,
                                                                             with_penalty=False)
        np.testing.assert_allclose(pen.numpy(), cfg.penalty * 1.0)


def test_refit_lowers_the_objective_and_keeps_codes_in_the_prior(tiny):
    bg, fields = tiny["bg"], tiny["fields"]
    cfg = pr.RefitConfig(steps=150, identities=3)
    res = pr.run_refit(bg, fields, eval_vertices=EVAL, config=cfg)
    assert [r.name for r in res] == ["anger", "happiness", "viseme_PP", "viseme_aa"]
    for r in res:
        assert r.loss_after < 0.5 * r.loss_before, (r.name, r.loss_before, r.loss_after)
        assert r.history[0] == pytest.approx(r.loss_before) and min(r.history) >= r.loss_after - 1e-9
        assert np.all(np.isfinite(r.code_after)) and np.all(np.abs(r.code_after) <= cfg.bound + 1e-6)
        assert np.array_equal(r.code_after, r.code_after.astype(np.float32).astype(np.float64))
        p = next(q for q in bg.presets if q["name"] == r.name)
        before = pr.fidelity(bg, p, r.code_before, fields[r.name], eval_vertices=EVAL)
        after = pr.fidelity(bg, p, r.code_after, fields[r.name], eval_vertices=EVAL)
        assert after["cosine"] > max(before["cosine"], 0.9)
    # deterministic
    again = pr.run_refit(bg, fields, eval_vertices=EVAL, config=cfg)
    assert all(np.array_equal(a.code_after, b.code_after) for a, b in zip(res, again))


def test_write_changes_only_the_refit_codes_and_the_fixture_follows(tiny, tmp_path):
    import shutil

    bundle = tmp_path / "tiny-gan"
    shutil.copytree(tiny["out"], bundle)
    fixture = tmp_path / "ref.json"
    write_parity_fixture(path=fixture, bundle=bundle, generator16=tiny["gen16"], generator32=tiny["gen16"],
                         cases=parity_cases(priors=tiny["priors"], presets=tiny["presets"]), bundle_label="tiny")
    before_text = (bundle / "manifest.json").read_text()
    before = json.loads(before_text)
    fx_before = json.loads(fixture.read_text())
    res = pr.run_refit(tiny["bg"], tiny["fields"], eval_vertices=EVAL, config=pr.RefitConfig(steps=20, identities=2))
    new = {r.name: r.code_after for r in res}
    old = pr.write_preset_codes(bundle, new)
    assert sorted(old) == sorted(new)
    text = (bundle / "manifest.json").read_text()
    after = json.loads(text)
    assert text == json.dumps(after, indent=2, allow_nan=False) + "\n"
    for p, q in zip(before["presets"], after["presets"]):
        if p["name"] in new:
            assert q["code"] == [float(x) for x in np.asarray(new[p["name"]], np.float32)] != p["code"]
            assert "gan.preset_refit" in q["description"]
            p.pop("description"), q.pop("description")
        p.pop("code"), q.pop("code")
    assert before == after             # everything but the refit presets' codes and descriptions is as it was
    # reading back, the bundle decodes with the new codes (the same bytes as a re-export would write)
    assert [p["code"] for p in load_bundle_generator(bundle).presets if p["name"] == "anger"][0] == \
        [float(x) for x in np.asarray(new["anger"], np.float32)]
    changed = pr.refresh_parity_fixture(bundle, fixture)
    fx = json.loads(fixture.read_text())
    names = {c["name"] for c in fx_before["cases"] if set(c["presets"].values()) & set(new)}
    assert set(changed) == names and "anger" in names and "prior_mean" not in names
    by_name = {p["name"]: p for p in json.loads(text)["presets"]}
    s = ort_session(bundle / "decoder.onnx")
    for c, c0 in zip(fx["cases"], fx_before["cases"]):
        for f, n in c["presets"].items():
            assert c["codes"][f] == [float(x) for x in np.asarray(by_name[n]["code"], np.float32)]
        if c["name"] not in names:
            assert c == c0
            continue
        assert "refit" in c and c["fp16_vs_fp32_weights_max_abs_mm"] == c0["fp16_vs_fp32_weights_max_abs_mm"]
        y = s.run(None, {f: np.asarray(c["codes"][f], np.float32)[None] for f in FACTORS})[0][0]
        np.testing.assert_allclose(y[fx["vertex_indices"]], c["vertices"], atol=fx["tolerance_mm"], rtol=0)
        assert abs(float(y.astype(np.float64).sum()) - c["checksum_sum"]) < 1e-2
    import hashlib
    assert fx["sha256"]["manifest.json"] == hashlib.sha256((bundle / "manifest.json").read_bytes()).hexdigest()
    assert pr.refresh_parity_fixture(bundle, fixture) == []     # nothing left to refresh


def test_write_refuses_a_manifest_in_another_layout_and_bad_codes(tiny, tmp_path):
    import shutil

    bundle = tmp_path / "b"
    shutil.copytree(tiny["out"], bundle)
    with pytest.raises(ValueError, match="no preset"):
        pr.write_preset_codes(bundle, {"joy": np.zeros(20)})
    with pytest.raises(ValueError, match="shape"):
        pr.write_preset_codes(bundle, {"anger": np.zeros(10)})
    with pytest.raises(ValueError, match="shape"):
        pr.write_preset_codes(bundle, {"anger": np.full(20, np.nan)})
    m = json.loads((bundle / "manifest.json").read_text())
    (bundle / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="layout"):
        pr.write_preset_codes(bundle, {"anger": np.zeros(20)})
    assert (bundle / "manifest.json").read_text() == json.dumps(m)
