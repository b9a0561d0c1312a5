"""Random draws of a GAN run on any device from one CPU ``torch.Generator``.

A run draws every random number from one ``torch.Generator`` kept in its checkpoint (``gan/train.py``),
and that generator lives on the CPU, so a run trained on a GPU draws the same numbers in the same
order as on the CPU and resumes on either. These helpers draw on the generator's own device and move
the numbers to where they are used. On the CPU the draw is the same call as
``torch.randn(shape, generator=g, dtype=dtype)``, so the stream and the results there are unchanged.

Must not depend on anything of the app or the renderer (torch only).
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["rand_on", "randn_on"]


def _source_device(generator: torch.Generator | None, device: torch.device | str) -> torch.device:
    return generator.device if generator is not None else torch.device(device)


def randn_on(shape: tuple[int, ...] | torch.Size, *, generator: torch.Generator | None, dtype: torch.dtype,
             device: torch.device | str) -> Tensor:
    """N(0, 1) of ``shape`` drawn from ``generator`` (on its device; the default generator of ``device``
    when None), returned on ``device``."""
    src = _source_device(generator, device)
    return torch.randn(tuple(shape), generator=generator, dtype=dtype, device=src).to(device)


def rand_on(shape: tuple[int, ...] | torch.Size, *, generator: torch.Generator | None, dtype: torch.dtype,
            device: torch.device | str) -> Tensor:
    """U[0, 1) of ``shape`` drawn from ``generator`` (as :func:`randn_on`), returned on ``device``."""
    src = _source_device(generator, device)
    return torch.rand(tuple(shape), generator=generator, dtype=dtype, device=src).to(device)
