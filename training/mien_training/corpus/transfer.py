"""Identity-dependent expressions by deformation transfer (Sumner & Popovic 2004).

The ICT expression deltas are identity-independent (a face is neutral(a) + sum_j b_j D_j),
which would leave a multilinear model nothing to decouple. Here every generic unit D_j is
transferred onto every identity:

1. Source deformation gradients (identity-independent, computed once): for each triangle
   of the generic neutral with edges e1, e2 and Sumner's fourth vertex e3 = n / sqrt(|n|),
   ``S_t = [e1' e2' e3'] [e1 e2 e3]^-1`` for the generic expression shape ('), (m, 3, 3).
2. Target (per identity): find displacements d of the identity's neutral p whose
   per-triangle gradients match the source ones, in the gradient-domain (Poisson) form of
   Botsch et al. 2006, which is equivalent to Sumner's least squares:
   ``min_d sum_t A_t || grad_t(d) - (S_t - I) ||_F^2``, i.e. ``(G^T M G) d = G^T M h``
   with G the per-triangle gradient operator of p (3m x n), M the triangle areas and
   ``h`` the rows of S_t - I. The system matrix (a cotangent Laplacian of the identity's
   neutral) depends only on the target identity: one sparse LU per identity, reused for all
   53 units (159 right-hand sides in one solve).
3. Boundary conditions: the head/neck vertices (9409-11247) that no unit moves by more than
   ``pin_motion_mm`` (the back and top of the skull, 929 vertices) are pinned to
   p + generic delta (Dirichlet), which fixes the translation and keeps the skull rigid.

The domain is the connected part 0-11247 (face + head and neck), 22 k triangles. Transfer onto
the generic neutral reproduces the generic expression exactly (the generic shape satisfies
the normal equations, since G_t^T n_t = 0); onto another identity the deltas follow the
identity's surface orientation and size. Solving for deltas (not positions) keeps this
exact in floating point.

The corpus uses the transferred units as a personalised blendshape rig: a sample with
unit weights b is ``neutral(a) + sum_j b_j D_j(a)`` (linear in b, like ICT itself).
``transfer_shapes`` transfers arbitrary generic shapes directly (used to measure how far
that linearisation is from transferring a combined expression as a whole).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .ict import FULL_FACE_VERTEX_COUNT, HEAD_NECK_END, IctModel
from .template import region_triangles

__all__ = ["TransferSetup", "make_transfer_setup", "deformation_gradients", "gradient_operator",
           "IdentitySolver", "identity_neutral", "transfer_rig", "transfer_shapes"]


@dataclass(frozen=True, kw_only=True)
class TransferSetup:
    triangles: np.ndarray         # (m, 3) int64, domain triangles
    domain_vertex_count: int      # D
    pinned: np.ndarray            # (p,) int64 pinned vertex indices (< D)
    free: np.ndarray              # (D - p,) int64
    generic_neutral: np.ndarray   # (D, 3) float64 mm
    generic_deltas: np.ndarray    # (E, D, 3) float64 mm, the ICT units
    source_gradients: np.ndarray  # (E, m, 3, 3) float64: S_t - I for each unit
    unit_motion: np.ndarray       # (D,) max over units of |generic delta| (mm)


def _frames(p: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """(..., m, 3, 3) matrices with columns e1, e2, n/sqrt(|n|) (Sumner's 4th vertex)."""
    a = p[..., tris[:, 0], :]
    e1 = p[..., tris[:, 1], :] - a
    e2 = p[..., tris[:, 2], :] - a
    n = np.cross(e1, e2)
    nn = np.linalg.norm(n, axis=-1, keepdims=True)
    e3 = n / np.sqrt(np.maximum(nn, 1e-300))
    return np.stack([e1, e2, e3], axis=-1)


def deformation_gradients(*, rest: np.ndarray, deformed: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Per-triangle deformation gradients S = V' V^-1 of rest (n, 3) -> deformed (..., n, 3)."""
    v = _frames(rest, triangles)
    vinv = np.linalg.inv(v)
    return _frames(deformed, triangles) @ vinv


def gradient_operator(positions: np.ndarray, triangles: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """Per-triangle gradient of piecewise-linear functions: G (3m x n) and areas (m,)."""
    p = np.asarray(positions, dtype=np.float64)
    t = triangles
    p0, p1, p2 = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    twice_area = np.linalg.norm(n, axis=1)
    if (twice_area < 1e-12).any():
        raise ValueError(f"{int((twice_area < 1e-12).sum())} degenerate triangles in the target mesh")
    nh = n / twice_area[:, None]
    grads = np.stack([np.cross(nh, p2 - p1), np.cross(nh, p0 - p2), np.cross(nh, p1 - p0)], axis=1)
    grads /= twice_area[:, None, None]              # (m, 3 vertices, 3 components)
    m = len(t)
    rows = (3 * np.arange(m)[:, None, None] + np.arange(3)[None, None, :]).repeat(3, axis=1)  # (m, 3, 3)
    cols = np.broadcast_to(t[:, :, None], (m, 3, 3))
    g = sp.csr_matrix((grads.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * m, len(p)))
    return g, 0.5 * twice_area


def make_transfer_setup(ict: IctModel, *, pin_motion_mm: float = 0.05,
                        domain_vertex_count: int = HEAD_NECK_END) -> TransferSetup:
    d = domain_vertex_count
    tris = region_triangles(ict.mesh.triangles, d)
    neutral = ict.neutral[:d]
    deltas = ict.expression_modes[:, :d].astype(np.float64)
    motion = np.linalg.norm(deltas, axis=2).max(axis=0)
    cand = np.arange(FULL_FACE_VERTEX_COUNT, d)
    pinned = cand[motion[cand] < pin_motion_mm]
    if pinned.size < 3:
        raise ValueError("fewer than 3 pinned vertices: raise pin_motion_mm")
    free = np.setdiff1d(np.arange(d), pinned)
    s = deformation_gradients(rest=neutral, deformed=neutral[None] + deltas, triangles=tris)
    s -= np.eye(3)
    return TransferSetup(triangles=tris, domain_vertex_count=d, pinned=pinned, free=free, generic_neutral=neutral,
                         generic_deltas=deltas, source_gradients=s, unit_motion=motion)


class IdentitySolver:
    """The Poisson system of one target neutral, factorised once (sparse LU)."""

    def __init__(self, setup: TransferSetup, target_neutral: np.ndarray):
        self.setup = setup
        g, area = gradient_operator(target_neutral, setup.triangles)
        self.g = g
        self.mg_t = (g.T @ sp.diags(np.repeat(area, 3))).tocsr()     # G^T M  (n x 3m)
        lap = (self.mg_t @ g).tocsc()
        f, p = setup.free, setup.pinned
        self.l_fp = lap[f][:, p].tocsr()
        self.lu = spla.splu(lap[f][:, f].tocsc(), permc_spec="MMD_AT_PLUS_A",
                            options={"SymmetricMode": True}, diag_pivot_thresh=0.0)

    def solve(self, gradients: np.ndarray, pinned_deltas: np.ndarray) -> np.ndarray:
        """Displacements (E, D, 3) with gradients ~ ``gradients`` (E, m, 3, 3) = S - I and
        the pinned vertices' displacements ``pinned_deltas`` (E, p, 3)."""
        e, m = gradients.shape[:2]
        # h[3t + k, (e, c)] = (S_t - I)[c, k]
        h = np.ascontiguousarray(gradients.transpose(1, 3, 0, 2)).reshape(3 * m, 3 * e)
        rhs = self.mg_t @ h                                           # (D, 3E)
        dp = np.ascontiguousarray(pinned_deltas.transpose(1, 0, 2)).reshape(len(self.setup.pinned), 3 * e)
        f = self.setup.free
        b = rhs[f] - self.l_fp @ dp
        x = self.lu.solve(np.asfortranarray(b))
        out = np.empty((self.setup.domain_vertex_count, 3 * e))
        out[f] = x
        out[self.setup.pinned] = dp
        return out.reshape(-1, e, 3).transpose(1, 0, 2)


def identity_neutral(ict: IctModel, code: np.ndarray, *, vertex_count: int | None = None) -> np.ndarray:
    """neutral + sum_k code_k identity_mode_k, (V, 3) float64 mm (first vertex_count vertices)."""
    v = ict.vertex_count if vertex_count is None else vertex_count
    modes = ict.identity_modes[:, :v].reshape(len(code), -1)
    return ict.neutral[:v] + (np.asarray(code, np.float64) @ modes).reshape(v, 3)


def transfer_rig(setup: TransferSetup, target_neutral: np.ndarray, *,
                 solver: IdentitySolver | None = None) -> np.ndarray:
    """All units transferred onto ``target_neutral`` (D, 3): deltas (E, D, 3) float64."""
    solver = solver or IdentitySolver(setup, target_neutral)
    return solver.solve(setup.source_gradients, setup.generic_deltas[:, setup.pinned])


def transfer_shapes(setup: TransferSetup, target_neutral: np.ndarray, generic_shapes: np.ndarray, *,
                    solver: IdentitySolver | None = None) -> np.ndarray:
    """Transfer arbitrary generic shapes (E, D, 3) (absolute, mm) onto the target; returns
    the transferred absolute shapes (E, D, 3)."""
    solver = solver or IdentitySolver(setup, target_neutral)
    gs = np.asarray(generic_shapes, np.float64)
    s = deformation_gradients(rest=setup.generic_neutral, deformed=gs, triangles=setup.triangles) - np.eye(3)
    pinned = gs[:, setup.pinned] - setup.generic_neutral[setup.pinned]
    return target_neutral[None] + solver.solve(s, pinned)
