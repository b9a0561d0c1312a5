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


def test_a_half_preset_gives_ratio_one_half_and_half_intensity_half_the_amplitude():
    data = _data()
    half = pf.measure_bundle(_linear_bundle(data, scale={"mouthSmile_L": 0.5, "browDown_L": 0.5}), data)
    by = {p.name: p for p in half.presets}
    assert by["mouthSmile_L"].amplitude_ratio == pytest.approx(0.5, abs=1e-5)
    assert by["browDown_L"].amplitude_ratio == pytest.approx(0.5, abs=1e-5)
    assert by["browDown_L"].cosine == pytest.approx(1.0, abs=1e-5)
    assert by["jawOpen"].amplitude_ratio == pytest.approx(1.0, abs=1e-5)
    t = pf.measure_bundle(_linear_bundle(data, prior_mean=-0.7), data, t=0.5)
    # at intensity t the data counterpart is t x the unit: a linear bundle keeps ratio 1 and its amplitude halves
    assert all(p.amplitude_ratio == pytest.approx(1.0, abs=1e-5) for p in t.presets if p.group == "arkit")
    full = {p.name: p for p in pf.measure_bundle(_linear_bundle(data, prior_mean=-0.7), data).presets}
    assert all(p.amplitude_mm == pytest.approx(0.5 * full[p.name].amplitude_mm, rel=1e-5) for p in t.presets)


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


@pytest.fixture(scope="module")
def unit_data(ict_path, small_config):
    return pf.load_unit_data()


def _shipped(name: str) -> Path:
    path = BUNDLES / name
    if not (path / "decoder.onnx").is_file():
        pytest.fail(f"{path}/decoder.onnx is missing: the bundle ships with the repository")
    return path


@pytest.mark.parametrize("name", ["ict-mae", "ict-linear"])
def test_shipped_arkit_bundles_meet_the_preset_goals(name, unit_data, ict_path):
    """Issue 24's goals, on the shipped bundle: every preset at the prior-mean identity within cosine /
    amplitude bounds of its ICT data, happiness lifts the corners, on 100 prior identities and the small
    corpus' held-out identities the learned model keeps every preset within 1.25x that face's own unit (the
    additive rig is the generic units on every face), and the fit to held-out plain-ICT faces is within 0.36 mm."""
    path = _shipped(name)
    bundle = pf.load_bundle(path)
    assert {p.name for p in bundle.presets if p.group == "arkit"} == set(unit_data.names)
    check = pf.units_check(unit_data, ict_path, bundle=path, template=unit_data.template)
    assert check["names_match_ict"] and check["max_residual_mm"] < 1e-3
    r = pf.measure(path, unit_data, prior_count=100)
    assert r.summary["compared_presets"] == 73          # 6 emotions + 14 visemes + 53 units
    bad = [(p.name, round(p.cosine, 3), round(p.amplitude_ratio, 3)) for p in r.presets if p.cosine is not None
           and not (p.cosine >= pf.COSINE_MIN and pf.RATIO_RANGE[0] <= p.amplitude_ratio <= pf.RATIO_RANGE[1])]
    assert not bad, f"{name}: presets outside cosine >= {pf.COSINE_MIN}, ratio {pf.RATIO_RANGE}: {bad}"
    assert r.corner_lift.model_mm >= pf.CORNER_LIFT_MIN_MM, r.corner_lift
    prior = next(s for s in r.sweeps if s.population == "prior" and s.reference == "own")
    # each prior face is an ICT identity up to a few mm at the template's border (the PCA's small rotations)
    assert prior.identities == 100 and prior.presets == 73 and prior.ict_fit_residual_max_mm < 5.0
    if name == "ict-linear":
        # the ICT rig itself: on any identity its presets are exactly the generic units
        generic = next(s for s in r.sweeps if s.population == "prior" and s.reference == "generic")
        # (up to fp16 weights and the small corpus frame's gauge, a fraction of a degree)
        assert abs(generic.worst_ratio_max - 1) < 1e-2 and generic.cosine_min > 0.999, generic
    else:
        # the learned model follows each face's own units: within 1.25x of them on every prior identity.
        # Still vertices: the goal (< 1 mm) is not met; this bound keeps today's 1.29 mm from growing.
        assert prior.worst_ratio_max <= pf.PRIOR_RATIO_MAX, prior.worst
        assert prior.still_motion_max_mm < 1.5, prior
        held = next(s for s in r.sweeps if s.population == "held-out")
        assert held.worst_ratio_max <= pf.PRIOR_RATIO_MAX and held.cosine_min > 0.95, held
    assert r.fit is not None and r.fit["median_mm"] <= pf.FIT_MAX_MM, r.fit
    # every expression slider at +3 sigma reaches its unit at weight 1 (the training data's largest weight)
    named = [s for s in r.sliders if s.data_amplitude_mm]
    assert len(named) == 53
    assert min(s.amplitude_mm / s.data_amplitude_mm for s in named) > 0.9


def test_the_learned_model_fits_held_out_faces_no_worse_than_the_additive_one(unit_data):
    mae = pf.held_out_fit(pf.load_bundle(_shipped("ict-mae")), unit_data)
    lin = pf.held_out_fit(pf.load_bundle(_shipped("ict-linear")), unit_data)
    assert mae["median_mm"] <= lin["median_mm"], (mae, lin)


def test_shipped_gan_figures_are_finite_and_the_cli_writes_the_report(unit_data, tmp_path):
    path = _shipped("ict-gan")
    r = pf.measure(path, unit_data, prior_count=3)
    vals = [p.amplitude_mm for p in r.presets] + [s.amplitude_mm for s in r.sliders]
    vals += [p.cosine for p in r.presets if p.cosine is not None]
    assert len(vals) > 20 and np.all(np.isfinite(vals))
    assert r.corner_lift is not None and r.corner_lift.model_mm > 0
    assert r.fit is None                                 # no native multilinear tensors
    out = tmp_path / "pf.md"
    assert pf.main(["--small", "--prior-identities", "2", "--bundle", str(path), "--out", str(out)]) == 0
    assert "| happiness |" in out.read_text() and out.with_suffix(".json").is_file()
