"""The landmark-fitted coarse face of a photo and its normal map (the "coarse face" baseline).

Objective: the face the model can explain from landmarks alone (as PRN is for thesis §6.3): fit
the ICT linear face model V(a, b) = N + Σ a_i I_i + Σ b_j E_j (face area, vertices 0-9408, mm; the
first ``identity_modes`` identity modes with a ridge toward 0, the 53 ARKit expression units in
[0, 1] with a ridge) and a scaled-orthographic camera to MediaPipe's 468 landmarks, through the
landmark→vertex mapping of ``landmarks.template_vertices``:

    min  Σ_ℓ || P(s, R, t) V_{v(ℓ)}(a, b) − x_ℓ ||² + λ_a |a|² + λ_b |b|²,   photo pixels,

with P(s, R, t) X = s · (R X)_{xy} flipped to y down + t. Alternation: the camera from the current
shape (an affine fit, its 2x3 part projected to a scaled rotation), then (a, b) by bounded linear
least squares; ``iterations`` rounds from the mean face.

The normal map: the fitted face's unit vertex normals R·n (camera frame: x right, y up, z toward
the viewer, as the model frame is +y up, +z out of the face), rasterised front-most in the photo
(``heightmap.rasterize`` in screen space), 0 where the face does not cover the pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import HeightmapSpec
from ..corpus.ict import FULL_FACE_VERTEX_COUNT, load_ict
from ..heightmap import rasterize
from ..config import CorpusConfig
from ..scans.clutter import vertex_normals
from .synthetic import mediapipe_vertices

__all__ = ["CoarseFaceConfig", "CoarseFace", "CoarseFaceFitter"]


@dataclass(frozen=True, kw_only=True)
class CoarseFaceConfig:
    identity_modes: int = 40
    identity_ridge: float = 2.0e3      # px² per unit² of identity code (codes are ~N(0, 1))
    expression_ridge: float = 5.0e2
    iterations: int = 8


@dataclass(frozen=True)
class CoarseFace:
    vertices: np.ndarray      # (9409, 3) mm, model frame
    scale: float              # px per mm
    rotation: np.ndarray      # (3, 3) model → camera
    translation: np.ndarray   # (2,) px
    identity: np.ndarray
    expression: np.ndarray
    rms_px: float             # landmark residual

    def project(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) model-frame mm → (n, 3): photo x, y (px, y down) and depth toward the viewer (px)."""
        q = points @ self.rotation.T * self.scale
        return np.stack([q[:, 0] + self.translation[0], -q[:, 1] + self.translation[1], q[:, 2]], axis=1)


def _box_least_squares(h: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, x0: np.ndarray, *,
                       sweeps: int = 60) -> np.ndarray:
    """min ½ xᵀHx − gᵀx over lo ≤ x ≤ hi (H symmetric positive definite): cyclic coordinate
    descent from ``x0`` (exact per coordinate, so the objective never increases)."""
    x = np.clip(x0.astype(np.float64), lo, hi)
    d = np.diag(h)
    for _ in range(sweeps):
        change = 0.0
        for i in range(len(x)):
            xi = np.clip(x[i] + (g[i] - h[i] @ x) / d[i], lo[i], hi[i])
            change = max(change, abs(xi - x[i]))
            x[i] = xi
        if change < 1e-6:
            break
    return x


def _scaled_rotation(a: np.ndarray) -> tuple[float, np.ndarray]:
    """The scaled rotation s·R[:2] nearest to a 2x3 affine part (rows: image x, image y up)."""
    u, sv, vt = np.linalg.svd(a, full_matrices=False)
    r2 = u @ vt
    r3 = np.cross(r2[0], r2[1])
    r = np.vstack([r2, r3])
    if np.linalg.det(r) < 0:
        r[2] = -r[2]
    return float(sv.mean()), r


class CoarseFaceFitter:
    def __init__(self, config: CoarseFaceConfig | None = None, corpus: CorpusConfig | None = None):
        self.config = config or CoarseFaceConfig()
        cc = corpus or CorpusConfig()
        ict = load_ict(path=cc.ict_path, cache_dir=cc.cache_dir)
        f = FULL_FACE_VERTEX_COUNT
        origin = ict.neutral[:f].mean(axis=0)
        self.neutral = ict.neutral[:f] - origin
        self.id_modes = np.asarray(ict.identity_modes[: self.config.identity_modes, :f], np.float64)
        self.exp_modes = np.asarray(ict.expression_modes[:, :f], np.float64)
        t = ict.mesh.triangles
        self.triangles = t[(t < f).all(axis=1)]
        self.landmark_vertices = mediapipe_vertices()

    def shape(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.neutral + np.tensordot(a, self.id_modes, 1) + np.tensordot(b, self.exp_modes, 1)

    def fit(self, landmarks_px: np.ndarray) -> CoarseFace:
        """Fit to (468, 2+) landmark positions in photo pixels (x right, y down)."""
        cfg = self.config
        x = np.asarray(landmarks_px, np.float64)[:, :2]
        lv = self.landmark_vertices
        na, nb = self.id_modes.shape[0], self.exp_modes.shape[0]
        a, b = np.zeros(na), np.zeros(nb)
        basis = np.concatenate([self.id_modes[:, lv], self.exp_modes[:, lv]], axis=0)   # (k, L, 3)
        for _ in range(cfg.iterations):
            X = self.shape(a, b)[lv]
            # camera: affine fit of [x, -y] = A X + t, then the nearest scaled rotation
            target = np.stack([x[:, 0], -x[:, 1]], axis=1)
            Xh = np.concatenate([X, np.ones((len(X), 1))], axis=1)
            sol, *_ = np.linalg.lstsq(Xh, target, rcond=None)
            s, r = _scaled_rotation(sol[:3].T)
            t = target.mean(axis=0) - s * (X @ r[:2].T).mean(axis=0)
            # shape: linear in (a, b) given the camera
            proj = s * np.einsum("ij,klj->kli", r[:2], basis)        # (k, L, 2)
            base = s * (self.neutral[lv] @ r[:2].T) + t
            A = proj.reshape(len(basis), -1).T                     # (2L, k)
            y = (target - base).reshape(-1)
            reg = np.concatenate([np.full(na, cfg.identity_ridge), np.full(nb, cfg.expression_ridge)])
            lo = np.concatenate([np.full(na, -3.0), np.zeros(nb)])
            hi = np.concatenate([np.full(na, 3.0), np.ones(nb)])
            z = _box_least_squares(A.T @ A + np.diag(reg), A.T @ y, lo, hi, np.concatenate([a, b]))
            a, b = z[:na], z[na:]
        V = self.shape(a, b)
        face = CoarseFace(vertices=V, scale=s, rotation=r, translation=np.array([t[0], -t[1]]), identity=a,
                          expression=b, rms_px=0.0)
        err = face.project(V[lv])[:, :2] - x
        return CoarseFace(vertices=V, scale=s, rotation=r, translation=face.translation, identity=a, expression=b,
                          rms_px=float(np.sqrt((err ** 2).sum(axis=1).mean())))

    def normal_map(self, face: CoarseFace, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) camera-frame normals of the fitted face and its (H, W) coverage."""
        h, w = shape
        p = face.project(face.vertices)
        n = vertex_normals(face.vertices, self.triangles) @ face.rotation.T
        side = float(max(h, w))
        screen = np.stack([p[:, 0], side - p[:, 1], p[:, 2]], axis=1)
        spec = HeightmapSpec(resolution=int(side), center_mm=(side / 2, side / 2), extent_mm=side)
        z, attrs = rasterize(screen, self.triangles, spec=spec, attributes=n)
        cov = np.isfinite(z)[:h, :w]
        if attrs is None:
            return np.zeros((h, w, 3), np.float32), cov
        nn = attrs[:h, :w]
        nn = nn / np.maximum(np.linalg.norm(nn, axis=-1, keepdims=True), 1e-9)
        return np.where(cov[..., None], nn, 0).astype(np.float32), cov
