"""Preset fidelity (mien_training.evaluation.preset_fidelity): exact on a synthetic linear bundle whose
presets are the data's units; finite figures and a positive happiness corner lift on the shipped ict-mae."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mien_training.evaluation import preset_fidelity as pf

BUNDLES = Path(__file__).resolve().parents[2] / "assets" / "models"
NAMES = ["jawOpen", "mouthClose", "mouthSmile_L", "mouthSmile_R", "browDown_L"]


def _data(n: int = 60, e: int = 50, seed: int = 0) -> pf.UnitData:
    rng = np.random.default_rng(seed)
    units = rng.normal(size=(len(NAMES), n, 3))
    for k, v in ((2, 7), (3, 9)):            # the smile units move their corner most, upwards
        units[k, v] = [0.0, 30.0, 0.0]
    return pf.UnitData(names=list(NAMES), units=units, eval_vertices=e)


def _linear_bundle(data: pf.UnitData, *, scale: dict[str, float] | None = None, prior_mean: float = 0.0) -> pf.Bundle:
    """face = base + identity modes + sum_k (code_k - prior_mean) * (unit k, with mouthClose carrying jawOpen as the
    exporter's preset meshes do); presets = the unit codes (a neutral preset at 0 offset) + happiness = both smiles."""
    k = len(data.names)
    rng = np.random.default_rng(1)
    base, id_modes = rng.normal(size=data.units.shape[1:]), rng.normal(size=(2,) + data.units.shape[1:])
    scale = scale or {}
    mean = np.full(k, prior_mean)

    def decode(codes):
        w = codes["expression"] - mean
        return (base[None] + np.einsum("bi,ivc->bvc", codes["identity"], id_modes)
                + np.einsum("bk,kvc->bvc", w, data.units)).astype(np.float32)

    def code(**w):
        c = mean.copy()
        for nm, v in w.items():
            c[data.names.index(nm)] += v * scale.get(nm, 1.0)
        return c

    presets = [pf.Preset("neutral", "emotion", "expression", mean.copy()),
               pf.Preset("happiness", "emotion", "expression", code(mouthSmile_L=1, mouthSmile_R=1))]
    for nm in data.names:
        w = {nm: 1.0, **({"jawOpen": 1.0} if nm == "mouthClose" else {})}
        presets.append(pf.Preset(nm, "arkit", "expression", code(**w)))
    factors = [pf.Factor("identity", np.zeros(2), np.ones(2)), pf.Factor("expression", mean, np.full(k, 2.0))]
    return pf.Bundle(name="synthetic", factors=factors, presets=presets, decode=decode)


def test_presets_that_are_the_units_have_cosine_and_ratio_one():
    data = _data()
    r = pf.measure_bundle(_linear_bundle(data, prior_mean=0.3), data)
    ark = [p for p in r.presets if p.group == "arkit"]
    assert len(ark) == len(NAMES) and r.summary["arkit_presets"] == len(NAMES)
    for p in ark:
        assert p.cosine == pytest.approx(1.0, abs=1e-5), p
        assert p.amplitude_ratio == pytest.approx(1.0, abs=1e-5), p
    assert r.corner_lift.vertices == [7, 9]
    assert r.corner_lift.model_mm == pytest.approx(r.corner_lift.data_mm, abs=1e-4)
    assert r.corner_lift.data_mm == pytest.approx((data.units[2] + data.units[3])[[7, 9], 1].mean(), abs=1e-9)
    assert r.corner_lift.data_mm > 20
    assert r.reference.startswith("neutral preset")


def test_a_half_preset_and_half_intensity_give_ratio_one_half():
    data = _data()
    half = pf.measure_bundle(_linear_bundle(data, scale={"mouthSmile_L": 0.5, "browDown_L": 0.5}), data)
    by = {p.name: p for p in half.presets}
    assert by["mouthSmile_L"].amplitude_ratio == pytest.approx(0.5, abs=1e-5)
    assert by["browDown_L"].amplitude_ratio == pytest.approx(0.5, abs=1e-5)
    assert by["browDown_L"].cosine == pytest.approx(1.0, abs=1e-5)
    assert by["jawOpen"].amplitude_ratio == pytest.approx(1.0, abs=1e-5)
    t = pf.measure_bundle(_linear_bundle(data, prior_mean=-0.7), data, t=0.5)
    assert all(p.amplitude_ratio == pytest.approx(0.5, abs=1e-5) for p in t.presets if p.group == "arkit")


def test_a_wrong_preset_lowers_the_cosine_and_sliders_reach_three_sigma():
    data = _data()
    b = _linear_bundle(data)
    swap = {p.name: p for p in b.presets}
    b.presets = [pf.Preset(p.name, p.group, p.factor, swap["browDown_L"].code) if p.name == "jawOpen" else p for p in b.presets]
    r = pf.measure_bundle(b, data)
    assert {p.name: p for p in r.presets}["jawOpen"].cosine < 0.5
    # slider j at +3 sigma (std 2) moves unit j by 6: its amplitude is 6 x the unit's
    want = [6.0 * np.linalg.norm(data.units[j, :data.eval_vertices], axis=-1).max() for j in range(len(NAMES))]
    assert [s.factor for s in r.sliders] == ["expression"] * len(NAMES)
    np.testing.assert_allclose([s.amplitude_mm for s in r.sliders], want, rtol=1e-5)
    ref = pf.data_reference(data)
    assert ref.jaw_open_mm == pytest.approx(np.linalg.norm(data.units[0, :50], axis=-1).max())


def test_shipped_ict_mae_figures_are_finite_and_happiness_lifts_the_corners(ict_path, small_config, tmp_path):
    if not (BUNDLES / "ict-mae" / "decoder.onnx").is_file():
        pytest.skip("assets/models/ict-mae/decoder.onnx not found")
    data = pf.load_unit_data()
    bundle = pf.load_bundle(BUNDLES / "ict-mae")
    ark = {p.name for p in bundle.presets if p.group == "arkit"}
    assert ark == set(data.names), "ict-mae's ARKit presets are not the corpus' ICT unit names"
    check = pf.units_check(data, ict_path, bundle=BUNDLES / "ict-mae", template=data.template)
    assert check["names_match_ict"] and check["max_residual_mm"] < 1e-3 and abs(check["max_norm_ratio"] - 1) < 1e-5
    r = pf.measure_bundle(bundle, data)
    vals = [p.amplitude_mm for p in r.presets] + [s.amplitude_mm for s in r.sliders]
    vals += [p.cosine for p in r.presets if p.cosine is not None] + [p.amplitude_ratio for p in r.presets if p.cosine is not None]
    assert len(vals) > 100 and np.all(np.isfinite(vals))
    assert all(-1.0 <= p.cosine <= 1.0 for p in r.presets if p.cosine is not None)
    assert r.corner_lift is not None and r.corner_lift.model_mm > 0 and r.corner_lift.data_mm > 0
    assert len(r.sliders) == 20
    out = tmp_path / "pf.md"
    assert pf.main(["--bundle", str(BUNDLES / "ict-mae"), "--out", str(out)]) == 0
    assert "| happiness |" in out.read_text() and out.with_suffix(".json").is_file()
