//! Singular value decomposition of a 3 × 3 matrix by one-sided Jacobi rotations.
//!
//! Objective: `H = U · diag(σ₁, σ₂, σ₃) · Vᵀ` in f64 with `U` and `V` **proper rotations**
//! (det = +1), `σ₁ ≥ σ₂ ≥ |σ₃|` and `σ₃` carrying the sign of `det H`. This "signed"
//! SVD is exactly what reflection-safe Kabsch/Umeyama needs: the best rotation aligning
//! the columns is `V · Uᵀ` and the trace term is `σ₁ + σ₂ + σ₃`.
//!
//! Method (Hestenes): rotate pairs of columns of `B = H · V` until they are orthogonal;
//! then `B = U · Σ`. Rank-deficient inputs (planar or collinear point sets) are handled
//! by completing `U` with cross products. Allocation-free and panic-free.

use glam::{DMat3, DVec3};

/// A signed SVD `H = u · diag(sigma) · vᵀ` with `u`, `v` rotations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Svd3 {
    pub u: DMat3,
    /// `σ₁ ≥ σ₂ ≥ |σ₃|`; `σ₃ < 0` iff `det H < 0`.
    pub sigma: DVec3,
    pub v: DMat3,
}

/// Any unit vector orthogonal to the unit vector `a`.
fn any_orthogonal(a: DVec3) -> DVec3 {
    let helper = if a.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    a.cross(helper).normalize_or(DVec3::Z)
}

/// Computes the signed SVD of `h` (see the module documentation).
pub fn svd3(h: DMat3) -> Svd3 {
    let mut b = [h.x_axis, h.y_axis, h.z_axis];
    let mut v = [DVec3::X, DVec3::Y, DVec3::Z];
    let scale = b[0].length_squared() + b[1].length_squared() + b[2].length_squared();
    if scale > 0.0 && scale.is_finite() {
        for _sweep in 0..32 {
            let mut off = 0.0_f64;
            for (i, j) in [(0usize, 1usize), (0, 2), (1, 2)] {
                let alpha = b[i].length_squared();
                let beta = b[j].length_squared();
                let gamma = b[i].dot(b[j]);
                if gamma == 0.0 {
                    continue;
                }
                off = off.max(gamma.abs() / (alpha * beta).sqrt().max(f64::MIN_POSITIVE));
                if gamma.abs() <= 1e-300 {
                    continue;
                }
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                let (bi, bj) = (b[i], b[j]);
                b[i] = c * bi - s * bj;
                b[j] = s * bi + c * bj;
                let (vi, vj) = (v[i], v[j]);
                v[i] = c * vi - s * vj;
                v[j] = s * vi + c * vj;
            }
            if off < 1e-15 {
                break;
            }
        }
    }
    // Sort columns by decreasing norm; an odd permutation flips det V, fixed below.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&x, &y| b[y].length_squared().total_cmp(&b[x].length_squared()));
    let mut b = [b[order[0]], b[order[1]], b[order[2]]];
    let mut v = [v[order[0]], v[order[1]], v[order[2]]];
    // Keep V a proper rotation; flipping a column of V flips the same column of B = H·V.
    if DMat3::from_cols(v[0], v[1], v[2]).determinant() < 0.0 {
        v[2] = -v[2];
        b[2] = -b[2];
    }
    let b2 = b[2];
    let s0 = b[0].length();
    let u0 = if s0 > 0.0 { b[0] / s0 } else { DVec3::X };
    let b1 = b[1] - u0 * u0.dot(b[1]);
    let s1_len = b1.length();
    let u1 = if s1_len > 1e-300 && s1_len > 1e-14 * s0 {
        b1 / s1_len
    } else {
        any_orthogonal(u0)
    };
    let s1 = b[1].dot(u1);
    let u2 = u0.cross(u1);
    let s2 = b2.dot(u2);
    Svd3 {
        u: DMat3::from_cols(u0, u1, u2),
        sigma: DVec3::new(s0, s1, s2),
        v: DMat3::from_cols(v[0], v[1], v[2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(h: DMat3) {
        let d = svd3(h);
        let rebuilt = d.u * DMat3::from_diagonal(d.sigma) * d.v.transpose();
        let err = (rebuilt - h)
            .to_cols_array()
            .iter()
            .map(|x| x.abs())
            .fold(0.0, f64::max);
        let norm = h
            .to_cols_array()
            .iter()
            .map(|x| x.abs())
            .fold(0.0, f64::max)
            .max(1.0);
        assert!(err < 1e-12 * norm, "reconstruction error {err} for {h:?}");
        assert!((d.u.determinant() - 1.0).abs() < 1e-12);
        assert!((d.v.determinant() - 1.0).abs() < 1e-12);
        assert!(d.sigma.x >= d.sigma.y - 1e-12 && d.sigma.y >= d.sigma.z.abs() - 1e-12);
        assert_eq!(
            d.sigma.z < -1e-12,
            h.determinant() < -1e-12 * norm * norm * norm
        );
    }

    #[test]
    fn reconstructs_general_and_degenerate_matrices() {
        check(DMat3::from_cols_array(&[
            1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0,
        ]));
        check(DMat3::from_cols_array(&[
            1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0,
        ]));
        check(DMat3::from_diagonal(DVec3::new(1.0, -2.0, 3.0)));
        check(DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0)));
        check(DMat3::ZERO);
        check(DMat3::from_cols(
            DVec3::new(1.0, 2.0, 3.0),
            DVec3::ZERO,
            DVec3::ZERO,
        ));
        check(DMat3::from_cols_array(&[
            0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]));
        check(DMat3::IDENTITY * 1e6);
    }
}
