"""Every ``python -m mien_training...`` command in the repository's Markdown runs as written:
its module exists, takes ``--help`` (or ``SUBCOMMAND --help``), and knows every ``--flag``
the command line gives it. Catches docs left behind by a moved module or a removed flag."""

from __future__ import annotations

import re
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DOCS = [REPO / "README.md", REPO / "ARCHITECTURE.md", REPO / "training" / "README.md", *sorted((REPO / "docs").glob("*.md"))]
_CMD = re.compile(r"-m\s+(mien_training(?:\.\w+)*)((?:\s+[^\s|;&#]+)*)")


def _code_lines(path: Path) -> list[str]:
    """Lines of the fenced code blocks, backslash continuations joined."""
    out, fenced, cur = [], False, ""
    for line in path.read_text().splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if not fenced:
            continue
        line = line.split(" # ")[0].rstrip() if " # " in line else line.rstrip()
        if line.endswith("\\"):
            cur += line[:-1] + " "
            continue
        out.append(cur + line)
        cur = ""
    return out


def _commands() -> list[tuple[str, str, str | None, list[str]]]:
    found = []
    for doc in DOCS:
        if not doc.is_file():
            continue
        for line in _code_lines(doc):
            for m in _CMD.finditer(line):
                module, rest = m.group(1), m.group(2).split()
                sub = rest[0] if rest and not rest[0].startswith("-") and module.endswith(".recipe") else None
                flags = sorted({t.split("=")[0] for t in rest if t.startswith("--")})
                found.append((doc.relative_to(REPO).as_posix(), module, sub, flags))
    return found


@lru_cache(maxsize=None)
def _help(module: str, sub: str | None) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", module, *([sub] if sub else []), "--help"]
    return subprocess.run(args, cwd=REPO / "training", capture_output=True, text=True, timeout=120)


COMMANDS = _commands()


def test_the_docs_hold_training_commands():
    modules = {m for _, m, _, _ in COMMANDS}
    assert {"mien_training.mae.train", "mien_training.gan.recipe", "mien_training.gan.evaluate"} <= modules, modules


@pytest.mark.parametrize("doc,module,sub,flags", COMMANDS, ids=[f"{d}:{m}" + (f" {s}" if s else "") for d, m, s, _ in COMMANDS])
def test_a_documented_command_parses(doc, module, sub, flags):
    r = _help(module, sub)
    assert r.returncode == 0, f"{doc}: `python -m {module}{' ' + sub if sub else ''} --help` failed:\n{r.stderr[-2000:]}"
    unknown = [f for f in flags if f not in r.stdout]
    assert not unknown, f"{doc}: `python -m {module}` does not take {unknown}"
