"""The encoder's input pool: for each training sample, copy 0 is the clean heightmap
(``heightmap.render_heightmap``, docs/heightmap.md) and copies 1..K-1 are augmented like raw
scans (``augment.augmented_heightmap`` with the ``config.AugmentConfig()`` defaults: rotation,
scale, neck / shoulder / hair clutter, depth noise, holes; thesis §3.4.2). The regression
target of every copy is the un-augmented registered mesh. Heightmaps are stored as uint16
(value x 65535, i.e. ~0.003 mm steps for a 200 mm depth range), the pool is rendered once.
"""

from __future__ import annotations

import numpy as np

from ..augment import augmented_heightmap
from ..config import AugmentConfig, HeightmapSpec
from ..heightmap import render_heightmap

__all__ = ["build_pool"]


def build_pool(vertices: np.ndarray, triangles: np.ndarray, index: np.ndarray, *, copies: int, spec: HeightmapSpec,
               seed: int, log=None) -> np.ndarray:
    """(len(index), copies, R, R) uint16 heightmaps of ``vertices[index]`` (each (n, 3) mm);
    one ``np.random.default_rng(seed)`` drives the augmentations in sample, then copy order."""
    tris = np.asarray(triangles, np.int64)
    aug = AugmentConfig()
    rng = np.random.default_rng(seed)
    r = spec.resolution
    out = np.zeros((len(index), copies, r, r), np.uint16)
    for k, i in enumerate(index):
        v = np.asarray(vertices[i], np.float64)
        for j in range(copies):
            if j == 0:
                h = render_heightmap(v, tris, spec=spec)
            else:
                h, _ = augmented_heightmap(v, tris, spec=spec, rng=rng, config=aug)
            out[k, j] = np.round(np.clip(h, 0, 1) * 65535.0).astype(np.uint16)
        if log is not None and k % 1000 == 0:
            log(f"pool {k}/{len(index)}")
    return out
