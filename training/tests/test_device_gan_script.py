"""scripts/device_gan_recipe.sh, run with a stand-in Python that records the recipe call: the arguments it
passes (as the README's device command gives them: no RECIPE, default BUDGET), and its exit status when the
recipe stops at its time budget. The corpus build and the recipe are not run here (test_gan_recipe.py runs the
recipe); this checks the shell script around them, which only a device call would otherwise exercise."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "device_gan_recipe.sh"

STUB = """#!/usr/bin/env bash
# a stand-in for python3: records the recipe call, fakes the corpus build, runs anything else for real
for a in "$@"; do
  if [ "$a" = mien_training.gan.recipe ]; then printf '%s\\n' "$@" > "$STUB_LOG"; exit "${STUB_RC:-0}"; fi
  if [ "$a" = mien_training.corpus.build ]; then echo '{"cache_path": "corpus-stub"}'; exit 0; fi
done
exec "$REAL_PYTHON" "$@"
"""


def _run(tmp_path: Path, **env: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    stub = tmp_path / "python"
    stub.write_text(STUB)
    stub.chmod(0o755)
    ict = tmp_path / "ict"
    ict.mkdir(exist_ok=True)
    (ict / "ict_facekit_shapes.npz").write_bytes(b"")
    log = tmp_path / "recipe_args.txt"
    if log.exists():
        log.unlink()
    base = {k: v for k, v in os.environ.items() if k not in ("RECIPE", "BUDGET", "SEED", "THREADS", "DEVICE")}
    full = {**base, "OUT": str(tmp_path / "out"), "PYTHON": str(stub), "REAL_PYTHON": sys.executable,
            "MIEN_ICT_PATH": str(ict), "STUB_LOG": str(log), **env}
    proc = subprocess.run(["bash", str(SCRIPT)], env=full, capture_output=True, text=True, timeout=300)
    return proc, (log.read_text().splitlines() if log.exists() else [])


@pytest.fixture(autouse=True)
def _needs_bash():
    if shutil.which("bash") is None:
        pytest.skip("bash is not installed")


def test_the_readme_device_command_reaches_the_recipe_with_its_budget(tmp_path):
    proc, args = _run(tmp_path, SEED="1", DEVICE="cpu")
    assert proc.returncode == 0, proc.stderr
    assert args[:3] == ["-m", "mien_training.gan.recipe", "train"]
    opts = dict(zip(args[3::2], args[4::2]))
    assert opts["--root"] == "runs/gan/recipe_seed1" and opts["--seed"] == "1" and opts["--device"] == "cpu"
    assert opts["--threads"] == "8" and opts["--pack-dir"] == str(tmp_path / "out")
    assert 500 <= int(opts["--time-budget-s"]) <= 540          # BUDGET 540 s from the script's start
    assert "[device] done" in proc.stdout


def test_budget_0_means_none_and_recipe_arguments_pass_through(tmp_path):
    proc, args = _run(tmp_path, BUDGET="0", DEVICE="cpu", RECIPE="--steps 6 --keep-steps 5,6")
    assert proc.returncode == 0, proc.stderr
    assert "--time-budget-s" not in args and args[-4:] == ["--steps", "6", "--keep-steps", "5,6"]


def test_a_recipe_stopped_by_its_budget_makes_the_script_exit_3_and_say_call_again(tmp_path):
    proc, args = _run(tmp_path, DEVICE="cpu", STUB_RC="3")
    assert proc.returncode == 3 and args
    assert "call again to continue" in proc.stdout and "[device] done" not in proc.stdout
    proc, _ = _run(tmp_path, DEVICE="cpu", STUB_RC="1")
    assert proc.returncode == 1 and "[device] done" not in proc.stdout


def test_without_the_ict_model_the_script_stops_before_any_work(tmp_path):
    proc, args = _run(tmp_path, DEVICE="cpu", MIEN_ICT_PATH=str(tmp_path / "nowhere"))
    assert proc.returncode == 2 and not args and "no ICT Face Model" in proc.stderr
