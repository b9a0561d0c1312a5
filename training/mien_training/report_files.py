"""Where reports are written and how they name files: shared by the report-writing commands.

Owns only path naming, writing a report's markdown with its JSON next to it, and putting a
report's section into a model card between its markers; knows nothing of what a report measures.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["TRAINING_ROOT", "shown_path", "cli_command", "write_markdown_and_json", "update_card_section"]

TRAINING_ROOT = Path(__file__).resolve().parents[1]


def shown_path(path: Path | str) -> str:
    """``path`` as a report names it: relative to the repository root when inside it."""
    try:
        return str(Path(path).resolve().relative_to(TRAINING_ROOT.parent))
    except ValueError:
        return str(path)


def cli_command(module: str, *, runs: list[Path], out: Path, default_out: Path, flag: str = "--run") -> str:
    """The command line that reproduces a report over ``runs``, each given as ``flag`` (``--out``
    only when not the default)."""
    parts = [f"python -m {module}", *(f"{flag} {r}" for r in runs)]
    if Path(out) != Path(default_out):
        parts.append(f"--out {out}")
    return " ".join(parts)


def write_markdown_and_json(out: Path, *, markdown: str, data: dict) -> None:
    """``out`` (markdown) and ``out`` with suffix .json (``data``), creating the folder."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(data, indent=1, default=float))
    out.write_text(markdown)


def update_card_section(card: Path, section: str, *, begin: str, end: str) -> None:
    """Put ``section`` (which starts with the marker ``begin`` and ends with ``end``) into the model card:
    in place of an earlier one between the same markers, else before "## Limitations" (else at the end)."""
    text = card.read_text()
    if begin in text and end in text:
        a, b = text.index(begin), text.index(end) + len(end)
        text = text[:a] + section.rstrip("\n") + text[b:]
    elif "\n## Limitations" in text:
        a = text.index("\n## Limitations") + 1
        text = text[:a] + section + "\n" + text[a:]
    else:
        text = text.rstrip("\n") + "\n\n" + section
    card.write_text(text)
