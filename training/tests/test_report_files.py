"""Report naming and the markdown of the GAN diagnostics, on hand-made numbers."""

from pathlib import Path

from mien_training.gan import critic_features, laplacian_report
from mien_training.report_files import TRAINING_ROOT, cli_command, shown_path, write_markdown_and_json


def test_paths_and_commands(tmp_path):
    assert shown_path(TRAINING_ROOT / "reports" / "x.md") == "training/reports/x.md"
    assert shown_path(tmp_path / "y.md") == str(tmp_path / "y.md")
    default = TRAINING_ROOT / "reports" / "r.md"
    runs = [Path("runs/gan/a"), Path("runs/gan/b")]
    assert cli_command("m.x", runs=runs, out=default, default_out=default) == "python -m m.x --run runs/gan/a --run runs/gan/b"
    assert cli_command("m.x", runs=runs[:1], out=tmp_path / "o.md", default_out=default).endswith(f"--out {tmp_path / 'o.md'}")
    assert cli_command("m.x", runs=[], out=tmp_path / "o.md", default_out=default) == f"python -m m.x --out {tmp_path / 'o.md'}"
    write_markdown_and_json(tmp_path / "sub" / "r.md", markdown="# r\n", data={"a": 1})
    assert (tmp_path / "sub" / "r.md").read_text() == "# r\n" and (tmp_path / "sub" / "r.json").is_file()


def test_diagnostic_reports_render_every_run():
    prof = {"vertex_average": 1.0, "area_weighted": 0.5, "top1_share_vertex": 0.9, "top1_share_area": 0.7, "disp_rms_mm": 11.0}
    om = {"off_span_rms_mm": 0.1, "off_span_energy_fraction": 0.0, "vertex_noise_rms_mm": 0.03, "faces": 4}
    run = {"step": 10, "laplacian_weighting": "area", "laplacian_unit_mm": 2.1, "lambda_4": 100.0, "real": prof,
           "generated": prof, "ratio_median": 2.0, "ratio_p90": 30.0, "vertices_over_3x": 0.4,
           "off_manifold_real": om, "off_manifold_generated": om}
    md = laplacian_report.render({"faces": 4, "seed": 0, "corpus": "c", "finished_utc": "t", "runs": {"runs/gan/a": run}},
                                 command="cmd")
    assert f"`{shown_path('runs/gan/a')}` (10; area, 2.1 mm) | generated" in md and "40.0% of the vertices" in md
    keys = ("identity_real_same", "identity_real_random", "identity_fake_same_code", "identity_fake_random",
            "identity_top1_real", "identity_top1_fake")
    r = {"run": "runs/gan/a", "step": 10, "pairs": 8, "seed": 0, "judge_identity_same_percent": 40.0,
         **{k: 0.5 for k in keys}}
    md = critic_features.render({"runs": [r], "tau": 0.4, "finished_utc": "t"}, command="cmd")
    assert f"| `{shown_path('runs/gan/a')}` (10) | 0.500 |" in md and "– | – | – | – |" in md
