"""The goals section of ``gan.evaluate``: checked on the longest-trained full model when there is one."""

import pytest

from mien_training.gan.evaluate import AREA, LONGER, goal_lines


def _row(*, dec_id: float, dec_exp: float, spec: float) -> dict:
    return {"decoupling": {"identity": {"percent_same": dec_id}, "expression": {"percent_same": dec_exp},
                           "chance": {"identity": {"percent_same": 1.0}, "expression": {"percent_same": 10.0}}},
            "ground_truth": {"expression_ratio": 0.5}, "diversity": {"global": 4.0, "identity": 2.0, "expression": 3.0},
            "specificity": {"mean_mm": spec}, "landmarks": {k: {"rmse_mm": 2.5} for k in ("0", "0.01", "10")}}


def _report(results: dict, runs: dict) -> dict:
    return {"results": results, "gan_runs": runs,
            "data": {"diversity": {"global": 4.2, "identity": 2.1, "expression": 3.1},
                     "ground_truth": {"expression_ratio": 0.2}}}


def test_goals_use_the_longer_run_and_summarise_the_other():
    res = {"GAN (full)": _row(dec_id=20.0, dec_exp=30.0, spec=6.0),
           LONGER: _row(dec_id=99.0, dec_exp=80.0, spec=2.0),
           "MAE": _row(dec_id=60.0, dec_exp=40.0, spec=4.0)}
    runs = {"GAN (full)": {"run": "training/runs/gan/full", "step": 900},
            LONGER: {"run": "training/runs/gan/full_long", "step": 9000}}
    text = "\n".join(goal_lines(_report(res, runs)))
    assert f"Checked on **{LONGER}** (`training/runs/gan/full_long`, step 9000)" in text
    assert "GAN 80.0% vs MAE 40.0% — met" in text
    assert "Identity decoupling ≥ 98%: GAN 99.0% — met" in text
    assert "GAN 2.00 mm vs MAE 4.00 mm — met" in text
    assert "GAN (full) (`training/runs/gan/full`, step 900): Dec-Id 20.0%, Dec-Exp 30.0%" in text


def test_goals_fall_back_to_the_full_run():
    res = {"GAN (full)": _row(dec_id=20.0, dec_exp=30.0, spec=6.0), "MAE": _row(dec_id=60.0, dec_exp=40.0, spec=4.0)}
    text = "\n".join(goal_lines(_report(res, {"GAN (full)": {"run": "training/runs/gan/full", "step": 900}})))
    assert "Checked on **GAN (full)**" in text and "**missed**" in text
    assert LONGER not in text


def test_report_names_its_own_json(tmp_path):
    from mien_training.gan.evaluate import REPORT
    from mien_training.report_files import shown_path
    assert shown_path(REPORT.with_suffix(".json")) == "training/reports/gan.json"
    assert shown_path(REPORT.with_name("gan_long.json")) == "training/reports/gan_long.json"
    outside = tmp_path / "x.json"
    assert shown_path(outside) == str(outside)


def test_goals_prefer_the_area_weighted_run_and_summarise_both_others():
    res = {"GAN (full)": _row(dec_id=20.0, dec_exp=30.0, spec=6.0), LONGER: _row(dec_id=22.0, dec_exp=45.0, spec=5.7),
           AREA: _row(dec_id=70.0, dec_exp=60.0, spec=4.1), "MAE": _row(dec_id=60.0, dec_exp=40.0, spec=4.0)}
    runs = {"GAN (full)": {"run": "training/runs/gan/full", "step": 900},
            LONGER: {"run": "training/runs/gan/full_long", "step": 7500},
            AREA: {"run": "training/runs/gan/area_lap", "step": 7500}}
    text = "\n".join(goal_lines(_report(res, runs)))
    assert f"Checked on **{AREA}** (`training/runs/gan/area_lap`, step 7500)" in text
    assert "GAN 60.0% vs MAE 40.0% — met" in text and "Identity decoupling ≥ 98%: GAN 70.0% — **missed**" in text
    assert f"- {LONGER} (`training/runs/gan/full_long`, step 7500): Dec-Id 22.0%" in text
    assert "- GAN (full) (`training/runs/gan/full`, step 900): Dec-Id 20.0%" in text


@pytest.mark.parametrize("preferred,other", [("pair_id", "area_lap"), ("pair_id", "pair_id_exp"),
                                             ("pair_id_exp", "area_lap")])
def test_goals_prefer_the_shipped_pair_critic_run_when_present(preferred, other):
    """GOAL_ORDER: the shipped identity pair critic run first, then the two-critic experiment, then area_lap."""
    from mien_training.gan.evaluate import GAN_RUNS
    name = dict(GAN_RUNS)
    res = {name[other]: _row(dec_id=45.0, dec_exp=31.0, spec=5.2), name[preferred]: _row(dec_id=80.0, dec_exp=50.0, spec=5.0),
           "MAE": _row(dec_id=60.0, dec_exp=40.0, spec=4.0)}
    runs = {name[other]: {"run": f"training/runs/gan/{other}", "step": 7500},
            name[preferred]: {"run": f"training/runs/gan/{preferred}", "step": 3722}}
    text = "\n".join(goal_lines(_report(res, runs)))
    assert f"Checked on **{name[preferred]}** (`training/runs/gan/{preferred}`, step 3722)" in text
    assert f"- {name[other]} (`training/runs/gan/{other}`, step 7500): Dec-Id 45.0%" in text


def test_goals_name_a_linked_checkpoint_and_its_settings():
    import dataclasses

    from mien_training.gan.evaluate import PAIR
    from mien_training.gan.config import GanConfig, settings_beyond_defaults

    assert settings_beyond_defaults(GanConfig()) == {}
    cfg = GanConfig()
    cfg = dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, lambda_pair=1.0, lambda_3=2.0),
                              labels=dataclasses.replace(cfg.labels, seed=7),
                              optim=dataclasses.replace(cfg.optim, steps=123, threads=1))   # optimiser: left out
    settings = settings_beyond_defaults(cfg)
    assert settings == {"loss.lambda_3": 2.0, "loss.lambda_pair": 1.0, "labels.seed": 7}
    res = {PAIR: _row(dec_id=90.0, dec_exp=50.0, spec=4.5), "MAE": _row(dec_id=60.0, dec_exp=40.0, spec=4.0)}
    runs = {PAIR: {"run": "training/runs/gan_x/pair_id", "step": 5000, "settings": settings,
                   "checkpoint": "training/runs/gan/ft/checkpoint_step5000.pt"}}
    text = "\n".join(goal_lines(_report(res, runs)))
    assert (f"Checked on **{PAIR}** (`training/runs/gan_x/pair_id`, step 5000, checkpoint "
            "`training/runs/gan/ft/checkpoint_step5000.pt`; lambda_3 = 2.0, lambda_pair = 1.0, seed = 7)") in text


def test_goals_are_checked_on_a_bundle_row_first_and_name_its_decoder(tmp_path):
    from mien_training.gan.evaluate import PAIR, parse_bundle_row

    res = {"GAN (projected bundle)": _row(dec_id=95.0, dec_exp=44.0, spec=4.0),
           PAIR: _row(dec_id=90.0, dec_exp=46.0, spec=4.5), "MAE": _row(dec_id=60.0, dec_exp=40.0, spec=4.2)}
    runs = {"GAN (projected bundle)": {"run": "training/runs/bundles/x", "bundle": "training/runs/bundles/x",
                                       "decoder_sha256": "ab" * 32, "step": None, "settings": {}},
            PAIR: {"run": "training/runs/gan/pair_id", "step": 7000}}
    text = "\n".join(goal_lines(_report(res, runs)))
    assert "Checked on **GAN (projected bundle)** (bundle `training/runs/bundles/x`, decoder.onnx sha256 abababababab…)" in text
    assert "GAN 4.00 mm vs MAE 4.20 mm — met" in text
    assert f"- {PAIR} (`training/runs/gan/pair_id`, step 7000): Dec-Id 90.0%" in text
    # NAME=PATH of --bundle: a bundle folder, both parts given
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "manifest.json").write_text("{}")
    assert parse_bundle_row(f"GAN (b)={tmp_path / 'b'}") == ("GAN (b)", tmp_path / "b")
    for bad in ("no-equals-sign", f"={tmp_path / 'b'}", "GAN (c)=", f"GAN (c)={tmp_path}"):
        with pytest.raises(ValueError):
            parse_bundle_row(bad)
