"""gan.seed_spread_report: evaluate_gan reports at several seeds pooled per row, refused when they differ
in more than the seed, the bundle's goals checked on the mean and per seed."""

from __future__ import annotations

import hashlib
import json
import math

import pytest

from mien_training.gan.seed_spread_report import (CARD_BEGIN, CARD_END, SeedSpreadError, card_section, main,
                                                  render, seed_spread)

SHA = "ab" * 32
OTHER_SHA = "cd" * 32


def _result(*, dec_id: float, dec_exp: float, sp: float = 3.8, std: float = 7.0) -> dict:
    dec = lambda v: {"percent_same": v, "std_over_anchors": std, "n": 100}   # noqa: E731
    return {
        "decoupling": {"identity": dec(dec_id), "expression": dec(dec_exp),
                       "chance": {"identity": {"percent_same": 0.5}, "expression": {"percent_same": 20.0}}},
        "ground_truth": {"expression_ratio": 0.8, "identity_ratio": 0.36},
        "diversity": {"global": 14.0, "identity": 2.9, "expression": 13.8},
        "specificity": {"mean_mm": sp},
        "landmarks": {k: {"rmse_mm": 3.0} for k in ("0", "0.01", "10")},
        "off_manifold": {"off_span_rms_mm": 0.45},
    }


def _report(*, seed: int, gan_name: str, dec_id: float, mae_exp: float = 45.0, tau_id: float = 0.41,
            sizes: dict | None = None, sha: str = SHA) -> dict:
    return {
        "command": f"python -m mien_training.evaluate_gan --seed {seed}", "finished_utc": "2026-12-22 04:00:00",
        "sizes": {"decoupling_n": 100, "decoupling_m": 10, **(sizes or {}), "seed": seed},
        "corpus": {"key": "corpus-test"},
        "embedding": {"thresholds": {"identity": {"tau": tau_id}, "expression": {"tau": 1.08}}},
        "gan_runs": {gan_name: {"decoder_sha256": sha}},
        "data": {"diversity": {"global": 14.4, "identity": 2.85, "expression": 14.0}},
        "results": {gan_name: _result(dec_id=dec_id, dec_exp=68.0),
                    "MAE": _result(dec_id=65.0, dec_exp=mae_exp, sp=4.25)},
    }


def _three() -> list[tuple[str, dict]]:
    return [("r0.json", _report(seed=0, gan_name="GAN (candidate)", dec_id=98.1)),
            ("r1.json", _report(seed=1, gan_name="GAN (shipped)", dec_id=96.9, mae_exp=50.0)),
            ("r2.json", _report(seed=2, gan_name="GAN (shipped)", dec_id=97.5, mae_exp=40.0))]


def test_rows_are_pooled_by_decoder_sha_and_the_goals_read_the_mean_and_each_seed():
    d = seed_spread(reports=_three(), bundle_sha256=SHA, bundle_label="b")
    row = d["rows"][f"sha256:{SHA}"]
    assert row["names"] == ["GAN (candidate)", "GAN (shipped)"] and row["seeds"] == [0, 1, 2]
    s = row["metrics"]["dec_id"]
    assert s["mean"] == pytest.approx((98.1 + 96.9 + 97.5) / 3)
    assert s["sd"] == pytest.approx(math.sqrt(((98.1 - 97.5) ** 2 + (96.9 - 97.5) ** 2) / 2))
    assert (s["min"], s["max"]) == (96.9, 98.1)
    goals = {g["goal"]: g for g in d["goals"]}
    dec_id = goals["identity decoupling >= 98%"]
    assert not dec_id["met_on_mean"] and (dec_id["seeds_met"], dec_id["seeds"]) == (1, 3)
    exp = next(g for g in d["goals"] if g["goal"].startswith("expression decoupling"))
    assert exp["mean"] == pytest.approx(68.0 - 45.0) and exp["seeds_met"] == 3     # paired by seed
    sp = next(g for g in d["goals"] if g["goal"].startswith("specificity"))
    assert sp["met_on_mean"] and sp["mean"] == pytest.approx(3.8 - 4.25)
    assert d["within_seed_error"]["identity"]["mean_se"] == pytest.approx(0.7)
    mae = d["paired"]["name:MAE"]["metrics"]
    assert mae["dec_id"]["mean"] == pytest.approx(97.5 - 65.0) and mae["dec_id"]["bundle_better"] == 3
    assert mae["sp"]["mean"] == pytest.approx(3.8 - 4.25) and mae["sp"]["bundle_better"] == 3   # lower is better
    md = render(d, command="python -m mien_training.gan.seed_spread_report")
    assert "**missed on the mean**; met at 1 of 3 seeds alone" in md
    assert "GAN (candidate) = GAN (shipped)" in md


def test_another_bundle_is_compared_seed_by_seed_on_the_seeds_it_shares():
    reps = _three()
    for (_, rep), dec_id in zip(reps[1:], (95.9, 96.5)):
        rep["gan_runs"]["GAN (previous)"] = {"decoder_sha256": OTHER_SHA}
        rep["results"]["GAN (previous)"] = _result(dec_id=dec_id, dec_exp=69.0, sp=3.9)
    d = seed_spread(reports=reps, bundle_sha256=SHA, bundle_label="b")
    prev = d["paired"][f"sha256:{OTHER_SHA}"]
    assert prev["seeds"] == [1, 2]
    assert prev["metrics"]["dec_id"]["mean"] == pytest.approx(1.0)
    assert prev["metrics"]["dec_exp"]["bundle_better"] == 0 and prev["metrics"]["sp"]["bundle_better"] == 2
    assert "- Against GAN (previous), seed by seed at seeds 1, 2: Dec-Id +1.0 points (better at 2 of 2)" in \
        card_section(d, report="r.md")


def test_the_goal_is_met_when_the_mean_is():
    reps = [(f"r{s}.json", _report(seed=s, gan_name="G", dec_id=v)) for s, v in ((0, 98.5), (3, 97.9))]
    g = seed_spread(reports=reps, bundle_sha256=SHA, bundle_label="b")["goals"][0]
    assert g["met_on_mean"] and g["seeds_met"] == 1


@pytest.mark.parametrize("change, message", [
    (lambda r: r["sizes"].update(seed=0), "both at seed 0"),
    (lambda r: r["sizes"].update(decoupling_m=40), "differ in evaluation sizes ['decoupling_m']"),
    (lambda r: r["embedding"]["thresholds"]["identity"].update(tau=0.43), "different identity embedding nets"),
    (lambda r: r["corpus"].update(key="corpus-other"), "evaluated on corpus corpus-other"),
    (lambda r: r["gan_runs"]["GAN (shipped)"].update(decoder_sha256=OTHER_SHA), "is a row of 2 of the 3 reports"),
])
def test_reports_that_differ_in_more_than_the_seed_are_refused(change, message):
    reps = _three()
    change(reps[1][1])
    with pytest.raises(SeedSpreadError, match=message.replace("[", r"\[").replace("]", r"\]")):
        seed_spread(reports=reps, bundle_sha256=SHA, bundle_label="b")


def test_one_report_is_not_a_spread():
    with pytest.raises(SeedSpreadError, match="at least two"):
        seed_spread(reports=_three()[:1], bundle_sha256=SHA, bundle_label="b")


def test_cli_writes_the_report_and_replaces_its_card_section_in_place(tmp_path):
    bundle = tmp_path / "ict-gan"
    bundle.mkdir()
    (bundle / "decoder.onnx").write_bytes(b"not really onnx, only hashed")
    sha = hashlib.sha256((bundle / "decoder.onnx").read_bytes()).hexdigest()
    paths = []
    for i, (_, rep) in enumerate(_three()):
        for run in rep["gan_runs"].values():
            run["decoder_sha256"] = sha
        paths.append(tmp_path / f"r{i}.json")
        paths[-1].write_text(json.dumps(rep))
    card = bundle / "MODEL_CARD.md"
    card.write_text("# card\n\n## Limitations\n\n- some\n")
    argv = [a for p in paths for a in ("--eval", str(p))] + ["--gan-bundle", str(bundle),
                                                            "--out", str(tmp_path / "spread.md"), "--card", str(card)]
    main(argv)
    main(argv)                                   # a rerun replaces the section, it does not add a second one
    text = card.read_text()
    assert text.count(CARD_BEGIN) == 1 and text.count(CARD_END) == 1
    assert text.index(CARD_BEGIN) < text.index("## Limitations")
    assert "Per seed, Dec-Id of this bundle: 0: 98.1, 1: 96.9, 2: 97.5." in text
    data = json.loads((tmp_path / "spread.json").read_text())
    assert data["seeds"] == [0, 1, 2] and data["command"].startswith("python -m mien_training.gan.seed_spread_report")
    assert card_section(data, report="r.md").startswith(CARD_BEGIN)


def test_cli_refuses_an_unreadable_report(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SystemExit) as e:
        main(["--eval", str(bad), "--eval", str(bad)])
    assert e.value.code == 2 and "bad.json" in capsys.readouterr().err


def test_a_report_without_an_entry_the_pooling_reads_is_refused_not_a_traceback():
    reps = _three()
    del reps[2][1]["embedding"]["thresholds"]["expression"]
    with pytest.raises(SeedSpreadError, match="not an evaluate_gan report of this version"):
        seed_spread(reports=reps, bundle_sha256=SHA, bundle_label="b")
