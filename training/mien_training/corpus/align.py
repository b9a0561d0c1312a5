"""Rigid alignment: Kabsch and generalized Procrustes analysis (GPA), batched NumPy.

GPA here is rotation + translation only (no scale, so sizes stay in mm). The gauge (the
common frame) is fixed by rigidly aligning the GPA mean to a ``reference`` point set after
every iteration: the corpus passes the generic neutral's rigid vertices expressed in the
model frame, so the aligned samples land in the model frame (mm, +y up, +z out of the face,
origin at the template centroid). Deterministic (no randomness, fixed iteration order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GpaResult", "kabsch", "apply_rigid", "generalized_procrustes"]


@dataclass(frozen=True, kw_only=True)
class GpaResult:
    rotations: np.ndarray      # (N, 3, 3): aligned = x @ R.T + t
    translations: np.ndarray   # (N, 3)
    mean: np.ndarray           # (k, 3) the GPA mean (in the reference frame)
    iterations: int
    rms_to_mean: np.ndarray    # (N,) RMS distance (mm) of each aligned sample to the mean


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best rotation R and translation t with ``source @ R.T + t ~ target``.

    source (..., k, 3), target (k, 3) or (..., k, 3). Returns R (..., 3, 3), t (..., 3)."""
    s = np.asarray(source, np.float64)
    t = np.asarray(target, np.float64)
    cs = s.mean(axis=-2, keepdims=True)
    ct = t.mean(axis=-2, keepdims=True)
    h = np.swapaxes(s - cs, -1, -2) @ (t - ct)           # (..., 3, 3)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    d = np.where(d == 0, 1.0, d)
    dm = np.zeros(h.shape)
    dm[..., 0, 0] = 1.0
    dm[..., 1, 1] = 1.0
    dm[..., 2, 2] = d
    r = np.swapaxes(vt, -1, -2) @ dm @ np.swapaxes(u, -1, -2)
    tr = ct[..., 0, :] - np.einsum("...ij,...j->...i", r, cs[..., 0, :])
    return r, tr


def apply_rigid(x: np.ndarray, rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """x (..., n, 3) @ R.T + t."""
    return x @ np.swapaxes(rotation, -1, -2) + translation[..., None, :]


def generalized_procrustes(points: np.ndarray, *, reference: np.ndarray | None = None, max_iter: int = 50,
                           tol_mm: float = 1e-6) -> GpaResult:
    """GPA of ``points`` (N, k, 3) (rigid, no scale). See module docstring."""
    x = np.asarray(points, np.float64)
    if reference is None:
        reference = x[0]
    ref = np.asarray(reference, np.float64)
    mean = ref.copy()
    it = 0
    for it in range(1, max_iter + 1):
        r, t = kabsch(x, mean)
        new_mean = apply_rigid(x, r, t).mean(axis=0)
        rg, tg = kabsch(new_mean, ref)
        new_mean = apply_rigid(new_mean, rg, tg)
        change = np.sqrt(((new_mean - mean) ** 2).sum(axis=1).mean())
        mean = new_mean
        if change < tol_mm:
            break
    r, t = kabsch(x, mean)
    aligned = apply_rigid(x, r, t)
    rms = np.sqrt(((aligned - mean) ** 2).sum(axis=2).mean(axis=1))
    return GpaResult(rotations=r, translations=t, mean=mean, iterations=it, rms_to_mean=rms)
