"""Checkpoints of a GAN run: save / resume the full training state, load the generator.

A run directory holds ``checkpoint.pt`` (the latest state, replaced atomically: written to a
temporary file, fsynced, then ``os.replace``d) and optionally ``checkpoint_step<k>.pt`` copies
kept at given steps (e.g. the ablations' step count). The file is a ``torch.save`` dict of
tensors / plain Python values only, so it loads with ``weights_only=True``:

* ``format``: ``"mien-gan-v1"``
* ``meta``: JSON-able dict -> :class:`GanMeta` (config, step, label names, ablation, corpus key)
* ``fixed_codes``: {factor: (n_labels, d) float32 tensor}: T^id, T^exp, T^vis (thesis §5.3.3)
* ``generator`` (incl. the reference mesh buffer), ``discriminator``: state dicts
* ``state`` (only for resume): optimiser state dicts, RNG states, counters.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .config import GanConfig, gan_config_from_dict, gan_config_to_dict
from .generator import Generator

__all__ = ["GanMeta", "CHECKPOINT_NAME", "CorpusMismatchError", "require_same_corpus", "checkpoint_path",
           "save_checkpoint", "load_checkpoint", "checkpoint_meta", "load_generator", "generator_from_payload",
           "run_history"]

CHECKPOINT_NAME = "checkpoint.pt"
FORMAT = "mien-gan-v1"


@dataclass(frozen=True, kw_only=True)
class GanMeta:
    """What a consumer of a trained generator needs besides its weights."""

    config: GanConfig
    step: int                                   # number of generator updates done
    label_names: dict[str, tuple[str, ...]]     # "identity": corpus identity ids as str; "expression": 7; "viseme": 15
    fixed_codes: dict[str, np.ndarray]          # T^id (n_id, 65), T^exp (7, 20), T^vis (15, 10), float32
    ablation: str
    corpus_cache_key: str                       # name of the corpus cache folder the run trained on


class CorpusMismatchError(ValueError):
    """A checkpoint is evaluated against (or resumed on) a corpus other than the one it was trained on:
    its label classes and the read-out's faces would not belong together."""


def require_same_corpus(meta: GanMeta, corpus_key: str, *, what: str) -> None:
    """Raise :class:`CorpusMismatchError` unless the run of ``meta`` trained on corpus ``corpus_key``
    (the cache folder name, e.g. ``corpus-6540368db0e23309``); ``what`` names the checkpoint."""
    if meta.corpus_cache_key != corpus_key:
        raise CorpusMismatchError(f"{what} (step {meta.step}) was trained on corpus {meta.corpus_cache_key}, "
                                  f"but the corpus here is {corpus_key}: rebuild that corpus or evaluate a run "
                                  "trained on this one")


def checkpoint_path(run_dir: Path | str) -> Path:
    """``run_dir/checkpoint.pt``; a path to a ``.pt`` file is returned unchanged."""
    p = Path(run_dir)
    return p if p.suffix == ".pt" else p / CHECKPOINT_NAME


HISTORY_NAME = "history.jsonl"


def run_dir_of(run: Path | str) -> Path:
    """The run directory of ``run``: a run directory, or one of its checkpoint files."""
    return checkpoint_path(run).parent


def sanity_path(run: Path | str) -> Path:
    """Where ``gan.sanity`` writes the checks of ``run`` (a run directory or a checkpoint file):
    ``sanity.json`` for the run's ``checkpoint.pt``, ``sanity_<stem>.json`` for a kept checkpoint."""
    ck = checkpoint_path(run)
    return ck.parent / ("sanity.json" if ck.name == CHECKPOINT_NAME else f"sanity_{ck.stem}.json")


def history_path(run: Path | str) -> Path:
    """The run's training history (``gan.train.append_history``): ``<run dir>/history.jsonl``."""
    return run_dir_of(run) / HISTORY_NAME


def run_history(run: Path, *, step: int | None) -> list[dict]:
    """The records of the run's ``history.jsonl`` (``gan.train.append_history``) up to ``step`` (a start at or
    after that step did not train it); ``run``: a run directory or one of its checkpoint files.
    Unreadable lines are skipped."""
    hf = history_path(run)
    out = []
    if hf.is_file():
        for line in hf.read_text().splitlines():
            try:
                r = json.loads(line)
                at = int(r["step"])
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                continue
            if step is None or at < int(step) or (r.get("kind") == "origin" and at <= int(step)):
                out.append(r)
    return out


def _meta_to_payload(meta: GanMeta) -> tuple[dict, dict]:
    m = {
        "config": gan_config_to_dict(meta.config),
        "step": int(meta.step),
        "label_names": {k: list(v) for k, v in meta.label_names.items()},
        "ablation": meta.ablation,
        "corpus_cache_key": meta.corpus_cache_key,
    }
    codes = {k: torch.as_tensor(np.asarray(v, np.float32)) for k, v in meta.fixed_codes.items()}
    return m, codes


def _meta_from_payload(payload: dict) -> GanMeta:
    m = payload["meta"]
    return GanMeta(
        config=gan_config_from_dict(m["config"]),
        step=int(m["step"]),
        label_names={k: tuple(v) for k, v in m["label_names"].items()},
        fixed_codes={k: v.numpy().astype(np.float32) for k, v in payload["fixed_codes"].items()},
        ablation=m["ablation"],
        corpus_cache_key=m["corpus_cache_key"],
    )


def save_checkpoint(path: Path | str, *, meta: GanMeta, generator: torch.nn.Module,
                    discriminator: torch.nn.Module | None = None, state: dict | None = None,
                    extra: dict | None = None) -> Path:
    """Write a checkpoint atomically to ``path`` (a run dir or a ``.pt`` file); ``extra``: more top-level
    entries (plain values), e.g. ``averaged_from`` of ``gan.weight_average``."""
    path = checkpoint_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    m, codes = _meta_to_payload(meta)
    payload = {"format": FORMAT, "meta": m, "fixed_codes": codes,
               "generator": {k: v.detach().cpu() for k, v in generator.state_dict().items()}}
    if discriminator is not None:
        payload["discriminator"] = {k: v.detach().cpu() for k, v in discriminator.state_dict().items()}
    if state is not None:
        payload["state"] = state
    for k, v in (extra or {}).items():
        if k in payload:
            raise ValueError(f"extra entry {k!r} would replace the checkpoint's own")
        payload[k] = v
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        torch.save(payload, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def load_checkpoint(path: Path | str, *, map_location="cpu") -> tuple[dict, GanMeta]:
    """(raw payload, meta) of a checkpoint file or run directory."""
    payload = torch.load(checkpoint_path(path), map_location=map_location, weights_only=True)
    if payload.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} checkpoint (format={payload.get('format')!r})")
    return payload, _meta_from_payload(payload)


def checkpoint_meta(path: Path | str) -> GanMeta:
    """The :class:`GanMeta` of a checkpoint file or run directory without reading its tensors: the file is
    memory-mapped, so only the pickled record and the fixed codes are read (for a caller that needs the
    config before the training state is loaded, e.g. ``gan.train --resume`` / ``--fork-from``)."""
    payload = torch.load(checkpoint_path(path), map_location="cpu", weights_only=True, mmap=True)
    if payload.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} checkpoint (format={payload.get('format')!r})")
    return _meta_from_payload(payload)


def load_generator(run_dir: Path | str, *, map_location="cpu") -> tuple[Generator, GanMeta]:
    """The trained generator of a run (eval mode, float32) and its :class:`GanMeta`.

    ``run_dir`` is a run directory (its latest ``checkpoint.pt``) or a ``.pt`` file. A generator trained with
    its output subspace keeps it (``Generator.folded()`` gives the equivalent plain MLP).
    """
    payload, meta = load_checkpoint(run_dir, map_location=map_location)
    return generator_from_payload(payload, meta, map_location=map_location), meta


def generator_from_payload(payload: dict, meta: GanMeta, *, map_location="cpu") -> Generator:
    """The generator (eval mode, float32) of a checkpoint payload already read by :func:`load_checkpoint`
    (for a caller that also needs the payload's other entries, without reading the file twice)."""
    sd = payload["generator"]
    g = Generator(reference=sd["reference"].float().cpu().numpy(), config=meta.config.generator)
    if "output_basis" in sd:   # trained with its output subspace (GeneratorConfig.output_subspace_tolerance_mm)
        g.set_output_subspace(mean=sd["output_mean"].float().cpu().numpy(), basis=sd["output_basis"].float().cpu().numpy())
    g.load_state_dict(sd)
    g.to(map_location if not callable(map_location) else "cpu")
    g.eval()
    return g
