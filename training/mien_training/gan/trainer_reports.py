"""What the reports that read a whole training state (critic included) share; ours.

``load_trainer`` rebuilds a :class:`gan.train.Trainer` from a checkpoint (its config, the cached
corpus, both networks and the pair critic); ``checkpoint_arguments`` adds the CLI options those
reports have in common; ``measure_checkpoints`` loads each checkpoint in turn, applies a
measurement and collects one row per checkpoint with its shown path and step;
``write_checkpoint_report`` writes the markdown + JSON with the command that reproduces them. The exported bundle
has no critic, so these reports need a checkpoint.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Callable

import torch

from ..report_files import cli_command, shown_path, write_markdown_and_json

__all__ = ["load_trainer", "checkpoint_arguments", "measure_checkpoints", "write_checkpoint_report"]


def load_trainer(checkpoint: Path):
    """A ``Trainer`` with a checkpoint's config, corpus, networks and pair critic loaded; a checkpoint
    trained on another corpus than the cached one is a ``CorpusMismatchError``."""
    from .checkpoint import load_checkpoint, require_same_corpus
    from .train import Trainer, load_training_data

    meta = load_checkpoint(checkpoint)[1]
    data = load_training_data(config=meta.config)
    require_same_corpus(meta, data.corpus_cache_key, what=shown_path(checkpoint))
    tr = Trainer(config=meta.config, data=data, fit_output_subspace=False)
    tr.load(checkpoint)
    return tr


def checkpoint_arguments(ap: argparse.ArgumentParser, *, default_out: Path, required: bool = True) -> None:
    """``--checkpoint`` (repeatable; ``required`` unless the report has other inputs), ``--threads`` (1) and
    ``--out`` (``default_out``)."""
    ap.add_argument("--checkpoint", type=Path, action="append", required=required, default=None if required else [],
                    help="a GAN run directory or checkpoint .pt file (repeatable)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=default_out)


def measure_checkpoints(checkpoints: list[Path], *, threads: int,
                        measure: Callable[[Any], dict[str, Any]]) -> list[dict[str, Any]]:
    """``{"checkpoint", "step", **measure(trainer)}`` per checkpoint, with ``threads`` torch threads; prints one
    progress line each."""
    torch.set_num_threads(threads)
    rows = []
    for ck in checkpoints:
        t0 = time.time()
        tr = load_trainer(ck)
        row = {"checkpoint": shown_path(ck), "step": int(tr.step), **measure(tr)}
        rows.append(row)
        print(f"{shown_path(ck)} (step {tr.step}) measured in {time.time() - t0:.0f}s", flush=True)
    return rows


def write_checkpoint_report(*, module: str, args: argparse.Namespace, default_out: Path,
                            options: tuple[tuple[str, Any, Any], ...], fields: dict[str, Any],
                            render: Callable[[dict[str, Any]], str]) -> dict[str, Any]:
    """Write ``args.out`` (markdown by ``render``) and its JSON twin: the command that reproduces it
    (``module``, the checkpoints, every ``(flag, value, default)`` of ``options`` whose value is not
    its default), the finishing time, ``args.threads`` and ``fields``. Returns the result dict."""
    cmd = cli_command(module, runs=args.checkpoint, out=args.out, default_out=default_out, flag="--checkpoint")
    cmd += "".join(f" --{k} {v}" for k, v, d in options if v != d)
    result = {"command": cmd, "finished": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
              "threads": args.threads, **fields}
    write_markdown_and_json(args.out, markdown=render(result), data=result)
    print(f"wrote {args.out}")
    return result
