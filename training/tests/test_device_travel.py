"""scripts/device_travel.py: the file set a device-tool call would send, and its size against the limit."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "device_travel.py"


def _module():
    spec = importlib.util.spec_from_file_location("device_travel", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["device_travel"] = module  # dataclasses look the module up while the class is built
    spec.loader.exec_module(module)
    return module


def _git(root: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True)


def _write(path: Path, size: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x" * size)


@pytest.fixture()
def checkout(tmp_path: Path) -> Path:
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    root = tmp_path / "repo"
    root.mkdir()
    _git(root, "init", "-q")
    (root / ".gitignore").write_text("/.device/\n/runs/\n")
    _write(root / "assets" / "models" / "big.onnx", 3000)
    _write(root / "src" / "a.py", 100)
    _write(root / "src" / "gone.py", 50)
    _git(root, "add", "-A")
    _git(root, "-c", "user.name=t", "-c", "user.email=t@t.invalid", "commit", "-q", "-m", "init")
    (root / "src" / "gone.py").unlink()  # tracked but deleted: does not travel
    _write(root / "notes.txt", 7)  # untracked, not ignored: travels
    _write(root / "runs" / "ckpt.pt", 10_000)  # ignored, not carried: stays
    _write(root / ".device" / "ict" / "shapes.npz", 400)  # ignored, carried below
    _write(root / "shared" / "data.bin", 20)  # the checkout's shared/ travels even untracked-and-ignored
    _git(root, "config", "core.excludesFile", "/dev/null")
    (root / ".gitignore").write_text("/.device/\n/runs/\n/shared/\n")
    return root


def test_the_travel_set_is_the_tracked_present_untracked_shared_and_carried_files(checkout: Path) -> None:
    dt = _module()
    travel = dt.travel_set(checkout, options=dt.TravelOptions(carry=(".device", "absent")))
    assert set(travel.sizes) == {".gitignore", "assets/models/big.onnx", "src/a.py", "notes.txt",
                                 ".device/ict/shapes.npz", "shared/data.bin"}
    assert travel.total_bytes == sum((checkout / p).stat().st_size for p in travel.sizes)
    assert travel.missing_carry == ["absent"]
    assert travel.by_folder()[0] == ("assets/models", 3000)
    # a path carried that is also tracked is counted once
    again = dt.travel_set(checkout, options=dt.TravelOptions(carry=(".device", "src")))
    assert again.total_bytes == dt.travel_set(checkout, options=dt.TravelOptions(carry=(".device",))).total_bytes


def test_size_exits_1_over_the_limit_and_0_once_the_bundles_are_moved_out(checkout: Path, capsys) -> None:
    dt = _module()
    limit = 3500 / dt.MIB  # the whole set is ~3.6 kB; without assets/models it is ~0.6 kB
    assert dt.main(["size", "--root", str(checkout), "--carry", ".device", "--limit-mib", str(limit)]) == 1
    assert "would be refused" in capsys.readouterr().err
    shutil.move(str(checkout / "assets" / "models"), str(checkout.parent / "held-models"))
    assert dt.main(["size", "--root", str(checkout), "--carry", ".device", "--limit-mib", str(limit)]) == 0


def test_stage_copies_exactly_the_travel_set_and_refuses_bad_paths(checkout: Path, tmp_path: Path) -> None:
    dt = _module()
    (checkout / "src" / "link.py").symlink_to("a.py")
    travel = dt.travel_set(checkout, options=dt.TravelOptions(carry=(".device",)))
    out = tmp_path / "staged"
    assert dt.stage(travel, out) == len(travel.sizes)
    staged = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() or p.is_symlink()}
    assert staged == set(travel.sizes)
    assert (out / "src" / "link.py").is_symlink() and (out / "src" / "a.py").read_bytes() == b"x" * 100
    with pytest.raises(dt.TravelError, match="exists"):
        dt.stage(travel, out)
    with pytest.raises(dt.TravelError, match="inside it"):
        dt.travel_set(checkout, options=dt.TravelOptions(carry=("../elsewhere",)))
    assert dt.main(["size", "--root", str(tmp_path / "not-a-repo")]) == 2
