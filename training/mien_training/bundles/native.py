"""A bundle's native multilinear tensors (``multilinear.bin``, docs/bundle-format.md) as numpy arrays.

``mean`` (3n,), ``basis`` (3n, r), ``core`` (r, I, J) or, with ``constant_terms``, (r, 1 + I, 1 + J);
little-endian row-major, float32 or (``dtype`` "float16") float16, returned as float64. Mirrors the
Rust reader (crates/mien-model/src/native_multilinear.rs).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["NativeTensors", "read_native"]

_DTYPES = {"float32": "<f4", "float16": "<f2"}


@dataclass(frozen=True)
class NativeTensors:
    mean: np.ndarray
    basis: np.ndarray
    core: np.ndarray
    constant_terms: bool


def read_native(bundle: Path) -> NativeTensors | None:
    """The native tensors of ``bundle``, or None when its manifest has no ``native`` section."""
    bundle = Path(bundle)
    man = json.loads((bundle / "manifest.json").read_text())
    nat = man.get("native")
    if not nat:
        return None
    raw = (bundle / nat["file"]).read_bytes()
    out = {}
    for name in ("mean", "basis", "core"):
        loc = nat["tensors"][name]
        if loc.get("dtype", "float32") not in _DTYPES:
            raise ValueError(f"{bundle}: native tensor {name} has dtype {loc['dtype']!r} (float32 or float16)")
        dt = np.dtype(_DTYPES[loc.get("dtype", "float32")])
        count = int(np.prod(loc["shape"]))
        end = loc["offset"] + count * dt.itemsize
        if end > len(raw):
            raise ValueError(f"{bundle}: native tensor {name} runs past the end of {nat['file']}")
        out[name] = np.frombuffer(raw, dtype=dt, count=count, offset=loc["offset"]).astype(np.float64).reshape(loc["shape"])
    return NativeTensors(mean=out["mean"], basis=out["basis"], core=out["core"],
                         constant_terms=bool(nat.get("constant_terms", False)))
