"""Robust Lambertian photometric stereo: one subject's ground-truth normal map from its lit images.

Objective: per pixel p, the scaled normal b_p = rho_p n_p minimising sum_k w_kp (I_kp - l_k . b_p)^2 over the
K point-light images, where I_kp is the grey level in [0, 1] (minus the ambient image when given and
``subtract_ambient``), l_k the unit light direction (camera frame: x to the image's right, y up in the
image, z toward the viewer; ``yaleb.light_direction``) and w_kp a weight:

* 0 where the pixel is in shadow in image k (I_kp <= ``shadow``: attached and cast shadows break the model)
  or saturated (raw grey level >= ``saturation``: specular highlights, clipping);
* else, after a first unweighted solve, iteratively reweighted least squares with Cauchy weights
  1 / (1 + (r / (c sigma_p))^2) on the residual r, sigma_p the pixel's robust residual scale
  (1.4826 x median |r| over its usable lights, at least ``sigma_floor``): down-weights the remaining
  specularities, interreflections and soft shadow edges; in the same passes a measurement the current
  fit puts in or near attached shadow (n . l <= ``min_shading``) is dropped: it is lit only by
  interreflected light, which the linear model would explain with a wrong normal.

The lamps of Yale B do not give equally bright images (on the face, the estimated relative intensities
rise from about 0.9 near the camera to 1.1-1.3 at 60-95 deg azimuth and 1.4-2.5 behind the face plane:
grazing light on skin departs from the cosine law, and the gain absorbs that too), so with
``calibrate_gains`` each light's relative intensity g_k is estimated from the data, alternating with
the normals: g_k = median of I_kp / (l_k . b_p) over well-lit pixels, normalised to median 1, and the
solve uses g_k l_k. Only the scalar intensity is calibrated, never the direction (a free direction would
open the generalised bas-relief ambiguity of uncalibrated photometric stereo).

Outputs (``PhotometricStereoResult``), all (H, W) in image order (row 0 at the top):

* ``normals`` (H, W, 3) float32, unit, in the camera frame (so the y component is up in the image although
  rows grow downward; the vectors come from the lights' frame, no flip is needed);
* ``albedo`` rho (H, W) float32, in grey-level units (image intensity of a surface facing the light);
* ``residual`` (H, W) float32: mean |I - g l . b| over the pixel's usable lights (unshadowed, unsaturated,
  not in attached shadow of the fit), unweighted,
  in [0, 1] grey-level units (x 255 for grey levels) -- the re-rendering error;
* ``lights_used`` (H, W) int16: those usable lights per pixel; ``gains`` (K,) float32 the lights' intensities;
* ``mask`` (H, W) bool, the face mask: at least ``min_lights`` usable lights, albedo within
  [``min_albedo``, ``max_albedo``], residual below ``max_relative_residual`` x albedo, n_z > ``min_nz``
  (a visible surface faces the camera), then cleaned: opened and the largest connected part kept. Holes
  (eyes, nostrils, where the fit fails) are left out: the mask is where the ground truth is trusted.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

__all__ = ["PS_VERSION", "PhotometricStereoConfig", "PhotometricStereoResult", "photometric_stereo",
           "solve_scaled_normals", "render_lambertian"]

PS_VERSION = 1
"""Bumped whenever the algorithm changes, so cached results of an older one are not used."""


@dataclass(frozen=True)
class PhotometricStereoConfig:
    """Thresholds of the robust solve and of the face mask; intensities in [0, 1] grey-level units."""

    shadow: float = 0.03               # I <= this (about 8/255) is shadow: not used
    saturation: float = 0.985          # raw grey level >= this (about 251/255) is saturated: not used
    subtract_ambient: bool = True      # subtract the subject's ambient (no point light) image first
    iterations: int = 4                # reweighting passes after the first solve (0: plain masked LSQ)
    min_shading: float = 0.1           # drop measurements the fit puts at n . l <= this (attached shadow)
    cauchy_c: float = 2.385            # Cauchy constant (95 % efficiency for Gaussian residuals)
    sigma_floor: float = 0.004         # least robust residual scale (about 1 grey level)
    min_lights: int = 8                # mask: at least this many usable lights
    min_albedo: float = 0.08           # mask: plausible albedo range
    max_albedo: float = 3.0
    max_relative_residual: float = 0.12  # mask: residual / albedo below this
    min_nz: float = 0.0                # mask: the normal faces the camera
    opening: int = 2                   # mask cleanup: binary opening iterations
    calibrate_gains: bool = True       # estimate each lamp's relative intensity (they differ by +-30 %)
    gain_rounds: int = 6               # alternations gains <-> normals
    gain_relaxation: float = 1.8       # exponent on each round's gain update (> 1: over-relaxed)
    gain_min_shading: float = 0.3      # gains from pixels with n . l above this (away from the terminator)

    def key(self) -> str:
        """Short hash of the config and ``PS_VERSION`` (names caches)."""
        s = json.dumps({"version": PS_VERSION, **asdict(self)}, sort_keys=True)
        return hashlib.sha256(s.encode()).hexdigest()[:12]


@dataclass
class PhotometricStereoResult:
    """One subject's photometric stereo; shapes (H, W[, 3]), see the module docstring."""

    normals: np.ndarray
    albedo: np.ndarray
    mask: np.ndarray
    residual: np.ndarray
    lights_used: np.ndarray
    gains: np.ndarray


def render_lambertian(normals: np.ndarray, albedo: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Images (K, H, W) = albedo max(0, n . l_k) for unit lights (K, 3): attached shadows, no cast shadows."""
    shade = np.einsum("hwc,kc->khw", np.asarray(normals, np.float64), np.asarray(lights, np.float64))
    return np.maximum(shade, 0.0) * np.asarray(albedo, np.float64)[None]


def solve_scaled_normals(intensity: np.ndarray, lights: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares per pixel: b (P, 3) minimising sum_k w_kp (I_kp - l_k . b_p)^2, for intensity
    and weights (K, P), lights (K, 3); also whether each pixel's system was solvable (P,) (its normal matrix
    well conditioned); unsolvable pixels get b = 0."""
    L = np.asarray(lights, np.float64)
    outer = (L[:, :, None] * L[:, None, :]).reshape(len(L), 9)       # (K, 9): l l^T per light
    A = (weights.T @ outer).reshape(-1, 3, 3)                        # (P, 3, 3), a matrix product: fast
    rhs = (weights * intensity).T @ L                                # (P, 3)
    ev = np.linalg.eigvalsh(A)                                   # ascending
    ok = (ev[:, 0] > 1e-6) & (ev[:, 0] > 1e-4 * np.maximum(ev[:, -1], 1e-12))
    b = np.zeros((len(A), 3))
    if ok.any():
        b[ok] = np.linalg.solve(A[ok], rhs[ok][..., None])[..., 0]
    return b, ok


def _masked_median(a: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per column (P,) the median of a (K, P) over the rows where mask is True (lower median; 0 where none)."""
    s = np.sort(np.where(mask.T, a.T, np.inf), axis=1)              # (P, K) contiguous rows: faster
    n = mask.sum(0)
    idx = np.maximum((n - 1) // 2, 0)
    med = np.take_along_axis(s, idx[:, None], axis=1)[:, 0]
    return np.where(n > 0, med, 0.0)


def _robust_solve(I: np.ndarray, L: np.ndarray, usable: np.ndarray, cfg: PhotometricStereoConfig):
    """The masked least-squares solve, then ``cfg.iterations`` passes that drop the measurements the current
    fit puts in (or near) attached shadow (l . b <= ``min_shading`` rho: the linear model cannot explain the
    faint interreflected light there) and Cauchy-reweight the rest; (b (P, 3), ok (P,), active (K, P))."""
    active = usable
    b, ok = solve_scaled_normals(I, L, active.astype(np.float64))
    for _ in range(cfg.iterations):
        shade = L @ b.T                                           # (K, P)
        rho = np.linalg.norm(b, axis=1)
        lit = usable & (shade > cfg.min_shading * rho[None])
        active = np.where((lit.sum(0) >= 3)[None], lit, usable)   # keep the old set where too few remain
        r = I - shade
        sigma = np.maximum(1.4826 * _masked_median(np.abs(r), active), cfg.sigma_floor)
        b, ok = solve_scaled_normals(I, L, active / (1.0 + (r / (cfg.cauchy_c * sigma)) ** 2))
    return b, ok, active


def _light_gains(I: np.ndarray, L0: np.ndarray, b: np.ndarray, usable: np.ndarray, gains: np.ndarray,
                 cfg: PhotometricStereoConfig) -> np.ndarray:
    """Per-light intensity (K,): median of I / (l0 . b) over usable, well-lit pixels of plausible albedo,
    normalised to median 1 (the overall scale goes into the albedo); lights with too few such pixels keep
    their gain."""
    rho = np.linalg.norm(b, axis=1)
    shade = L0 @ b.T                                              # (K, P), unit-intensity rendering
    sel = usable & (shade > cfg.gain_min_shading * rho) & ((rho >= cfg.min_albedo) & (rho <= cfg.max_albedo))[None]
    out = gains.copy()
    for k in range(len(L0)):
        if sel[k].sum() >= 200:
            out[k] = np.median(I[k, sel[k]] / shade[k, sel[k]])
    return out / np.median(out)


def photometric_stereo(images: np.ndarray, lights: np.ndarray, *, ambient: np.ndarray | None = None,
                       config: PhotometricStereoConfig | None = None) -> PhotometricStereoResult:
    """Photometric stereo over images (K, H, W) in [0, 1] lit by unit lights (K, 3) (camera frame); the
    ambient image (H, W) is subtracted when given and ``config.subtract_ambient``."""
    cfg = config or PhotometricStereoConfig()
    raw = np.asarray(images, np.float64)
    K, H, W = raw.shape
    L0 = np.asarray(lights, np.float64).reshape(K, 3)
    if ambient is not None and cfg.subtract_ambient and np.shape(ambient) == (H, W):
        I = raw - np.asarray(ambient, np.float64)[None]
    else:
        I = raw.copy()
    I = np.maximum(I, 0.0).reshape(K, -1)
    usable = (I > cfg.shadow) & (raw.reshape(K, -1) < cfg.saturation)
    gains = np.ones(K)
    for round_ in range(1 + (cfg.gain_rounds if cfg.calibrate_gains else 0)):
        if round_:                                                # over-relaxed: the plain alternation is slow
            new = _light_gains(I, L0, b, usable, gains, cfg)
            gains = gains * (new / gains) ** cfg.gain_relaxation
            gains /= np.median(gains)
        b, ok, active = _robust_solve(I, L0 * gains[:, None], usable, cfg)
    L = L0 * gains[:, None]
    r = I - L @ b.T
    n_used = active.sum(0)
    residual = np.where(active, np.abs(r), 0.0).sum(0) / np.maximum(n_used, 1)
    rho = np.linalg.norm(b, axis=1)
    n = np.where(rho[:, None] > 0, b / np.maximum(rho, 1e-12)[:, None], np.array([0.0, 0.0, 1.0]))
    good = (ok & (n_used >= cfg.min_lights) & (rho >= cfg.min_albedo) & (rho <= cfg.max_albedo)
            & (residual <= cfg.max_relative_residual * rho) & (n[:, 2] > cfg.min_nz)).reshape(H, W)
    mask = ndimage.binary_opening(good, iterations=cfg.opening) if cfg.opening else good
    lab, count = ndimage.label(mask)
    if count:
        sizes = ndimage.sum(mask, lab, index=np.arange(1, count + 1))
        mask = lab == 1 + int(np.argmax(sizes))
    return PhotometricStereoResult(normals=n.reshape(H, W, 3).astype(np.float32), gains=gains.astype(np.float32),
                                   albedo=rho.reshape(H, W).astype(np.float32), mask=mask,
                                   residual=residual.reshape(H, W).astype(np.float32),
                                   lights_used=n_used.reshape(H, W).astype(np.int16))
