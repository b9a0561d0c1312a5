"""Geometry mapping layer (thesis §5.3.1, eq. 5.5): mesh vertices -> geometry image.

Given a UV map phi (n_v, 2) in [0, 1]^2 and an image size n, each pixel (i, j) samples the
surface at the UV point of its centre

    u_j = (j + 0.5) / n,   v_i = 1 - (i + 0.5) / n        (row 0 = top = v near 1)

(the convention of ``classifier/render.py``'s rasteriser with uv as (x, y), centre (0.5, 0.5),
extent 1). We precompute, once, for every pixel the triangle containing that point (index
``tri``) and its barycentric coordinates (b1, b2, b3) = (I^U, I^V, 1 - I^U - I^V) of eq. 5.5;
the image of a batch of meshes is then the gather + weighted sum

    I[b, :, i, j] = sum_k bary[i, j, k] * vertices[b, tri_vertex[i, j, k], :]

which is linear in the vertices, hence differentiable (gradients flow back to the mesh).

Coverage rule: a pixel centre is covered if some triangle contains it with all barycentrics
>= -1e-9 (UV-space tolerance); if several do (a centre on a shared edge or vertex) the one whose
smallest barycentric is largest wins (ties: lowest triangle index). Uncovered pixels (centres in
the holes: mouth, eyes) get mask 0, vertex index 0 with weight 0, i.e. value 0 in the image.

Shapes/units: vertices (B, n_v, 3) float (any unit, mm here) -> image (B, 3, n, n), same unit
and dtype; channels are (x, y, z).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

__all__ = ["locate_pixels", "GeometryMapping"]


def locate_pixels(uv: np.ndarray, triangles: np.ndarray, *, size: int, tol: float = 1e-9
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel centre of an ``size`` x ``size`` image: triangle index (-1 if none),
    barycentrics (size, size, 3) w.r.t. the triangle's corners, and the coverage mask."""
    uv = np.asarray(uv, np.float64)
    t = np.asarray(triangles, np.int64)
    n = size
    # continuous pixel coordinates: col = u n - 0.5, row = (1 - v) n - 0.5
    pc = np.stack([uv[:, 0] * n - 0.5, (1.0 - uv[:, 1]) * n - 0.5], axis=1)
    a, b, c = pc[t[:, 0]], pc[t[:, 1]], pc[t[:, 2]]
    lo = np.maximum(np.ceil(np.minimum(np.minimum(a, b), c) - 1e-9), 0).astype(np.int64)
    hi = np.minimum(np.floor(np.maximum(np.maximum(a, b), c) + 1e-9), n - 1).astype(np.int64)
    best_tri = np.full(n * n, -1, np.int64)
    best_score = np.full(n * n, -np.inf)
    best_bary = np.zeros((n * n, 3))
    den = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    ok = (np.abs(den) > 1e-18) & (hi[:, 0] >= lo[:, 0]) & (hi[:, 1] >= lo[:, 1])
    ext = np.maximum(hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1)
    for k in np.unique(ext[ok]):
        sel = np.nonzero(ok & (ext == k))[0]
        oj, oi = np.meshgrid(np.arange(k), np.arange(k), indexing="xy")
        jj = lo[sel, 0][:, None] + oj.ravel()[None, :]
        ii = lo[sel, 1][:, None] + oi.ravel()[None, :]
        inb = (jj <= hi[sel, 0][:, None]) & (ii <= hi[sel, 1][:, None])
        A, B, C, D = a[sel], b[sel], c[sel], den[sel][:, None]
        w1 = ((jj - A[:, 0:1]) * (C[:, 1:2] - A[:, 1:2]) - (C[:, 0:1] - A[:, 0:1]) * (ii - A[:, 1:2])) / D
        w2 = ((B[:, 0:1] - A[:, 0:1]) * (ii - A[:, 1:2]) - (jj - A[:, 0:1]) * (B[:, 1:2] - A[:, 1:2])) / D
        w0 = 1.0 - w1 - w2
        score = np.minimum(np.minimum(w0, w1), w2)
        cov = inb & (score >= -tol)
        r, q = np.nonzero(cov)
        pix = ii[r, q] * n + jj[r, q]
        tri = sel[r]
        sc = score[r, q]
        bary = np.stack([w0[r, q], w1[r, q], w2[r, q]], axis=1)
        # best per pixel: sort by (pixel, -score, tri) and keep the first of each pixel
        order = np.lexsort((tri, -sc, pix))
        pix, tri, sc, bary = pix[order], tri[order], sc[order], bary[order]
        first = np.ones(len(pix), bool)
        first[1:] = pix[1:] != pix[:-1]
        pix, tri, sc, bary = pix[first], tri[first], sc[first], bary[first]
        better = (sc > best_score[pix]) | ((sc == best_score[pix]) & (tri < best_tri[pix]))
        pix, tri, sc, bary = pix[better], tri[better], sc[better], bary[better]
        best_tri[pix], best_score[pix], best_bary[pix] = tri, sc, bary
    mask = best_tri >= 0
    best_bary[~mask] = 0.0
    return best_tri.reshape(n, n), best_bary.reshape(n, n, 3), mask.reshape(n, n)


class GeometryMapping(nn.Module):
    """vertices (B, n_v, 3) -> geometry image (B, 3, size, size) by eq. 5.5 (see the module docs).

    Buffers: ``vertex_index`` (size*size, 3) int64, ``weight`` (size*size, 3) float32 (barycentrics,
    0 on uncovered pixels) and ``mask`` (size, size) float32.
    """

    def __init__(self, *, uv: np.ndarray, triangles: np.ndarray, size: int = 64) -> None:
        super().__init__()
        tri, bary, mask = locate_pixels(uv, triangles, size=size)
        t = np.asarray(triangles, np.int64)
        vidx = np.where(mask.reshape(-1, 1), t[np.maximum(tri.reshape(-1), 0)], 0)
        self.size = int(size)
        self.register_buffer("vertex_index", torch.as_tensor(vidx, dtype=torch.int64))
        self.register_buffer("weight", torch.as_tensor(bary.reshape(-1, 3), dtype=torch.float32))
        self.register_buffer("mask", torch.as_tensor(mask, dtype=torch.float32))
        self.triangle_index = tri   # numpy (size, size), -1 where uncovered (for inspection)

    @property
    def coverage(self) -> float:
        return float(self.mask.mean())

    def forward(self, vertices: Tensor) -> Tensor:
        b = vertices.shape[0]
        g = vertices[:, self.vertex_index.reshape(-1), :]                    # (B, P*3, 3)
        g = g.reshape(b, -1, 3, 3)                                           # (B, P, corner, xyz)
        img = (g * self.weight.to(vertices.dtype)[None, :, :, None]).sum(2)  # (B, P, 3)
        return img.transpose(1, 2).reshape(b, 3, self.size, self.size)
