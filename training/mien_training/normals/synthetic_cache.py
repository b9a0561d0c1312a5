"""A resumable on-disk set of synthetic image/normal pairs (``normals.synthetic``).

Objective: render a fixed, reproducible set once (chunk ``k`` is rendered with the seed
``[seed, k]``, from ``identities_per_chunk`` train identities drawn with it) and let training read it as arrays. Chunks are written atomically, so an
interrupted build resumes with the missing chunks; the folder name carries a hash of the settings,
of the renderer's source and of the landmark mapping (the crop rule), so a changed renderer never
reuses stale pairs.

Arrays of a chunk (n pairs, resolution R): ``image`` (n, R, R, 3) uint8, ``normals`` (n, R, R, 3)
int8 (round(127·n), 0 off the mask), ``mask`` (n, R, R) bool, ``identity`` (n,) int32.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..report_files import TRAINING_ROOT
from .synthetic import SyntheticSettings

__all__ = ["SyntheticSetConfig", "build_synthetic_set", "load_synthetic_set", "PairArrays"]


@dataclass(frozen=True, kw_only=True)
class SyntheticSetConfig:
    pairs: int = 3000
    chunk: int = 100
    identities_per_chunk: int = 10         # rigs cost ~1 s each: a chunk reuses a few identities
    seed: int = 0
    settings: SyntheticSettings = field(default_factory=SyntheticSettings)
    root: Path = TRAINING_ROOT / "runs" / "normals" / "synthetic"

    def key(self) -> str:
        from .synthetic import mapping_path

        src = Path(__file__).with_name("synthetic.py").read_bytes() + mapping_path().read_bytes()
        blob = json.dumps({"chunk": self.chunk, "identities": self.identities_per_chunk, "seed": self.seed,
                           "settings": asdict(self.settings)},
                          sort_keys=True, default=str).encode()
        return hashlib.sha1(blob + src).hexdigest()[:12]

    @property
    def folder(self) -> Path:
        return Path(self.root) / self.key()

    @property
    def chunks(self) -> int:
        return -(-int(self.pairs) // int(self.chunk))


@dataclass(frozen=True)
class PairArrays:
    image: np.ndarray      # (n, R, R, 3) uint8
    normals: np.ndarray    # (n, R, R, 3) int8
    mask: np.ndarray       # (n, R, R) bool
    identity: np.ndarray   # (n,) int32

    def __len__(self) -> int:
        return len(self.image)


def _chunk_path(config: SyntheticSetConfig, k: int) -> Path:
    return config.folder / f"chunk_{k:04d}.npz"


def _render_chunk(config: SyntheticSetConfig, k: int) -> None:
    from .synthetic import SyntheticRenderer

    path = _chunk_path(config, k)
    if path.exists():
        return
    renderer = SyntheticRenderer(settings=config.settings)
    rng = np.random.default_rng([config.seed, k])
    renderer.train_ids = rng.choice(renderer.train_ids, size=min(config.identities_per_chunk, len(renderer.train_ids)),
                                    replace=False)
    n = min(config.chunk, config.pairs - k * config.chunk)
    out = {"image": [], "normals": [], "mask": [], "identity": []}
    while len(out["image"]) < n:
        try:
            p = renderer.render(rng)
        except ValueError:
            continue
        out["image"].append(np.round(p.image * 255).astype(np.uint8))
        out["normals"].append(np.round(p.normals * 127).astype(np.int8))
        out["mask"].append(p.mask)
        out["identity"].append(p.identity_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **{key: np.stack(v) for key, v in out.items()})
    os.replace(tmp, path)


def build_synthetic_set(config: SyntheticSetConfig, *, workers: int = 1, progress: bool = True) -> Path:
    """Render the missing chunks (``workers`` processes); returns the folder."""
    todo = [k for k in range(config.chunks) if not _chunk_path(config, k).exists()]
    if progress:
        print(f"synthetic pairs: {config.chunks - len(todo)}/{config.chunks} chunks present in {config.folder}")
    if workers > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as ex:
            for i, _ in enumerate(ex.map(_render_chunk, [config] * len(todo), todo)):
                if progress:
                    print(f"  chunk {i + 1}/{len(todo)} done", flush=True)
    else:
        for i, k in enumerate(todo):
            _render_chunk(config, k)
            if progress:
                print(f"  chunk {i + 1}/{len(todo)} done", flush=True)
    return config.folder


def load_synthetic_set(config: SyntheticSetConfig) -> PairArrays:
    """All chunks as arrays; raises FileNotFoundError naming the build command when incomplete."""
    parts = []
    for k in range(config.chunks):
        p = _chunk_path(config, k)
        if not p.exists():
            raise FileNotFoundError(f"{p} missing: run python -m mien_training.normals.train --build-only")
        with np.load(p) as z:
            parts.append({key: z[key] for key in ("image", "normals", "mask", "identity")})
    return PairArrays(*(np.concatenate([p[key] for p in parts]) for key in ("image", "normals", "mask", "identity")))
