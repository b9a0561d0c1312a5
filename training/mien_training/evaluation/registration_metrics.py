"""Metrics of scan registration (issue 25 / thesis ch. 4): one implementation of each.

All lengths in mm; registrations and ground truth are (F, n, 3) or (n, 3) arrays in template order (the
bundle template's 9409 vertices), in the same frame (the scan's frame, converted to mm). The evaluation
region is the narrow face area, vertices ``0..NARROW_FACE-1`` (6706), as in ``template.evaluation_region``.

* ``per_vertex_error``: Euclidean distance registration - ground truth per vertex;
* ``point_to_mesh_distance``: exact distance of points to a triangle mesh (a KD-tree over triangle centroids
  picks candidates; a query is widened until the candidate set provably contains the nearest triangle);
* ``landmark_error``: per-vertex error at the 68 landmark vertices, or at the 11 stable ones
  (``STABLE_LANDMARKS``: eye corners 36, 39, 42, 45; nose root 27, tip 30, base 33, wings 31, 35; mouth
  corners 48, 54 -- indices into the 68 Multi-PIE landmarks);
* ``jitter``: mean over vertices and inner frames of |e(t+1) - 2 e(t) + e(t-1)|, e = registration - truth
  (the second difference of the error, so true motion does not count).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["NARROW_FACE", "STABLE_LANDMARKS", "per_vertex_error", "closest_point_on_triangles",
           "point_to_mesh_distance", "landmark_error", "jitter", "summarize"]

NARROW_FACE = 6706
STABLE_LANDMARKS = (36, 39, 42, 45, 27, 30, 33, 31, 35, 48, 54)


def per_vertex_error(registered: np.ndarray, truth: np.ndarray, *, region: int | None = NARROW_FACE) -> np.ndarray:
    """|registered - truth| per vertex (..., n') over the first ``region`` vertices (all if None)."""
    r = np.asarray(registered, np.float64)
    t = np.asarray(truth, np.float64)
    if r.shape != t.shape:
        raise ValueError(f"registration {r.shape} and truth {t.shape} differ")
    d = np.linalg.norm(r - t, axis=-1)
    return d if region is None else d[..., :region]


def closest_point_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest points (k, 3) on triangles (a, b, c) (each (k, 3)) to points p (k, 3) (Ericson, Real-Time
    Collision Detection 5.1.5, vectorised; degenerate triangles fall back to their edges)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(1), (ac * ap).sum(1)
    bp = p - b
    d3, d4 = (ab * bp).sum(1), (ac * bp).sum(1)
    cp = p - c
    d5, d6 = (ab * cp).sum(1), (ac * cp).sum(1)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
        out = a + ab * v[:, None] + ac * w[:, None]                       # interior
        # edges
        t_ab = d1 / (d1 - d3)
        e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t_ac = d2 / (d2 - d6)
        e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        e_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    out = np.where(e_bc[:, None], b + (c - b) * t_bc[:, None], out)
    out = np.where(e_ac[:, None], a + ac * t_ac[:, None], out)
    out = np.where(e_ab[:, None], a + ab * t_ab[:, None], out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, out)
    out = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, out)
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():                                                      # degenerate: nearest of the 3 vertices
        cand = np.stack([a[bad], b[bad], c[bad]], 1)
        k = np.argmin(((cand - p[bad, None]) ** 2).sum(-1), axis=1)
        out[bad] = cand[np.arange(len(k)), k]
    return out


def point_to_mesh_distance(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, *,
                           k: int = 8) -> np.ndarray:
    """Exact distance (n,) from each point to the nearest point of the mesh (inf for an empty mesh).

    Candidates: the ``k`` (then ``4k``) triangles with the nearest centroids. The nearest triangle T*
    (distance d*) has its centroid within d* + r_max (r_max: the largest centroid-to-corner distance), so a
    point is done once its farthest candidate centroid lies beyond its best distance + r_max; the few points
    left get every triangle whose centroid is within that radius. Exact up to floating point."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    if len(t) == 0 or len(p) == 0:
        return np.full(len(p), np.inf)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    cen = (a + b + c) / 3.0
    r_tri = np.sqrt(np.max(np.stack([((x - cen) ** 2).sum(1) for x in (a, b, c)]), axis=0))
    r_max = float(r_tri.max())
    tree = cKDTree(cen)
    out = np.full(len(p), np.inf)

    def evaluate(pts: np.ndarray, owner: np.ndarray, fi: np.ndarray) -> None:
        """out[owner] = min(out[owner], distance of p[owner] to triangle fi), skipping triangles that cannot
        beat the current value (centroid distance - radius >= it)."""
        keep = np.linalg.norm(cen[fi] - p[owner], axis=1) - r_tri[fi] < out[owner]
        owner, fi = owner[keep], fi[keep]
        for s in range(0, len(fi), 1_000_000):                            # bounded memory
            sl = slice(s, s + 1_000_000)
            q = p[owner[sl]]
            d = np.linalg.norm(closest_point_on_triangles(q, a[fi[sl]], b[fi[sl]], c[fi[sl]]) - q, axis=1)
            np.minimum.at(out, owner[sl], d)

    todo = np.arange(len(p))
    for kk in (k, 4 * k):
        kk = min(kk, len(t))
        dist_c, idx = tree.query(p[todo], k=kk)
        dist_c, idx = dist_c.reshape(len(todo), -1), idx.reshape(len(todo), -1)
        order = np.argsort(dist_c[:, 0], kind="stable")   # any order; keeps memory access local
        owner = np.repeat(todo[order], idx.shape[1])
        evaluate(p, owner, idx[order].ravel())
        # exact once every triangle not yet seen has its centroid farther than best + r_max
        todo = todo[dist_c[:, -1] <= out[todo] + r_max] if kk < len(t) else todo[:0]
        if todo.size == 0:
            break
    if todo.size:                                           # the last few: every centroid within best + r_max
        lists = tree.query_ball_point(p[todo], out[todo] + r_max + 1e-9)
        sizes = np.fromiter((len(x) for x in lists), np.int64, len(todo))
        fi = np.fromiter((i for x in lists for i in x), np.int64, int(sizes.sum()))
        evaluate(p, np.repeat(todo, sizes), fi)
    return out


def landmark_error(registered: np.ndarray, truth: np.ndarray, landmarks: np.ndarray, *,
                   subset=None) -> np.ndarray:
    """Per-landmark error (..., L): at ``landmarks`` (68 vertex indices), or at ``landmarks[subset]``
    (e.g. ``STABLE_LANDMARKS``)."""
    lm = np.asarray(landmarks, np.int64)
    if subset is not None:
        lm = lm[np.asarray(subset, np.int64)]
    return per_vertex_error(np.asarray(registered)[..., lm, :], np.asarray(truth)[..., lm, :], region=None)


def jitter(registered: np.ndarray, truth: np.ndarray, *, region: int | None = NARROW_FACE) -> float:
    """Mean over vertices and frames 1..F-2 of |e(t+1) - 2 e(t) + e(t-1)| (mm), e = registered - truth,
    for a sequence (F, n, 3); NaN for fewer than 3 frames."""
    r = np.asarray(registered, np.float64)
    t = np.asarray(truth, np.float64)
    if r.shape != t.shape or r.ndim != 3:
        raise ValueError(f"need two (F, n, 3) arrays, got {r.shape} and {t.shape}")
    if len(r) < 3:
        return float("nan")
    e = r - t
    if region is not None:
        e = e[:, :region]
    acc = e[2:] - 2 * e[1:-1] + e[:-2]
    return float(np.linalg.norm(acc, axis=-1).mean())


def summarize(values) -> dict:
    """{median, mean, p90, max, n} of a flat array (NaN-free part); NaNs when empty."""
    x = np.asarray(values, np.float64).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"median": float("nan"), "mean": float("nan"), "p90": float("nan"), "max": float("nan"), "n": 0}
    return {"median": float(np.median(x)), "mean": float(x.mean()), "p90": float(np.percentile(x, 90)),
            "max": float(x.max()), "n": int(x.size)}
