"""The checkpoint probe's report: one row per checkpoint with the measured figures."""

from mien_training.gan.checkpoint_probe import render


def test_render_has_one_row_per_checkpoint_with_its_figures():
    row = {"checkpoint": "training/runs/gan/x/checkpoint_step900.pt", "step": 900, "identity": 31.66,
           "expression": 30.14, "identity_resample_expression": 44.2, "identity_resample_viseme": 84.5,
           "chance": {"identity": 4.7, "expression": 25.7},
           "ground_truth": {"expression_ratio": 0.841, "identity_ratio": 0.507},
           "diversity": {"global": 10.671, "identity": 5.149, "expression": 9.374}}
    d = {"rows": [row, {**row, "checkpoint": "b.pt", "step": 3000, "identity": 50.0}], "threads": 1,
         "finished_utc": "2026-12-13 09:00:00",
         "sizes": {"decoupling_n": 100, "decoupling_m": 10, "seed": 0, "gt_identities": 40, "gt_expressions": 25,
                   "diversity_pairs": 2000}}
    md = render(d, command="python -m mien_training.gan.checkpoint_probe --checkpoint a.pt")
    lines = [ln for ln in md.splitlines() if ln.startswith("| `")]
    assert len(lines) == 2
    assert lines[0] == ("| `training/runs/gan/x/checkpoint_step900.pt` (900) | 31.7 | 30.1 | 4.7 / 25.7 | 44.2 / 84.5 "
                        "| 0.84 / 0.51 | 10.67 / 5.15 / 9.37 |")
    assert lines[1].startswith("| `b.pt` (3000) | 50.0 |")
    assert "--checkpoint a.pt" in md


def test_render_marks_a_bundle_row_and_main_needs_a_model():
    import pytest

    from mien_training.gan.checkpoint_probe import main

    row = {"checkpoint": "assets/models/ict-gan", "step": None, "identity": 88.04, "expression": 46.6,
           "chance": {"identity": 0.1, "expression": 31.9},
           "ground_truth": {"expression_ratio": 0.88, "identity_ratio": 0.34},
           "diversity": {"global": 12.73, "identity": 2.52, "expression": 12.53}}
    d = {"rows": [row], "threads": 1, "finished_utc": "2026-12-19 09:00:00",
         "sizes": {"decoupling_n": 100, "decoupling_m": 10, "seed": 0, "gt_identities": 40, "gt_expressions": 25,
                   "diversity_pairs": 2000}}
    md = render(d, command="python -m mien_training.gan.checkpoint_probe --gan-bundle assets/models/ict-gan")
    assert "| `assets/models/ict-gan` (bundle) | 88.0 | 46.6 | 0.1 / 31.9 | nan / nan |" in md
    with pytest.raises(SystemExit) as e:
        main([])
    assert e.value.code == 2
