"""evaluation.code_leakage: variance shares per latent code, read out in the ICT span (fast, CPU)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mien_training.evaluation.code_leakage import (CodeLeakageConfig, data_code_leakage, model_code_leakage,
                                                   part_rms, variance_share)
from mien_training.evaluation.decoupling_ground_truth import IctReadout
from mien_training.evaluation.face_models import LinearFaceModel, PriorFaceModel, REPO_ROOT, load_gan_bundle

N_V, D_ID, D_EXP = 40, 5, 3


def _readout(seed=0) -> IctReadout:
    rng = np.random.default_rng(seed)
    modes = rng.normal(size=(D_ID + D_EXP, 3 * N_V))
    mu = rng.normal(size=3 * N_V)
    return IctReadout(mu=mu, solve=np.linalg.pinv(modes), modes=modes, d_id=D_ID, region=N_V)


def _additive(ro: IctReadout) -> LinearFaceModel:
    """A model whose identity code drives exactly the read-out's identity modes, and likewise for expression."""
    return LinearFaceModel(name="additive", mean=ro.mu, id_basis=ro.modes[:D_ID].T, exp_basis=ro.modes[D_ID:].T,
                           prior_mean={"identity": np.zeros(D_ID), "expression": np.zeros(D_EXP)},
                           prior_std={"identity": np.ones(D_ID), "expression": np.full(D_EXP, 0.3)})


class _Entangled(PriorFaceModel):
    """The expression part scales with the first identity code: the identity code moves the expression."""

    def __init__(self, ro: IctReadout) -> None:
        super().__init__(name="entangled", prior_mean={"identity": np.zeros(D_ID), "expression": np.zeros(D_EXP)},
                         prior_std={"identity": np.ones(D_ID), "expression": np.ones(D_EXP)})
        self.ro = ro

    def decode(self, codes, *, vertices=None):
        a = torch.as_tensor(self.ro.modes[:D_ID], dtype=torch.float32)
        b = torch.as_tensor(self.ro.modes[D_ID:], dtype=torch.float32)
        i, e = codes["identity"].float(), codes["expression"].float()
        x = torch.as_tensor(self.ro.mu, dtype=torch.float32) + i @ a + (e * (1.0 + 2.0 * i[:, :1])) @ b
        x = x.reshape(len(i), N_V, 3)
        return x if vertices is None else x[:, vertices]


def test_variance_share_is_zero_for_constant_groups_and_one_for_random_groups():
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(4000, 6))
    assert variance_share(np.repeat(ref[:100, None], 5, axis=1), ref).share < 1e-12
    est = variance_share(ref.reshape(400, 10, 6), ref)
    assert abs(est.share - 1.0) < 3 * est.standard_error + 1e-9
    assert 0 < est.standard_error < 0.05
    with pytest.raises(ValueError):
        variance_share(ref[:10, None], ref)


def test_additive_codes_move_only_their_own_part_and_shares_sum_to_one():
    ro = _readout()
    r = model_code_leakage(_additive(ro), ro, config=CodeLeakageConfig(anchors=300, partners=10, seed=2))
    s, se = r["shares"], r["standard_errors"]
    for own, other in (("identity", "expression"), ("expression", "identity")):
        assert s[own][f"{own}_mm"] == pytest.approx(1.0, abs=4 * se[own][f"{own}_mm"] + 0.02)
        assert s[own][f"{own}_weights"] == pytest.approx(1.0, abs=4 * se[own][f"{own}_weights"] + 0.02)
        assert s[other][f"{own}_mm"] < 1e-8 and s[other][f"{own}_weights"] < 1e-8
    assert r["rms_mm"]["residual_mm"] < 1e-3        # the model lies in the read-out's span
    for q in ("identity_mm", "expression_mm"):
        assert s["identity"][q] + s["expression"][q] == pytest.approx(1.0, abs=0.1)


def test_an_identity_code_that_scales_the_expression_is_caught():
    ro = _readout()
    r = model_code_leakage(_Entangled(ro), ro, config=CodeLeakageConfig(anchors=200, partners=10, seed=3))
    s = r["shares"]
    assert s["identity"]["expression_mm"] > 0.3          # analytically 4 / (1 + 4 + 1) = 0.67 of the expression part
    assert s["expression"]["identity_mm"] < 1e-8


def test_data_floor_of_an_exact_tensor_has_no_cross_shares():
    ro = _readout()
    rng = np.random.default_rng(4)
    ni, ne = 12, 7
    wi, we = rng.normal(size=(ni, D_ID)), rng.normal(size=(ne, D_EXP))
    faces = (ro.mu + (wi @ ro.modes[:D_ID])[:, None] + (we @ ro.modes[D_ID:])[None]).reshape(ni * ne, N_V, 3)
    r = data_code_leakage(faces, tensor_shape=(ni, ne), readout=ro)
    s = r["shares"]
    assert s["identity"]["expression_mm"] < 1e-8 and s["expression"]["identity_mm"] < 1e-8
    assert s["identity"]["identity_weights"] > 0.5 and s["expression"]["expression_weights"] > 0.5


def test_part_rms_is_zero_for_neutral_faces_and_sees_an_expression_offset():
    ro = _readout()
    rng = np.random.default_rng(5)
    neutral = (ro.mu + rng.normal(size=(30, D_ID)) @ ro.modes[:D_ID]).reshape(30, N_V, 3)
    r = part_rms(ro, neutral)
    assert r["expression_mm"] < 1e-6 and r["residual_mm"] < 1e-6 and r["faces"] == 30
    offset = np.array([0.5, 0.0, 0.0]) @ ro.modes[D_ID:]            # the same expression on every face
    r = part_rms(ro, neutral + offset.reshape(N_V, 3))
    assert r["expression_mm"] == pytest.approx(float(np.sqrt((offset ** 2).sum() / N_V)), rel=1e-6)
    assert r["expression_mm_spread"] < 1e-6


GAN_BUNDLE = REPO_ROOT / "assets" / "models" / "ict-gan"


@pytest.mark.skipif(not (GAN_BUNDLE / "decoder.onnx").is_file(), reason="ict-gan bundle not present")
def test_shipped_gan_bundle_decodes_through_onnx_runtime(tmp_path):
    pytest.importorskip("onnxruntime")
    m = load_gan_bundle(GAN_BUNDLE)
    assert set(m.factor_dims) == {"identity", "expression", "viseme", "noise"}
    assert m.expression_factors == ("expression", "viseme") and m.nuisance_factors == ("noise",)
    codes = m.sample_codes(3, generator=torch.Generator().manual_seed(0))
    full = m.decode(codes)
    assert full.shape == (3, 9409, 3) and torch.isfinite(full).all()
    assert torch.equal(m.decode(codes, vertices=slice(0, 100)), full[:, :100])
    assert float((full[0] - full[1]).norm(dim=-1).mean()) > 1.0       # different codes, different faces (mm)
    assert {"neutral", "viseme_sil"} <= {p["name"] for p in m.presets}
    with pytest.raises(ValueError, match="not gan"):
        load_gan_bundle(REPO_ROOT / "assets" / "models" / "ict-mae")
    (tmp_path / "manifest.json").write_text('{"kind": "gan", "graphs": {}}')
    with pytest.raises(ValueError, match="no decoder graph"):
        load_gan_bundle(tmp_path)


def test_neutral_label_codes_come_from_presets_or_the_fixed_label_codes():
    from types import SimpleNamespace

    from mien_training.gan.code_leakage_report import neutral_label_codes
    e, v = np.arange(4, dtype=np.float32), np.arange(3, dtype=np.float32)
    bundle = SimpleNamespace(presets=[{"name": "neutral", "code": e.tolist()}, {"name": "viseme_sil", "code": v.tolist()}])
    got = neutral_label_codes(bundle)
    assert np.array_equal(got[0], e) and np.array_equal(got[1], v) and "presets" in got[2]
    fixed = {"expression": np.stack([e + 1, e + 2]), "viseme": np.stack([v + 5, v + 6, v + 7])}
    names = {"expression": ("anger", "neutral"), "viseme": ("PP", "FF", "sil")}
    run = SimpleNamespace(presets=[], meta=SimpleNamespace(label_names=names, fixed_codes=fixed))
    got = neutral_label_codes(run)
    assert np.array_equal(got[0], e + 2) and np.array_equal(got[1], v + 7) and "label codes" in got[2]
    # no neutral class, no meta: nothing to measure
    no_neutral = SimpleNamespace(meta=SimpleNamespace(label_names={**names, "expression": ("anger", "joy")}, fixed_codes=fixed))
    assert neutral_label_codes(no_neutral) is None and neutral_label_codes(SimpleNamespace()) is None


def test_card_section_goes_before_the_limitations_and_is_replaced_in_place(tmp_path):
    import copy

    from mien_training.gan.code_leakage_report import CARD_BEGIN, card_section, update_card
    shares = {f: {q: v for q in ("identity_mm", "expression_mm")} for f, v in
              (("identity", 0.5), ("expression", 0.25), ("viseme", 0.125), ("noise", 0.0))}
    d = {"finished_utc": "now", "rows": [{"model": "Training data (corpus tensor)", "shares": shares},
                                         {"model": "GAN bundle `x`", "shares": copy.deepcopy(shares)}],
         "neutral": [{"model": "Training data (corpus neutral faces)", "faces": 7, "expression_mm": 0.1,
                      "expression_mm_spread": 0.1},
                     {"model": "GAN bundle `x`, presets neutral + viseme_sil, random identities", "faces": 9,
                      "expression_mm": 3.5, "expression_mm_spread": 1.0}]}
    sec = card_section(d, command="cmd")
    assert "identity code 50.0%, expression code 25.0%, viseme code 12.5%, noise code 0.0%" in sec
    assert "carry an ICT expression part of 3.50 mm" in sec and "7 neutral faces carry 0.10 mm" in sec
    card = tmp_path / "MODEL_CARD.md"
    card.write_text("# card\n\n## Metrics\n\nm\n\n## Limitations\n\n- l\n")
    update_card(card, sec)
    text = card.read_text()
    assert text.index(CARD_BEGIN) < text.index("## Limitations") and text.endswith("- l\n")
    d["rows"][1]["shares"]["identity"]["expression_mm"] = 0.75
    update_card(card, card_section(d, command="cmd"))     # a rerun replaces the section, no second copy
    again = card.read_text()
    assert again.count(CARD_BEGIN) == 1 and "expression part: identity code 75.0%" in again
    assert "expression part: identity code 50.0%" not in again
    assert again.replace("75.0", "50.0", 1) == text
    with pytest.raises(ValueError, match="no GAN bundle row"):
        card_section({**d, "rows": d["rows"][:1]}, command="cmd")
