#!/usr/bin/env python3
"""What a device-tool call would send, measured before the call (standard library only).

The device tool (see README, "Training the GAN on a device machine") copies the checkout's working tree to the
device machine: the tracked files present on disk, the untracked files git does not ignore, a ``shared/`` folder
of the checkout where there is one, and the ignored paths named in ``carry``. All of it together must be at most
64 MiB, else the call is refused. The shipped bundles alone (``assets/models``, about 82 MB) are over that, so a
device call first moves them out of the working tree. This script says, before any device time is spent, whether
a call would go through and which folders weigh what, and can stage the same file set into a folder here, so
that the device script can be dry-run on exactly what would travel (nothing else of the checkout beside it).

    scripts/device_travel.py size  [--carry .device] [--limit-mib 64]         exit 1 when over the limit
    scripts/device_travel.py stage --out /tmp/devtree [--carry .device]         copy the travelling files there

Sizes are file sizes in bytes (a symbolic link counts as the link itself: the tool sends links as links). A
path is counted once even when it is both tracked and under a carried folder.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

LIMIT_MIB = 64
MIB = 1024 * 1024


class TravelError(Exception):
    """The checkout or a carried path cannot be measured (not a git checkout, a carried path outside it...)."""


@dataclass(frozen=True)
class TravelOptions:
    """What the call would name besides the working tree."""

    carry: tuple[str, ...] = ()
    limit_mib: float = LIMIT_MIB


@dataclass
class TravelSet:
    """The files a call would send: repository-relative paths and their sizes in bytes."""

    root: Path
    sizes: dict[str, int] = field(default_factory=dict)
    missing_carry: list[str] = field(default_factory=list)

    @property
    def total_bytes(self) -> int:
        return sum(self.sizes.values())

    def by_folder(self, depth: int = 2) -> list[tuple[str, int]]:
        """Bytes per leading folder (``depth`` path components), heaviest first."""
        folders: dict[str, int] = {}
        for path, size in self.sizes.items():
            parts = path.split("/")
            key = "/".join(parts[:depth]) if len(parts) > depth else path
            folders[key] = folders.get(key, 0) + size
        return sorted(folders.items(), key=lambda item: (-item[1], item[0]))


def _git_paths(root: Path, *args: str) -> list[str]:
    try:
        out = subprocess.run(["git", "-C", str(root), *args, "-z"], check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as err:
        raise TravelError(f"{root}: git {' '.join(args)} failed ({err})") from err
    return [p for p in out.decode("utf-8", "surrogateescape").split("\0") if p]


def _size_of(path: Path) -> int:
    return path.lstat().st_size


def _walk(root: Path, rel: str) -> list[str]:
    """Every file or link under ``rel`` (a file or a folder), repository-relative; links are not followed."""
    start = root / rel
    if start.is_symlink() or start.is_file():
        return [rel]
    found = []
    for dirpath, dirnames, filenames in os.walk(start, followlinks=False):
        base = Path(dirpath).relative_to(root)
        for name in filenames:
            found.append((base / name).as_posix())
        for name in list(dirnames):
            if (Path(dirpath) / name).is_symlink():
                found.append((base / name).as_posix())
    return found


def travel_set(root: Path, *, options: TravelOptions = TravelOptions()) -> TravelSet:
    """The files a device call from the checkout ``root`` would send, with ``options.carry`` carried."""
    root = Path(root).resolve()
    listed = _git_paths(root, "ls-files", "--cached", "--others", "--exclude-standard")
    result = TravelSet(root=root)
    for rel in listed:
        path = root / rel
        if path.is_symlink() or path.is_file():  # a tracked file deleted from the working tree does not travel
            result.sizes[rel] = _size_of(path)
    extra = list(options.carry)
    if (root / "shared").is_dir():
        extra.append("shared")
    for carried in extra:
        rel = Path(carried)
        if rel.is_absolute() or ".." in rel.parts:
            raise TravelError(f"carry path {carried!r} must be relative to the repository root and inside it")
        if not (root / rel).exists() and not (root / rel).is_symlink():
            result.missing_carry.append(carried)
            continue
        for found in _walk(root, rel.as_posix()):
            result.sizes[found] = _size_of(root / found)
    return result


def stage(travel: TravelSet, out: Path) -> int:
    """Copy the travelling files into ``out`` (which must not exist yet), keeping links as links; returns the count."""
    out = Path(out)
    if out.exists():
        raise TravelError(f"{out} exists; stage into a new folder")
    for rel in sorted(travel.sizes):
        src = travel.root / rel
        dst = out / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        else:
            shutil.copy2(src, dst)
    return len(travel.sizes)


def _report(travel: TravelSet, limit_mib: float) -> str:
    lines = [f"{travel.total_bytes / MIB:.1f} MiB in {len(travel.sizes)} files (limit {limit_mib:g} MiB)"]
    for folder, size in travel.by_folder()[:12]:
        lines.append(f"  {size / MIB:8.2f} MiB  {folder}")
    for carried in travel.missing_carry:
        lines.append(f"  carry path {carried!r} is not in the checkout (the tool removes it there)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("command", choices=["size", "stage"])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent,
                        help="the checkout (default: this script's repository)")
    parser.add_argument("--carry", action="append", default=[], help="an ignored path the call carries (repeatable)")
    parser.add_argument("--limit-mib", type=float, default=LIMIT_MIB)
    parser.add_argument("--out", type=Path, help="stage: the new folder to copy the travelling files into")
    args = parser.parse_args(argv)
    try:
        travel = travel_set(args.root, options=TravelOptions(carry=tuple(args.carry), limit_mib=args.limit_mib))
        print(_report(travel, args.limit_mib))
        over = travel.total_bytes > args.limit_mib * MIB
        if over:
            print(f"over the limit by {(travel.total_bytes - args.limit_mib * MIB) / MIB:.1f} MiB: "
                  "the call would be refused (move assets/models out first; see README)", file=sys.stderr)
        if args.command == "stage":
            if args.out is None:
                parser.error("stage needs --out")
            count = stage(travel, args.out)
            print(f"staged {count} files in {args.out}")
        return 1 if over else 0
    except TravelError as err:
        print(f"device_travel: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
