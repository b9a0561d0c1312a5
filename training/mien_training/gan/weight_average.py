"""Average the generator weights of several checkpoints of one run (Polyak averaging of a GAN's generator).

    python -m mien_training.gan.weight_average --out runs/gan/R/average_5400_6600.pt \
        runs/gan/R/checkpoint_step5400.pt runs/gan/R/checkpoint_step5700.pt ...

Objective: G_avg = (1/k) sum_i theta_i, the element-wise mean of the k generators' parameters. Averaging the
late iterates of GAN training is known to damp the oscillation of the adversarial game (Yazıcı et al.,
"The Unusual Effectiveness of Averaging in GAN Training", ICLR 2019); whether it helps here is measured
by ``gan.evaluate`` like any other row.

Requirements, each checked (:class:`AverageError`): the checkpoints come from one run lineage (the same
fixed label codes T^f, label names, corpus and generator config) and carry the same buffers (the
reference mesh and, for a run trained with one, the output subspace's mean and basis), so that averaging
the weights is averaging maps of one and the same parameterisation. Only the generator's floating-point
parameters are averaged; buffers are copied.

Output: a checkpoint file (``gan.checkpoint`` format) with the generator only, no critic and no
training state, so it can be evaluated and exported but not resumed or forked; its meta is the last
checkpoint's (its ``step``), and ``averaged_from`` lists the sources (path, step).
"""

from __future__ import annotations

import argparse
import pickle
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from .checkpoint import checkpoint_path, generator_from_payload, load_checkpoint, save_checkpoint

__all__ = ["AverageError", "average_checkpoints", "AVERAGED_FROM"]

AVERAGED_FROM = "averaged_from"


class AverageError(ValueError):
    """The checkpoints cannot be averaged (different runs, parameterisations or shapes)."""


def average_checkpoints(paths: Sequence[Path | str], *, out: Path | str) -> Path:
    """Write the weight average of the generators of ``paths`` (>= 2 checkpoint files) to ``out``."""
    if len(paths) < 2:
        raise AverageError("averaging needs at least two checkpoints")
    if any(checkpoint_path(p).resolve() == Path(out).resolve() for p in paths):
        raise AverageError(f"--out {out} is one of the checkpoints averaged: it would be overwritten")
    loaded = [load_checkpoint(p) for p in paths]
    for p, (payload, _) in zip(paths, loaded):
        if AVERAGED_FROM in payload:
            raise AverageError(f"{p} is itself an average: average the original checkpoints instead")
    (first, m0) = loaded[0]
    g0 = first["generator"]
    params = {k for k, v in g0.items() if k not in _BUFFERS and torch.is_floating_point(v)}
    total = {k: g0[k].double().clone() for k in params}
    for p, (payload, meta) in zip(paths[1:], loaded[1:]):
        g = payload["generator"]
        if set(g) != set(g0):
            raise AverageError(f"{p}: its generator has other tensors than {paths[0]}'s")
        if meta.config.generator != m0.config.generator or meta.label_names != m0.label_names \
                or meta.corpus_cache_key != m0.corpus_cache_key:
            raise AverageError(f"{p}: another generator config, label set or corpus than {paths[0]}")
        if any(not np.array_equal(meta.fixed_codes[f], m0.fixed_codes[f]) for f in m0.fixed_codes):
            raise AverageError(f"{p}: other fixed label codes than {paths[0]}: not the same run")
        for k, v in g.items():
            if v.shape != g0[k].shape:
                raise AverageError(f"{p}: {k} has shape {tuple(v.shape)}, {paths[0]} {tuple(g0[k].shape)}")
            if k not in params and not torch.equal(v, g0[k]):
                raise AverageError(f"{p}: buffer {k} differs from {paths[0]}'s (another reference or subspace)")
        for k in params:
            total[k] += g[k].double()
    avg = {k: (total[k] / len(paths)).to(g0[k].dtype) if k in params else v for k, v in g0.items()}
    sources = [{"path": str(checkpoint_path(p)), "step": int(m.step)} for p, (_, m) in zip(paths, loaded)]
    gen = generator_from_payload(*loaded[-1])  # the last one's generator (subspace and all), with the mean weights
    gen.load_state_dict(avg)
    meta = loaded[-1][1]
    return save_checkpoint(out, meta=meta, generator=gen, extra={AVERAGED_FROM: sources})


# generator buffers, never averaged (they must be equal): gan.generator.Generator
_BUFFERS = ("reference", "output_mean", "output_basis")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--out", required=True, type=Path, help="the averaged checkpoint file (.pt)")
    a = ap.parse_args(argv)
    if a.out.suffix != ".pt":
        ap.error("--out must be a .pt file")
    try:
        out = average_checkpoints(a.checkpoints, out=a.out)
    except (ValueError, OSError, RuntimeError, pickle.UnpicklingError) as e:   # AverageError, unreadable files
        ap.error(str(e))
    print(f"[average] {len(a.checkpoints)} generators -> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
