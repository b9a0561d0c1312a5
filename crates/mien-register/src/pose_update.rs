//! The rigid pose inside the point-to-plane projection: one joint Gauss–Newton step on a
//! frame's pose and its model codes, instead of a separate rigid ICP between projections.
//!
//! Objective: the rows of [`FaceModel::point_to_plane_rows`] give the residual
//! `√w_j (a_j z − c_j)` of the latent `z` (`[r]`); a small rigid motion `ξ = (ω, t)` of
//! the model mesh about the rows' centroid `o` (model frame; ω in rad, t in mm),
//! `x ↦ x + ω × (x − o) + t`, adds `b_jᵀ ξ` with `b_j = √w_j [(x_j − o) × n_j, n_j]`.
//! Minimising `Σ_j (a_j z + b_jᵀ ξ − c_j)²` over ξ in closed form (Schur complement)
//! leaves the code system `H' = AᵀA − E D⁻¹ Eᵀ`, `q' = Aᵀc − E D⁻¹ g` with `E = AᵀB`
//! (`r × 6`), `D = BᵀB` (`6 × 6`) and `g = Bᵀc`, which the expression and identity solves
//! take unchanged. Once the codes are solved, `ξ = D⁻¹ (g − Eᵀ z)` and the pose becomes
//! `scan_from_model ∘ (x ↦ R(ω) (x − o) + o + t)`.
//!
//! [`FaceModel::point_to_plane_rows`]: crate::face_model::FaceModel::point_to_plane_rows

use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, Par, Side};
use glam::{DQuat, DVec3, Vec3};
use mien_mesh::RigidTransform;

use crate::face_model::{PlaneRows, ProjectionSystem};

/// Steps larger than this (rad, mm) are scaled down: the linearisation only holds for
/// small motions, and the next iteration continues from the new pose.
const MAX_STEP: (f64, f64) = (0.1, 10.0);

/// What a frame needs to recover its pose step from the solved codes.
#[derive(Debug, Clone)]
pub struct PoseBlock {
    /// `o`, model frame, mm.
    centre: DVec3,
    /// `E D⁻¹`, `r × 6`.
    e_dinv: Mat<f64>,
    /// `D⁻¹ g`.
    dinv_g: [f64; 6],
}

/// The pose-marginalised code system of `rows` on the mesh `x` with unit `normals`, and
/// the block that recovers the pose step; `None` when the rows cannot fix a pose (fewer
/// than a few dozen, or a degenerate `D`).
pub fn posed_system(
    rows: &PlaneRows,
    x: &[Vec3],
    normals: &[Vec3],
) -> Option<(ProjectionSystem, PoseBlock)> {
    let m = rows.vertices.len();
    if m < 50 {
        return None;
    }
    let centre = rows
        .vertices
        .iter()
        .map(|&j| x[j].as_dvec3())
        .sum::<DVec3>()
        / m as f64;
    // B, `[m, 6]`, and D = BᵀB, g = Bᵀc in f64 (36 products a row).
    let mut b = Mat::<f32>::zeros(m, 6);
    let mut d = [[0.0_f64; 6]; 6];
    let mut g = [0.0_f64; 6];
    for (i, &j) in rows.vertices.iter().enumerate() {
        let n = normals[j].as_dvec3();
        let sw = f64::from(rows.sqrt_w[i]);
        let arm = (x[j].as_dvec3() - centre).cross(n);
        let bi = [arm.x, arm.y, arm.z, n.x, n.y, n.z].map(|v| sw * v);
        let ci = f64::from(rows.c[i]);
        for (k, &bk) in bi.iter().enumerate() {
            b[(i, k)] = bk as f32;
            g[k] += bk * ci;
            for (l, &bl) in bi.iter().enumerate() {
                d[k][l] += bk * bl;
            }
        }
    }
    let dmat = Mat::from_fn(6, 6, |k, l| d[k][l]);
    let llt = dmat.llt(Side::Lower).ok()?;
    let dinv = llt.solve(Mat::<f64>::identity(6, 6));
    let r = rows.matrix().ncols();
    let mut e32 = Mat::<f32>::zeros(r, 6);
    matmul(
        e32.as_mut(),
        Accum::Replace,
        rows.matrix().transpose(),
        b.as_ref(),
        1.0,
        Par::Seq,
    );
    let e = Mat::from_fn(r, 6, |k, l| f64::from(e32[(k, l)]));
    let mut e_dinv = Mat::<f64>::zeros(r, 6);
    matmul(
        e_dinv.as_mut(),
        Accum::Replace,
        e.as_ref(),
        dinv.as_ref(),
        1.0,
        Par::Seq,
    );
    let mut dinv_g = [0.0; 6];
    for (k, v) in dinv_g.iter_mut().enumerate() {
        *v = (0..6).map(|l| dinv[(k, l)] * g[l]).sum();
    }
    if dinv_g.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut system = rows.system();
    // H' = H − (E D⁻¹) Eᵀ, q' = q − (E D⁻¹) g.
    matmul(
        system.h.as_mut(),
        Accum::Add,
        e_dinv.as_ref(),
        e.transpose(),
        -1.0,
        Par::Seq,
    );
    for (k, qk) in system.q.iter_mut().enumerate() {
        *qk -= (0..6).map(|l| e_dinv[(k, l)] * g[l]).sum::<f64>();
    }
    Some((
        system,
        PoseBlock {
            centre,
            e_dinv,
            dinv_g,
        },
    ))
}

impl PoseBlock {
    /// The pose after the step that goes with the solved latent `z` (`[r]`).
    pub fn apply(&self, scan_from_model: &RigidTransform, z: &[f64]) -> RigidTransform {
        let mut xi = self.dinv_g;
        for (l, v) in xi.iter_mut().enumerate() {
            *v -= z
                .iter()
                .enumerate()
                .map(|(k, zk)| self.e_dinv[(k, l)] * zk)
                .sum::<f64>();
        }
        if xi.iter().any(|v| !v.is_finite()) {
            return *scan_from_model;
        }
        let omega = DVec3::new(xi[0], xi[1], xi[2]);
        let t = DVec3::new(xi[3], xi[4], xi[5]);
        let scale = (MAX_STEP.0 / omega.length().max(1e-12))
            .min(MAX_STEP.1 / t.length().max(1e-12))
            .min(1.0);
        let rotation = DQuat::from_scaled_axis(omega * scale);
        let translation = self.centre - rotation * self.centre + t * scale;
        *scan_from_model * RigidTransform::from_rotation_translation(rotation, translation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of a pure-translation problem: a flat patch offset by 2 mm along its normal
    /// with no code (rank-1 A of zeros) moves by exactly that offset.
    #[test]
    fn recovers_a_normal_offset() {
        let mut x = Vec::new();
        for i in 0..10 {
            for k in 0..10 {
                x.push(Vec3::new(i as f32, k as f32, 0.1 * ((i * k) % 3) as f32));
            }
        }
        // Normals tilted differently so that D is well conditioned.
        let normals: Vec<Vec3> = x
            .iter()
            .enumerate()
            .map(|(i, _)| {
                Vec3::new(
                    0.3 * ((i % 7) as f32 - 3.0) / 3.0,
                    0.3 * ((i % 5) as f32 - 2.0) / 2.0,
                    1.0,
                )
                .normalize()
            })
            .collect();
        let shift = DVec3::new(0.5, -0.3, 2.0);
        let rows = PlaneRows {
            rank: 1,
            vertices: (0..x.len()).collect(),
            sqrt_w: vec![1.0; x.len()],
            a: vec![0.0; x.len()],
            c: normals
                .iter()
                .map(|n| n.as_dvec3().dot(shift) as f32)
                .collect(),
        };
        let (_, block) = posed_system(&rows, &x, &normals).expect("a pose");
        let pose = block.apply(&RigidTransform::default(), &[0.0]);
        assert!((pose.translation - shift).length() < 1e-4, "{pose:?}");
        assert!(pose.rotation_angle_deg() < 1e-3);
    }
}
