//! Projection into the spatiotemporal model (thesis §4.2.1, eq. 4.2–4.5 and 4.9).
//!
//! With the identity code `w` fixed, the person-specific shape basis is
//! `B = (M ×2 w)_(3)` and a sequence `S` (F × 3n) is modelled as `Θ C Bᵀ`, Θ the DCT
//! basis (F × d_t). Because Θ has orthonormal columns and every frame's residual is
//! projected point-to-plane ([`FaceModel`]), we take for `C` the DCT projection of the
//! per-frame least-squares expression codes, `C = Θᵀ B̂` — eq. 4.9 exactly when every
//! frame's metric is the same, and otherwise its frame-decoupled approximation (weighted
//! by frame, so failed frames are left out and get interpolated codes). This module does that projection, and — an extension of the thesis, which
//! keeps the regressed identity — re-estimates the one identity code from all frames with
//! the expression codes fixed.

use crate::RegisterError;
use crate::dct_basis::DctBasis;
use crate::face_model::{FaceModel, ProjectionSystem};

/// What a frame contributes to the projection: its point-to-plane system
/// ([`FaceModel::point_to_plane_system`]) and a weight (0 for a failed frame).
#[derive(Debug, Clone)]
pub struct FrameTarget {
    pub system: Option<ProjectionSystem>,
    pub weight: f64,
}

/// The result of [`project_expressions`].
#[derive(Debug, Clone)]
pub struct ExpressionTrajectory {
    /// The expression code of every frame (the temporal model evaluated).
    pub codes: Vec<Vec<f64>>,
    /// `d_t × d_exp` DCT coefficients.
    pub coefficients: Vec<Vec<f32>>,
}

/// Expression codes of every frame: per-frame least squares, then the DCT projection.
pub fn project_expressions(
    model: &FaceModel,
    identity: &[f64],
    targets: &[FrameTarget],
    basis: &DctBasis,
    ridge: f64,
) -> Result<ExpressionTrajectory, RegisterError> {
    let mut per_frame: Vec<Option<Vec<f64>>> = Vec::with_capacity(targets.len());
    let mut weights = Vec::with_capacity(targets.len());
    for t in targets {
        if let (true, Some(system)) = (t.weight > 0.0, &t.system) {
            per_frame.push(Some(model.solve_expression(identity, system, ridge)?));
        } else {
            per_frame.push(None);
        }
        weights.push(t.weight);
    }
    smooth_expressions(model, &per_frame, &weights, basis)
}

/// The DCT projection of per-frame least-squares expression codes (`None`, or weight 0:
/// a failed frame, which gets the temporal model's codes).
pub fn smooth_expressions(
    model: &FaceModel,
    per_frame: &[Option<Vec<f64>>],
    weights: &[f64],
    basis: &DctBasis,
) -> Result<ExpressionTrajectory, RegisterError> {
    let dims = model.dims[1];
    let samples: Vec<Vec<f32>> = per_frame
        .iter()
        .map(|b| match b {
            Some(b) => b.iter().map(|&v| v as f32).collect(),
            None => vec![f32::NAN; dims],
        })
        .collect();
    let coefficients = basis.fit(&samples, Some(weights))?;
    let mut out = Vec::with_capacity(per_frame.len());
    let mut buf = vec![0.0_f32; dims];
    for t in 0..per_frame.len() {
        basis.evaluate(&coefficients, t, &mut buf)?;
        out.push(buf.iter().map(|&v| f64::from(v)).collect());
    }
    Ok(ExpressionTrajectory {
        codes: out,
        coefficients,
    })
}

/// The identity code that best explains every weighted frame given its expression code.
pub fn project_identity(
    model: &FaceModel,
    expressions: &[Vec<f64>],
    targets: &[FrameTarget],
    ridge: f64,
) -> Result<Vec<f64>, RegisterError> {
    let frames: Vec<(&[f64], &ProjectionSystem, f64)> = expressions
        .iter()
        .zip(targets)
        .filter_map(|(b, t)| t.system.as_ref().map(|s| (b.as_slice(), s, t.weight)))
        .collect();
    model.solve_identity(&frames, ridge)
}
