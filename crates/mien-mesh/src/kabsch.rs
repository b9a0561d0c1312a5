//! Weighted rigid (Kabsch) and similarity (Umeyama) alignment of corresponding points.
//!
//! Objective: find `target_from_source = (s, R, t)` minimising
//! `Σᵢ wᵢ ‖s · R · pᵢ + t − qᵢ‖²` over rotations `R ∈ SO(3)` (never a reflection),
//! translations `t` (mm) and — only with [`KabschOptions::allow_scale`] — a uniform scale
//! `s > 0` (otherwise `s = 1`).
//!
//! Input: `source` `n × 3` and `target` `n × 3` corresponding points in mm (row `i` of
//! one matches row `i` of the other), optional `n` non-negative weights (default 1).
//!
//! Method: centre both sets on their weighted centroids, form the cross-covariance
//! `H = Σ wᵢ p̃ᵢ q̃ᵢᵀ`, take its signed SVD `H = U Σ Vᵀ` ([`crate::svd3`], `U`, `V`
//! rotations, `σ₃` signed) and set `R = V Uᵀ`. This is the classic `V diag(1, 1, d) Uᵀ`
//! with `d = sign det(V Uᵀ)`: when the best orthogonal map would be a reflection (e.g.
//! mirrored or noisy planar data) the smallest singular direction is flipped, giving the
//! best proper rotation. Umeyama's scale is `s = (σ₁ + σ₂ + σ₃) / Σ wᵢ ‖p̃ᵢ‖²`.
//! Everything is accumulated in f64. For collinear input the rotation about the line is
//! arbitrary (but still a valid rotation).

use glam::{DMat3, DQuat, DVec3, Vec3};

use crate::MeshError;
use crate::rigid_transform::RigidTransform;
use crate::svd3::svd3;

/// Options of [`kabsch`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KabschOptions {
    /// Also estimate a uniform scale (Umeyama similarity); otherwise the scale is 1.
    pub allow_scale: bool,
}

/// Result of [`kabsch`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KabschResult {
    /// Maps source points onto target points.
    pub target_from_source: RigidTransform,
    /// Weighted root-mean-square residual `‖T(pᵢ) − qᵢ‖` after alignment, mm.
    pub rmse: f64,
    /// Sum of the weights used.
    pub total_weight: f64,
}

/// Aligns `source` onto `target` (see the module documentation).
///
/// Errors: different lengths, fewer than 3 points (or 1 point for pure translation is not
/// supported either), negative or non-finite weights, a zero total weight, non-finite
/// coordinates, and with `allow_scale` a source set with no spread.
pub fn kabsch(
    source: &[Vec3],
    target: &[Vec3],
    weights: Option<&[f32]>,
    options: &KabschOptions,
) -> Result<KabschResult, MeshError> {
    let n = source.len();
    if target.len() != n {
        return Err(MeshError::LengthMismatch {
            what: "source",
            len: n,
            other: "target",
            other_len: target.len(),
        });
    }
    if let Some(w) = weights
        && w.len() != n
    {
        return Err(MeshError::LengthMismatch {
            what: "source",
            len: n,
            other: "weights",
            other_len: w.len(),
        });
    }
    if n < 3 {
        return Err(MeshError::TooFewPoints {
            what: "Kabsch alignment",
            needed: 3,
            got: n,
        });
    }
    let weight = |i: usize| -> f64 {
        weights
            .and_then(|w| w.get(i))
            .map_or(1.0, |&w| f64::from(w))
    };

    // Pass 1: centroids.
    let mut total = 0.0_f64;
    let mut p_sum = DVec3::ZERO;
    let mut q_sum = DVec3::ZERO;
    for i in 0..n {
        let w = weight(i);
        if !w.is_finite() || w < 0.0 {
            return Err(MeshError::NonFinite {
                what: "weight (negative or non-finite)",
                index: i,
            });
        }
        let (p, q) = (source[i].as_dvec3(), target[i].as_dvec3());
        if !p.is_finite() {
            return Err(MeshError::NonFinite {
                what: "source point",
                index: i,
            });
        }
        if !q.is_finite() {
            return Err(MeshError::NonFinite {
                what: "target point",
                index: i,
            });
        }
        total += w;
        p_sum += w * p;
        q_sum += w * q;
    }
    if total <= 0.0 {
        return Err(MeshError::Degenerate(
            "Kabsch alignment: the weights sum to zero".into(),
        ));
    }
    let p_mean = p_sum / total;
    let q_mean = q_sum / total;

    // Pass 2: cross-covariance and source spread.
    let mut h = DMat3::ZERO;
    let mut p_spread = 0.0_f64;
    for i in 0..n {
        let w = weight(i);
        let p = source[i].as_dvec3() - p_mean;
        let q = target[i].as_dvec3() - q_mean;
        // H += w · p qᵀ (column j of p qᵀ is p · q_j).
        h.x_axis += (w * q.x) * p;
        h.y_axis += (w * q.y) * p;
        h.z_axis += (w * q.z) * p;
        p_spread += w * p.length_squared();
    }
    let svd = svd3(h);
    let rotation_matrix = svd.v * svd.u.transpose();
    let rotation = DQuat::from_mat3(&rotation_matrix).normalize();
    let scale = if options.allow_scale {
        if p_spread <= f64::MIN_POSITIVE {
            return Err(MeshError::Degenerate(
                "Kabsch alignment: source points coincide, scale is undefined".into(),
            ));
        }
        let s = (svd.sigma.x + svd.sigma.y + svd.sigma.z) / p_spread;
        if s <= 0.0 || !s.is_finite() {
            return Err(MeshError::Degenerate(format!(
                "Kabsch alignment: estimated scale {s} is not positive"
            )));
        }
        s
    } else {
        1.0
    };
    let translation = q_mean - scale * (rotation * p_mean);
    let target_from_source = RigidTransform {
        rotation,
        translation,
        scale,
    };

    // Pass 3: residual.
    let mut sq = 0.0_f64;
    for i in 0..n {
        let r = target_from_source.apply_f64(source[i].as_dvec3()) - target[i].as_dvec3();
        sq += weight(i) * r.length_squared();
    }
    Ok(KabschResult {
        target_from_source,
        rmse: (sq / total).sqrt(),
        total_weight: total,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn too_few_and_mismatched() {
        let a = [Vec3::ZERO, Vec3::X];
        assert!(matches!(
            kabsch(&a, &a, None, &KabschOptions::default()),
            Err(MeshError::TooFewPoints { .. })
        ));
        let b = [Vec3::ZERO, Vec3::X, Vec3::Y];
        assert!(matches!(
            kabsch(&b, &a, None, &KabschOptions::default()),
            Err(MeshError::LengthMismatch { .. })
        ));
    }
}
