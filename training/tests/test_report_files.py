"""Report naming: shown paths, reproducing commands, the markdown + JSON pair."""

from pathlib import Path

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
