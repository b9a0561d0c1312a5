"""Tiny synthetic meshes for the GAN tests (no corpus needed)."""

from __future__ import annotations

import numpy as np


def ring_mesh(*, rings: int = 6, sectors: int = 16, hole: bool = True, bump: float = 3.0
              ) -> tuple[np.ndarray, np.ndarray]:
    """A disk of radius 10 mm made of concentric rings (z = a Gaussian bump of ``bump`` mm).

    With ``hole`` the innermost ring bounds a hole (like the template's eyes/mouth), otherwise a
    centre vertex closes it. Triangles are counter-clockwise seen from +z; no triangle has all
    its corners on the outer boundary.
    """
    pos = []
    for r in range(1, rings + 1):
        rad = 10.0 * r / rings
        for s in range(sectors):
            a = 2 * np.pi * (s + 0.5 * (r % 2)) / sectors
            pos.append([rad * np.cos(a), rad * np.sin(a), 0.0])
    tris = []
    ring = lambda r, s: (r - 1) * sectors + (s % sectors)  # noqa: E731
    for r in range(1, rings):
        for s in range(sectors):
            if r % 2:   # ring r is rotated by half a sector
                tris += [[ring(r, s), ring(r + 1, s + 1), ring(r + 1, s)], [ring(r, s), ring(r, s + 1), ring(r + 1, s + 1)]]
            else:
                tris += [[ring(r, s), ring(r, s + 1), ring(r + 1, s)], [ring(r, s + 1), ring(r + 1, s + 1), ring(r + 1, s)]]
    if not hole:
        c = len(pos)
        pos.append([0.0, 0.0, 0.0])
        tris += [[c, ring(1, s), ring(1, s + 1)] for s in range(sectors)]
    pos = np.asarray(pos)
    pos[:, 2] = bump * np.exp(-(pos[:, 0] ** 2 + pos[:, 1] ** 2) / 30.0)
    t = np.asarray(tris, np.int64)
    # orient every triangle counter-clockwise in (x, y)
    a = pos[t]
    area = (a[:, 1, 0] - a[:, 0, 0]) * (a[:, 2, 1] - a[:, 0, 1]) - (a[:, 2, 0] - a[:, 0, 0]) * (a[:, 1, 1] - a[:, 0, 1])
    t[area < 0] = t[area < 0][:, ::-1]
    return pos, t
