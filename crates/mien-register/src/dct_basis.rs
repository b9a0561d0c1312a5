//! The orthonormal DCT-II temporal basis `Θ` of the spatiotemporal model (thesis §4.2.1,
//! eq. 4.2: `S ≈ Θ C Bᵀ`), and least-squares projection of per-frame signals onto it
//! (eq. 4.9 uses `Sᵀ Θ`; the final refinement of §4.2.2 projects the displacement
//! trajectories onto a second DCT basis of size `d'`).
//!
//! Objective: encode the trajectory of every scalar of a sequence (a vertex coordinate, a
//! normal displacement, a code entry) by `d ≪ F` low-frequency cosine coefficients, which
//! both compresses the sequence and removes frame-to-frame jitter.
//!
//! Basis (`F` frames, `d` dimensions, `t = 0..F−1`, `k = 0..d−1`):
//! `Θ[t, k] = θ_k(t) = s_k cos(π (t + ½) k / F)`, `s_0 = √(1/F)`, `s_k = √(2/F)` for
//! `k ≥ 1`. The columns are orthonormal (`ΘᵀΘ = I_d`) and are the eigenvectors of the
//! path-graph Laplacian `P` of the frames (`(P x)_t = 2x_t − x_{t−1} − x_{t+1}` with
//! mirrored ends) with eigenvalues `μ_k = 4 sin²(π k / (2F))`, so low `k` means slow
//! motion. `θ_0` is the constant trajectory; no sign flips (`θ_k(0) > 0` for all `k`).
//! Angles are reduced exactly in integers (`(2t + 1) k mod 4F`) before the cosine, so the
//! basis stays orthonormal to ~1e-15 for any `F`.
//!
//! Shapes: samples are `F` rows (one per frame) of `m` scalars each (any unit, typically
//! mm; coefficients carry the same unit); coefficients are `d` rows of `m` scalars. Sums
//! are accumulated in f64; inputs and outputs are f32.
//!
//! Fitting ([`DctBasis::fit`]): the weighted least-squares coefficients
//! `C = argmin Σ_t ω_t |Θ[t,:] C − x_t|²`, i.e. `(ΘᵀΩΘ) C = ΘᵀΩ X`. Without weights
//! this is simply `C = Θᵀ X` (orthonormal columns). Frames with `ω_t = 0` are never read
//! (their rows may hold NaN or have any length). When `ΘᵀΩΘ` is singular or
//! ill-conditioned — fewer weighted frames than `d`, or weighted frames clumped at one end
//! so that the high-frequency coefficients are (almost) undetermined — the fit adds the
//! **smoothness ridge** `λ R`, `R = diag(μ_k)`, on the coefficients: since
//! `cᵀ R c = Σ_t (x_{t+1} − x_t)²` for `x = Θ c`, this penalises the first differences
//! of the reconstructed trajectory, which acts on the high frequencies only (`μ_0 = 0`,
//! `μ_k` grows like `k²`), fills unobserved frames by the smoothest continuation, and
//! keeps the system positive definite as soon as one frame has a positive weight.
//! `λ = ε · Σ_t ω_t / F` with `ε` = [`DctFitOptions::smoothness_ridge`] (default 1e-3:
//! the attenuation of even the Nyquist frequency is below 0.4 %).

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::prelude::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, Par};

use crate::RegisterError;

/// Columns of the samples processed at once by [`DctBasis::fit`] (bounds the scratch
/// memory to `(weighted frames + d) · CHUNK` f64).
const CHUNK: usize = 1024;

/// Temporal basis size of the thesis, `d_t = F / k` (§4.2.1): `ceil(frames / k)`
/// clamped to `1..=frames`; `k = 0` is treated as 1 (one dimension per frame).
/// `frames = 0` gives 0.
pub fn temporal_dims(frames: usize, k: usize) -> usize {
    if frames == 0 {
        return 0;
    }
    frames.div_ceil(k.max(1)).clamp(1, frames)
}

/// Options of [`DctBasis::fit_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DctFitOptions {
    /// `ε` of the smoothness ridge `λ = ε · Σ ω / F` added when the weighted normal
    /// matrix is singular or ill-conditioned (see the module documentation).
    pub smoothness_ridge: f64,
    /// The ridge is added when a squared Cholesky pivot of `ΘᵀΩΘ` falls below this
    /// fraction of its largest diagonal entry (≈ condition number above its inverse).
    pub min_pivot_ratio: f64,
}

impl Default for DctFitOptions {
    fn default() -> Self {
        Self {
            smoothness_ridge: 1e-3,
            min_pivot_ratio: 1e-8,
        }
    }
}

/// The `F × d` orthonormal DCT-II basis `Θ` (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct DctBasis {
    frames: usize,
    dims: usize,
    /// `F × d`, row-major: `theta[t · d + k] = Θ[t, k]`.
    theta: Vec<f64>,
}

impl DctBasis {
    /// The basis for `frames` frames and `dims` dimensions, `0 < dims ≤ frames`.
    pub fn new(frames: usize, dims: usize) -> Result<Self, RegisterError> {
        if dims == 0 || dims > frames {
            return Err(RegisterError::Invalid(format!(
                "a DCT basis needs 0 < dims ≤ frames (got {dims} dims for {frames} frames)"
            )));
        }
        let len = frames
            .checked_mul(dims)
            .ok_or_else(|| RegisterError::Invalid("DCT basis too large".into()))?;
        let f = frames as f64;
        let period = 4 * frames as u128;
        let mut theta = Vec::with_capacity(len);
        for t in 0..frames {
            for k in 0..dims {
                let scale = if k == 0 {
                    (1.0 / f).sqrt()
                } else {
                    (2.0 / f).sqrt()
                };
                // cos(π (2t + 1) k / (2F)), with the angle reduced modulo 2π exactly.
                let r = ((2 * t as u128 + 1) * k as u128) % period;
                let angle = std::f64::consts::PI * r as f64 / (2.0 * f);
                theta.push(scale * angle.cos());
            }
        }
        Ok(Self {
            frames,
            dims,
            theta,
        })
    }

    /// Number of frames `F` (rows of `Θ`).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of dimensions `d` (columns of `Θ`).
    pub fn dims(&self) -> usize {
        self.dims
    }

    /// `Θ[t, k]`; 0 outside the basis (`t ≥ F` or `k ≥ d`).
    pub fn value(&self, t: usize, k: usize) -> f64 {
        if t >= self.frames || k >= self.dims {
            return 0.0;
        }
        self.theta.get(t * self.dims + k).copied().unwrap_or(0.0)
    }

    /// Row `t` of `Θ` (`d` values); empty for `t ≥ F`.
    pub fn row(&self, t: usize) -> &[f64] {
        if t >= self.frames {
            return &[];
        }
        self.theta
            .get(t * self.dims..(t + 1) * self.dims)
            .unwrap_or(&[])
    }

    /// Eigenvalue `μ_k = 4 sin²(π k / (2F))` of the frames' path Laplacian for column `k`
    /// (the weight of coefficient `k` in the first-difference energy).
    pub fn roughness(&self, k: usize) -> f64 {
        let s = (std::f64::consts::PI * k as f64 / (2.0 * self.frames as f64)).sin();
        4.0 * s * s
    }

    /// Weighted least-squares coefficients (`d` rows of `m`) of `F` sample rows (each of
    /// length `m`), with the default [`DctFitOptions`]. See [`DctBasis::fit_with`].
    pub fn fit(
        &self,
        samples: &[Vec<f32>],
        weights: Option<&[f64]>,
    ) -> Result<Vec<Vec<f32>>, RegisterError> {
        self.fit_with(samples, weights, &DctFitOptions::default())
    }

    /// `argmin_C Σ_t ω_t |Θ[t,:] C − x_t|²` (the module documentation explains the
    /// ridge). `weights = None` means all 1 (`C = Θᵀ X`). Frames of weight 0 are not read.
    ///
    /// Errors: `samples.len() ≠ F`, `weights.len() ≠ F`, a negative or non-finite weight,
    /// no positive weight, weighted rows of different lengths or holding a non-finite
    /// value, invalid options.
    pub fn fit_with(
        &self,
        samples: &[Vec<f32>],
        weights: Option<&[f64]>,
        options: &DctFitOptions,
    ) -> Result<Vec<Vec<f32>>, RegisterError> {
        let (f, d) = (self.frames, self.dims);
        if samples.len() != f {
            return Err(RegisterError::Invalid(format!(
                "DCT fit: {} sample rows for a basis of {f} frames",
                samples.len()
            )));
        }
        let ridge_ok = options.smoothness_ridge.is_finite() && options.smoothness_ridge > 0.0;
        let pivot_ok = options.min_pivot_ratio.is_finite() && options.min_pivot_ratio >= 0.0;
        if !(ridge_ok && pivot_ok) {
            return Err(RegisterError::Invalid(format!(
                "DCT fit: invalid options {options:?}"
            )));
        }
        // Weighted frames and their weights.
        let mut active: Vec<(usize, f64)> = Vec::with_capacity(f);
        match weights {
            None => active.extend((0..f).map(|t| (t, 1.0))),
            Some(w) => {
                if w.len() != f {
                    return Err(RegisterError::Invalid(format!(
                        "DCT fit: {} weights for {f} frames",
                        w.len()
                    )));
                }
                for (t, &wt) in w.iter().enumerate() {
                    if !wt.is_finite() || wt < 0.0 {
                        return Err(RegisterError::Invalid(format!(
                            "DCT fit: weight {wt} of frame {t} is not a finite non-negative number"
                        )));
                    }
                    if wt > 0.0 {
                        active.push((t, wt));
                    }
                }
            }
        }
        let Some(&(first, _)) = active.first() else {
            return Err(RegisterError::Invalid(
                "DCT fit: no frame has a positive weight".into(),
            ));
        };
        let m = samples.get(first).map_or(0, Vec::len);
        for &(t, _) in &active {
            let row = samples.get(t).map_or(&[][..], Vec::as_slice);
            if row.len() != m {
                return Err(RegisterError::Invalid(format!(
                    "DCT fit: frame {t} has {} values, frame {first} has {m}",
                    row.len()
                )));
            }
            if let Some(i) = row.iter().position(|v| !v.is_finite()) {
                return Err(RegisterError::Invalid(format!(
                    "DCT fit: value {i} of frame {t} is not finite"
                )));
            }
        }

        // A = ΘᵀΩ restricted to the weighted frames (d × p).
        let p = active.len();
        let a = Mat::<f64>::from_fn(d, p, |k, i| {
            let (t, w) = active.get(i).copied().unwrap_or((0, 0.0));
            w * self.value(t, k)
        });
        // Cholesky factor of the normal matrix, unless it is the identity (no weights).
        let factor = match weights {
            None => None,
            Some(_) => Some(self.normal_factor(&active, a.as_ref(), options)?),
        };

        let mut out = vec![vec![0.0_f32; m]; d];
        let mut x = Mat::<f64>::zeros(p, CHUNK.min(m.max(1)));
        let mut b = Mat::<f64>::zeros(d, CHUNK.min(m.max(1)));
        let mut c0 = 0;
        while c0 < m {
            let w = CHUNK.min(m - c0);
            let mut xs = x.as_mut().subcols_mut(0, w);
            for (i, &(t, _)) in active.iter().enumerate() {
                let row = samples
                    .get(t)
                    .and_then(|r| r.get(c0..c0 + w))
                    .unwrap_or(&[]);
                for (j, &v) in row.iter().enumerate() {
                    xs[(i, j)] = f64::from(v);
                }
            }
            let mut bs = b.as_mut().subcols_mut(0, w);
            matmul(
                bs.rb_mut(),
                Accum::Replace,
                a.as_ref(),
                xs.rb(),
                1.0,
                Par::Seq,
            );
            if let Some(l) = &factor {
                solve_lower_triangular_in_place(l.as_ref(), bs.rb_mut(), Par::Seq);
                solve_upper_triangular_in_place(l.as_ref().transpose(), bs.rb_mut(), Par::Seq);
            }
            for (k, row) in out.iter_mut().enumerate() {
                if let Some(dst) = row.get_mut(c0..c0 + w) {
                    for (j, o) in dst.iter_mut().enumerate() {
                        *o = bs[(k, j)] as f32;
                    }
                }
            }
            c0 += w;
        }
        Ok(out)
    }

    /// Lower Cholesky factor of `ΘᵀΩΘ`, or of `ΘᵀΩΘ + λR` when the former is singular
    /// or ill-conditioned.
    /// `a` is `ΘᵀΩ` restricted to the `active` frames (`d × p`).
    fn normal_factor(
        &self,
        active: &[(usize, f64)],
        a: faer::MatRef<'_, f64>,
        options: &DctFitOptions,
    ) -> Result<Mat<f64>, RegisterError> {
        let d = self.dims;
        let theta = Mat::<f64>::from_fn(active.len(), d, |i, k| {
            active.get(i).map_or(0.0, |&(t, _)| self.value(t, k))
        });
        let mut n = Mat::<f64>::zeros(d, d);
        matmul(n.as_mut(), Accum::Replace, a, theta.as_ref(), 1.0, Par::Seq);
        if let Some(l) = cholesky_lower(&n, options.min_pivot_ratio) {
            return Ok(l);
        }
        let total: f64 = active.iter().map(|&(_, w)| w).sum();
        let lambda = options.smoothness_ridge * total / self.frames as f64;
        for k in 0..d {
            n[(k, k)] += lambda * self.roughness(k);
        }
        // Positive definite for any λ > 0 and one weighted frame; accept any pivot.
        cholesky_lower(&n, 0.0).ok_or_else(|| {
            RegisterError::Invalid("DCT fit: the regularised normal matrix is singular".into())
        })
    }

    /// `out = x_t = Σ_k Θ[t, k] c_k` for coefficients of `d` rows of `m` (`out.len() = m`).
    /// Errors on `t ≥ F` or shape mismatch.
    pub fn evaluate(
        &self,
        coefficients: &[Vec<f32>],
        t: usize,
        out: &mut [f32],
    ) -> Result<(), RegisterError> {
        self.check_coefficients(coefficients, out.len())?;
        if t >= self.frames {
            return Err(RegisterError::Invalid(format!(
                "DCT evaluate: frame {t} of a {}-frame basis",
                self.frames
            )));
        }
        let row = self.row(t);
        for (j, o) in out.iter_mut().enumerate() {
            let mut s = 0.0_f64;
            for (c, &th) in coefficients.iter().zip(row) {
                s += th * f64::from(c.get(j).copied().unwrap_or(0.0));
            }
            *o = s as f32;
        }
        Ok(())
    }

    /// All `F` frames `x_t = Θ[t,:] C` (rows of `m`).
    pub fn evaluate_all(&self, coefficients: &[Vec<f32>]) -> Result<Vec<Vec<f32>>, RegisterError> {
        let m = coefficients.first().map_or(0, Vec::len);
        self.check_coefficients(coefficients, m)?;
        let mut out = vec![vec![0.0_f32; m]; self.frames];
        for (t, row) in out.iter_mut().enumerate() {
            self.evaluate(coefficients, t, row)?;
        }
        Ok(out)
    }

    fn check_coefficients(&self, coefficients: &[Vec<f32>], m: usize) -> Result<(), RegisterError> {
        if coefficients.len() != self.dims {
            return Err(RegisterError::Invalid(format!(
                "DCT evaluate: {} coefficient rows for a basis of {} dims",
                coefficients.len(),
                self.dims
            )));
        }
        if let Some(k) = coefficients.iter().position(|c| c.len() != m) {
            return Err(RegisterError::Invalid(format!(
                "DCT evaluate: coefficient row {k} has {} values, expected {m}",
                coefficients.get(k).map_or(0, Vec::len)
            )));
        }
        Ok(())
    }
}

/// Dense lower Cholesky factor of the symmetric matrix whose lower triangle is in `a`;
/// `None` when a squared pivot is not above `min_ratio · max diag` (or not finite).
fn cholesky_lower(a: &Mat<f64>, min_ratio: f64) -> Option<Mat<f64>> {
    let d = a.nrows();
    let max_diag = (0..d).map(|k| a[(k, k)]).fold(0.0_f64, f64::max);
    if !(max_diag > 0.0 && max_diag.is_finite()) {
        return None;
    }
    let threshold = min_ratio * max_diag;
    let mut l = Mat::<f64>::zeros(d, d);
    for j in 0..d {
        let mut s = a[(j, j)];
        for k in 0..j {
            s -= l[(j, k)] * l[(j, k)];
        }
        if !(s > threshold && s > 0.0 && s.is_finite()) {
            return None;
        }
        let ljj = s.sqrt();
        l[(j, j)] = ljj;
        for i in (j + 1)..d {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / ljj;
        }
    }
    Some(l)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic uniform noise in [-1, 1].
    fn noise(seed: u64, n: usize) -> Vec<f32> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                ((s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) as f32
            })
            .collect()
    }

    #[test]
    fn temporal_dims_examples() {
        assert_eq!(temporal_dims(100, 5), 20);
        assert_eq!(temporal_dims(101, 5), 21);
        assert_eq!(temporal_dims(3, 5), 1);
        assert_eq!(temporal_dims(1, 5), 1);
        assert_eq!(temporal_dims(7, 0), 7);
        assert_eq!(temporal_dims(7, 1), 7);
        assert_eq!(temporal_dims(0, 5), 0);
    }

    #[test]
    fn new_rejects_bad_sizes() {
        assert!(DctBasis::new(5, 0).is_err());
        assert!(DctBasis::new(5, 6).is_err());
        assert!(DctBasis::new(0, 0).is_err());
        assert!(DctBasis::new(5, 5).is_ok());
    }

    #[test]
    fn orthonormal_columns() {
        for &(f, d) in &[(1, 1), (2, 2), (7, 3), (64, 64), (301, 61), (2000, 40)] {
            let b = DctBasis::new(f, d).unwrap();
            for k in 0..d {
                for l in 0..d {
                    let dot: f64 = (0..f).map(|t| b.value(t, k) * b.value(t, l)).sum();
                    let expected = if k == l { 1.0 } else { 0.0 };
                    assert!(
                        (dot - expected).abs() < 1e-12,
                        "F={f} d={d} k={k} l={l}: {dot}"
                    );
                }
            }
        }
    }

    #[test]
    fn values_and_rows() {
        let b = DctBasis::new(4, 3).unwrap();
        assert!((b.value(2, 0) - 0.5).abs() < 1e-15);
        let expected = (2.0_f64 / 4.0).sqrt() * (std::f64::consts::PI * 1.5 * 2.0 / 4.0).cos();
        assert!((b.value(1, 2) - expected).abs() < 1e-15);
        assert_eq!(b.row(1).len(), 3);
        assert_eq!(b.row(1)[2], b.value(1, 2));
        assert!(b.row(4).is_empty());
        assert_eq!(b.value(4, 0), 0.0);
        assert_eq!(b.value(0, 3), 0.0);
        // Eigenvectors of the path Laplacian with eigenvalue μ_k.
        let b = DctBasis::new(9, 9).unwrap();
        for k in 0..9 {
            for t in 0..9 {
                let x = |s: isize| b.value(s.clamp(0, 8) as usize, k);
                let t = t as isize;
                let px = 2.0 * x(t) - x(t - 1) - x(t + 1);
                assert!((px - b.roughness(k) * x(t)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn fit_then_evaluate_reproduces_a_signal_in_the_span() {
        let (f, d, m) = (50, 8, 1500);
        let b = DctBasis::new(f, d).unwrap();
        let coefficients: Vec<Vec<f32>> = (0..d).map(|k| noise(k as u64 + 1, m)).collect();
        let samples = b.evaluate_all(&coefficients).unwrap();
        let weights: Vec<f64> = (0..f).map(|t| 0.5 + (t % 3) as f64).collect();
        for w in [None, Some(weights.as_slice())] {
            let fitted = b.fit(&samples, w).unwrap();
            for (fk, ck) in fitted.iter().zip(&coefficients) {
                for (a, c) in fk.iter().zip(ck) {
                    assert!((a - c).abs() < 1e-5, "{a} vs {c}");
                }
            }
            let again = b.evaluate_all(&fitted).unwrap();
            for (x, y) in again.iter().flatten().zip(samples.iter().flatten()) {
                assert!((x - y).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn unweighted_fit_is_the_projection() {
        let (f, d) = (20, 6);
        let b = DctBasis::new(f, d).unwrap();
        let samples: Vec<Vec<f32>> = (0..f).map(|t| noise(t as u64 + 7, 3)).collect();
        let c = b.fit(&samples, None).unwrap();
        assert_eq!(c.len(), d);
        for (k, ck) in c.iter().enumerate() {
            for (j, &cj) in ck.iter().enumerate() {
                let p: f64 = (0..f)
                    .map(|t| b.value(t, k) * f64::from(samples[t][j]))
                    .sum();
                assert!((f64::from(cj) - p).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn zero_weight_frames_are_ignored() {
        let (f, d, m) = (30, 5, 4);
        let b = DctBasis::new(f, d).unwrap();
        let coefficients: Vec<Vec<f32>> = (0..d).map(|k| noise(k as u64 + 11, m)).collect();
        let mut samples = b.evaluate_all(&coefficients).unwrap();
        let mut weights = vec![1.0; f];
        for t in [0, 3, 17, 29] {
            weights[t] = 0.0;
            samples[t] = vec![f32::NAN; m];
        }
        samples[17] = vec![]; // any length is fine for an ignored frame
        let fitted = b.fit(&samples, Some(&weights)).unwrap();
        for (fk, ck) in fitted.iter().zip(&coefficients) {
            for (a, c) in fk.iter().zip(ck) {
                assert!(a.is_finite() && (a - c).abs() < 1e-5);
            }
        }
        // The same NaN with a positive weight is refused.
        weights[0] = 1.0;
        assert!(b.fit(&samples, Some(&weights)).is_err());
    }

    #[test]
    fn too_few_weighted_frames_use_the_ridge() {
        let (f, d) = (40, 10);
        let b = DctBasis::new(f, d).unwrap();
        let samples: Vec<Vec<f32>> = (0..f).map(|t| vec![t as f32, 3.0]).collect();
        // Three weighted frames, clumped at the start: singular for d = 10.
        let mut weights = vec![0.0; f];
        for t in [2, 3, 5] {
            weights[t] = 1.0;
        }
        let c = b.fit(&samples, Some(&weights)).unwrap();
        let x = b.evaluate_all(&c).unwrap();
        for (t, row) in x.iter().enumerate() {
            assert!(row.iter().all(|v| v.is_finite()));
            // The constant column is reproduced everywhere (μ_0 = 0: not penalised).
            assert!((row[1] - 3.0).abs() < 1e-3, "t={t}: {}", row[1]);
            // The ramp is followed at the weighted frames and continued without
            // overshooting the observed range by much.
            assert!(row[0] > -1.0 && row[0] < 7.0, "t={t}: {}", row[0]);
        }
        for t in [2, 3, 5] {
            assert!((x[t][0] - t as f32).abs() < 0.3, "t={t}: {}", x[t][0]);
        }
        // A single weighted frame is enough for finite values.
        let mut weights = vec![0.0; f];
        weights[20] = 2.0;
        let c = b.fit(&samples, Some(&weights)).unwrap();
        let x = b.evaluate_all(&c).unwrap();
        assert!(x.iter().flatten().all(|v| v.is_finite()));
        assert!((x[0][0] - 20.0).abs() < 1e-2 && (x[39][0] - 20.0).abs() < 1e-2);
    }

    #[test]
    fn errors() {
        let b = DctBasis::new(6, 2).unwrap();
        let samples = vec![vec![1.0_f32; 3]; 6];
        assert!(b.fit(&samples[..5], None).is_err());
        assert!(b.fit(&samples, Some(&[0.0; 6])).is_err());
        assert!(b.fit(&samples, Some(&[1.0; 5])).is_err());
        assert!(
            b.fit(&samples, Some(&[1.0, -1.0, 1.0, 1.0, 1.0, 1.0]))
                .is_err()
        );
        assert!(
            b.fit(&samples, Some(&[1.0, f64::NAN, 1.0, 1.0, 1.0, 1.0]))
                .is_err()
        );
        let mut ragged = samples.clone();
        ragged[4].push(0.0);
        assert!(b.fit(&ragged, None).is_err());
        let c = b.fit(&samples, None).unwrap();
        let mut out = vec![0.0_f32; 3];
        assert!(b.evaluate(&c, 6, &mut out).is_err());
        assert!(b.evaluate(&c, 0, &mut out[..2]).is_err());
        assert!(b.evaluate(&c[..1], 0, &mut out).is_err());
        assert!(b.evaluate(&c, 5, &mut out).is_ok());
        assert!(out.iter().all(|v| (v - 1.0).abs() < 1e-6));
    }

    #[test]
    fn fit_is_a_low_pass_filter() {
        let (f, m) = (120, 16);
        let d = temporal_dims(f, 5);
        let b = DctBasis::new(f, d).unwrap();
        let samples: Vec<Vec<f32>> = (0..f).map(|t| noise(t as u64 + 100, m)).collect();
        let smooth = b.evaluate_all(&b.fit(&samples, None).unwrap()).unwrap();
        let second_diff = |x: &[Vec<f32>]| -> f64 {
            (1..f - 1)
                .flat_map(|t| {
                    (0..m)
                        .map(move |j| f64::from(x[t + 1][j] - 2.0 * x[t][j] + x[t - 1][j]).powi(2))
                })
                .sum()
        };
        let (raw, fit) = (second_diff(&samples), second_diff(&smooth));
        // White noise: the fit keeps the lowest fifth of the spectrum, whose second
        // differences are (2 sin(π/10))⁴ / 6 ≈ 1.5 % of the full band's at most.
        assert!(fit < 0.05 * raw, "{fit} vs {raw}");
    }
}
