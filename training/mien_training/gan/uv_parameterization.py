"""Harmonic parameterisation of the template into the unit square (thesis §5.4.1, [Eck et al. 1995]).

Objective: a one-to-one map phi: V -> [0, 1]^2 of the template (a disk with holes: here the
ICT face area has one outer boundary loop and three holes, the mouth and the two eyes) such
that the outer boundary loop lies on the square's perimeter ("setting the outer boundary face
vertices to a unit square to ensure full usage of the image domain", §5.4.1).

Algorithm:

1. boundary loops from the edges used by one triangle; the outer loop is the longest one (3D
   arc length), oriented counter-clockwise in the (x, y) projection (the face seen from +z);
2. each hole is closed by a fan around a virtual vertex at the loop's centroid, so that the
   mesh is a topological disk (the holes' own vertices become ordinary interior unknowns);
3. the outer loop is mapped onto the perimeter of [0, 1]^2 by normalised arc length, CCW,
   starting at the bottom middle (u, v) = (0.5, 0) at the outer-loop vertex closest to the
   chin (lowest y among the vertices with |x| < 10 mm), so +u ~ +x and +v ~ +y;
4. the interior is the solution of the Dirichlet problem L u = 0 with the **cotangent**
   Laplacian (weights (cot a + cot b) / 2, the discrete harmonic map) via scipy sparse LU.
   Cotangent weights can be negative on obtuse triangles and then Tutte's embedding guarantee
   does not hold; ``harmonic_uv(..., weights="auto")`` therefore measures the flipped triangles
   and falls back to uniform (Tutte) weights, which are provably flip-free for a convex
   boundary, only if the cotangent map has any flip.

Units: input positions in mm (any unit works, the weights are scale-free); output (n_v, 2)
float64 in [0, 1]^2. Virtual hole vertices are dropped from the output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["boundary_loops", "cotangent_weights", "uniform_weights", "HarmonicUV", "harmonic_uv", "flipped_triangles",
           "signed_areas"]


def boundary_loops(triangles: np.ndarray) -> list[np.ndarray]:
    """Ordered vertex loops of the boundary edges (edges used by exactly one triangle).

    Each loop follows the triangles' orientation (a boundary edge (a, b) appears in its triangle
    as a -> b). Assumes a manifold boundary (every boundary vertex has exactly 2 boundary edges).
    """
    t = np.asarray(triangles, np.int64)
    directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    key = np.sort(directed, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    bnd = directed[cnt[inv.ravel()] == 1]
    nxt = {}
    for a, b in bnd:
        if int(a) in nxt:
            raise ValueError(f"non-manifold boundary at vertex {a}")
        nxt[int(a)] = int(b)
    loops, seen = [], set()
    for s in sorted(nxt):
        if s in seen:
            continue
        loop = [s]
        seen.add(s)
        x = nxt[s]
        while x != s:
            loop.append(x)
            seen.add(x)
            x = nxt[x]
        loops.append(np.asarray(loop, np.int64))
    return loops


def _loop_length(p: np.ndarray, loop: np.ndarray) -> float:
    q = p[loop]
    return float(np.linalg.norm(q - np.roll(q, -1, axis=0), axis=1).sum())


def cotangent_weights(positions: np.ndarray, triangles: np.ndarray) -> sp.csr_matrix:
    """Symmetric (n, n) matrix W with W_ij = (cot alpha_ij + cot beta_ij) / 2 for each edge."""
    p = np.asarray(positions, np.float64)
    t = np.asarray(triangles, np.int64)
    n = p.shape[0]
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = t[:, (k + 1) % 3], t[:, (k + 2) % 3], t[:, k]   # edge (i, j) opposite vertex o
        a, b = p[i] - p[o], p[j] - p[o]
        cot = (a * b).sum(1) / np.maximum(np.linalg.norm(np.cross(a, b), axis=1), 1e-12)
        rows += [i, j]
        cols += [j, i]
        vals += [0.5 * cot, 0.5 * cot]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def uniform_weights(n: int, triangles: np.ndarray) -> sp.csr_matrix:
    """Symmetric (n, n) adjacency matrix (1 per edge): Tutte's barycentric weights."""
    t = np.asarray(triangles, np.int64)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    e = np.unique(e, axis=0)
    w = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return (w + w.T).tocsr()


def signed_areas(uv: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed area of each triangle in the (u, v) plane (> 0: counter-clockwise)."""
    a = np.asarray(uv, np.float64)[np.asarray(triangles, np.int64)]
    return 0.5 * ((a[:, 1, 0] - a[:, 0, 0]) * (a[:, 2, 1] - a[:, 0, 1])
                  - (a[:, 2, 0] - a[:, 0, 0]) * (a[:, 1, 1] - a[:, 0, 1]))


def flipped_triangles(uv: np.ndarray, triangles: np.ndarray) -> int:
    """Number of triangles whose uv orientation is not counter-clockwise (area <= 0)."""
    return int((signed_areas(uv, triangles) <= 0).sum())


def _square_perimeter(s: np.ndarray) -> np.ndarray:
    """Arc-length parameter s in [0, 1) -> point on the unit square's perimeter, CCW from (0.5, 0)."""
    q = (4.0 * s + 0.5) % 4.0   # 0..4 starting at the bottom-left corner; 0.5 = bottom middle
    out = np.empty((len(s), 2))
    for k, (a, b) in enumerate([((0, 0), (1, 0)), ((1, 0), (1, 1)), ((1, 1), (0, 1)), ((0, 1), (0, 0))]):
        m = (q >= k) & (q < k + 1)
        f = (q[m] - k)[:, None]
        out[m] = (1 - f) * np.asarray(a, float) + f * np.asarray(b, float)
    return out


@dataclass(frozen=True, kw_only=True)
class HarmonicUV:
    """Result of :func:`harmonic_uv`."""

    uv: np.ndarray              # (n_v, 2) float64 in [0, 1]^2
    weights: str                # "cotangent" or "uniform" (the one used)
    outer_loop: np.ndarray      # vertex indices of the outer boundary, in perimeter order
    hole_loops: tuple[np.ndarray, ...]
    flipped: int                # flipped triangles of the chosen map
    flipped_cotangent: int      # flipped triangles of the cotangent map (before any fallback)


def harmonic_uv(positions: np.ndarray, triangles: np.ndarray, *, weights: str = "auto") -> HarmonicUV:
    """Harmonic map of a disk-with-holes mesh into [0, 1]^2 (see the module docstring).

    ``weights``: "cotangent", "uniform" or "auto" (cotangent unless it flips a triangle).
    """
    p = np.asarray(positions, np.float64)
    t = np.asarray(triangles, np.int64)
    n = p.shape[0]
    loops = boundary_loops(t)
    if not loops:
        raise ValueError("mesh has no boundary: cannot map it onto a square")
    lengths = [_loop_length(p, lp) for lp in loops]
    outer_i = int(np.argmax(lengths))
    outer = loops[outer_i]
    holes = tuple(lp for k, lp in enumerate(loops) if k != outer_i)
    # CCW in the (x, y) projection
    q = p[outer, :2]
    area = 0.5 * np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1])
    if area < 0:
        outer = outer[::-1].copy()
    # start at the chin
    px = p[outer]
    cand = np.nonzero(np.abs(px[:, 0]) < 10.0)[0]
    if cand.size == 0:
        cand = np.arange(len(outer))
    start = int(cand[np.argmin(px[cand, 1])])
    outer = np.roll(outer, -start)
    seg = np.linalg.norm(p[np.roll(outer, -1)] - p[outer], axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / seg.sum()
    # close the holes with fans around virtual vertices
    pts = [p]
    tris = [t]
    nv = n
    for lp in holes:
        pts.append(p[lp].mean(0, keepdims=True))
        # the fan must continue the orientation of the triangles around the hole: boundary
        # edge a->b is in a triangle, so the fan triangle is (b, a, c)
        tris.append(np.stack([np.roll(lp, -1), lp, np.full(len(lp), nv)], axis=1))
        nv += 1
    P = np.concatenate(pts)
    T = np.concatenate(tris)
    fixed = np.zeros(nv, bool)
    fixed[outer] = True
    ub = _square_perimeter(s)
    free = np.nonzero(~fixed)[0]

    def solve(w: sp.csr_matrix) -> np.ndarray:
        lap = sp.diags(np.asarray(w.sum(1)).ravel()) - w
        lap = lap.tocsr()
        a = lap[free][:, free].tocsc()
        rhs = -lap[free][:, outer] @ ub
        lu = spla.splu(a)
        uv = np.zeros((nv, 2))
        uv[outer] = ub
        uv[free] = lu.solve(rhs)
        return uv

    uv_c = solve(cotangent_weights(P, T))
    flip_c = flipped_triangles(uv_c[:n], t)
    if weights == "cotangent" or (weights == "auto" and flip_c == 0):
        uv, used = uv_c, "cotangent"
    elif weights in ("uniform", "auto"):
        uv, used = solve(uniform_weights(nv, T)), "uniform"
    else:
        raise ValueError(f"weights must be auto|cotangent|uniform, got {weights!r}")
    uv = np.clip(uv[:n], 0.0, 1.0)
    return HarmonicUV(uv=uv, weights=used, outer_loop=outer, hole_loops=holes,
                      flipped=flipped_triangles(uv, t), flipped_cotangent=flip_c)
