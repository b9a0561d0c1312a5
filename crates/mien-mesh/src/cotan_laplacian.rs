//! Cotangent Laplacian (stiffness matrix) and lumped mass of a triangle mesh.
//!
//! Objective: the linear finite-element discretisation of the Laplace–Beltrami operator.
//!
//! Input: `n × 3` positions (mm) and `m × 3` triangles. Output:
//! * the **stiffness matrix** `C` (`n × n`, sparse, symmetric, f64, units of mm⁰):
//!   `C_ij = −½ (cot αᵢⱼ + cot βᵢⱼ)` for an edge `ij` with opposite angles `α`, `β`, and
//!   `C_ii = −Σⱼ C_ij`. **Sign convention: `C` is positive semi-definite**
//!   (`xᵀ C x = ∫ ‖∇x‖² ≥ 0`, `C · 1 = 0`);
//! * the **lumped (barycentric) mass** `M_ii = Σ_{t ∋ i} area(t) / 3` (mm²);
//! * on request, `L = −M⁻¹ C` ([`CotanLaplacian::laplace_beltrami`]), the negative
//!   semi-definite Laplace–Beltrami approximation (mm⁻²), i.e. `Δf ≈ L f`.
//!
//! Obtuse triangles have negative cotangents; that is correct and keeps `C` PSD.
//! Degenerate triangles: a triangle whose area is below `degenerate_area_ratio ·
//! (longest edge)²` contributes nothing (and is counted); for the remaining triangles
//! the three cotangents are **clamped by uniform rescaling** so that none exceeds
//! `max_abs_cotangent` in magnitude. Rescaling all three by the same positive factor
//! keeps the per-triangle matrix positive semi-definite (for a triangle,
//! `cot a · cot b + cot b · cot c + cot c · cot a = 1 > 0`), so `C` stays PSD and
//! finite — no NaN, ever.

use faer::sparse::{SparseColMat, Triplet};
use glam::{DVec3, Vec3};

use crate::MeshError;

/// Options of [`cotan_laplacian`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CotanOptions {
    /// Triangles with `area < ratio · longest_edge²` are treated as degenerate.
    pub degenerate_area_ratio: f64,
    /// Upper bound on `|cot|` (1e5 ≈ an angle of 0.0006°).
    pub max_abs_cotangent: f64,
}

impl Default for CotanOptions {
    fn default() -> Self {
        Self {
            degenerate_area_ratio: 1e-12,
            max_abs_cotangent: 1e5,
        }
    }
}

/// The operators of [`cotan_laplacian`].
#[derive(Debug, Clone)]
pub struct CotanLaplacian {
    /// `n × n` symmetric positive semi-definite stiffness matrix `C`.
    pub stiffness: SparseColMat<usize, f64>,
    /// `n` lumped barycentric vertex areas, mm² (0 for isolated vertices).
    pub mass: Vec<f64>,
    /// Triangles skipped as degenerate.
    pub degenerate_triangles: usize,
    /// Triangles whose cotangents were rescaled.
    pub clamped_triangles: usize,
}

/// Builds the stiffness matrix and lumped mass (see the module documentation).
pub fn cotan_laplacian(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    options: &CotanOptions,
) -> Result<CotanLaplacian, MeshError> {
    let n = positions.len();
    if n == 0 || triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    let mut triplets: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(triangles.len() * 12);
    let mut mass = vec![0.0_f64; n];
    let mut degenerate_triangles = 0;
    let mut clamped_triangles = 0;
    for (t, tri) in triangles.iter().enumerate() {
        let mut idx = [0usize; 3];
        let mut p = [DVec3::ZERO; 3];
        for k in 0..3 {
            let v = tri[k] as usize;
            let pos = positions.get(v).ok_or(MeshError::IndexOutOfRange {
                triangle: t,
                index: u64::from(tri[k]),
                vertex_count: n,
            })?;
            if !pos.is_finite() {
                return Err(MeshError::NonFinite {
                    what: "position",
                    index: v,
                });
            }
            idx[k] = v;
            p[k] = pos.as_dvec3();
        }
        if idx[0] == idx[1] || idx[1] == idx[2] || idx[0] == idx[2] {
            degenerate_triangles += 1;
            continue;
        }
        let double_area = (p[1] - p[0]).cross(p[2] - p[0]).length();
        let longest_sq = (p[1] - p[0])
            .length_squared()
            .max((p[2] - p[1]).length_squared())
            .max((p[0] - p[2]).length_squared());
        if double_area <= 2.0 * options.degenerate_area_ratio * longest_sq {
            degenerate_triangles += 1;
            continue;
        }
        // cot of the angle at corner k = (e1 · e2) / |e1 × e2| with e1, e2 the edges from k.
        let mut cot = [0.0_f64; 3];
        for k in 0..3 {
            let (a, b, c) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
            cot[k] = (b - a).dot(c - a) / double_area;
        }
        let largest = cot.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
        if largest > options.max_abs_cotangent {
            let f = options.max_abs_cotangent / largest;
            for c in &mut cot {
                *c *= f;
            }
            clamped_triangles += 1;
        }
        // The edge opposite corner k joins the other two corners.
        for k in 0..3 {
            let (i, j) = (idx[(k + 1) % 3], idx[(k + 2) % 3]);
            let w = 0.5 * cot[k];
            triplets.push(Triplet::new(i, j, -w));
            triplets.push(Triplet::new(j, i, -w));
            triplets.push(Triplet::new(i, i, w));
            triplets.push(Triplet::new(j, j, w));
        }
        let third = double_area / 6.0;
        for &v in &idx {
            mass[v] += third;
        }
    }
    let stiffness = SparseColMat::try_new_from_triplets(n, n, &triplets)
        .map_err(|e| MeshError::Invalid(format!("cannot assemble the cotangent matrix: {e:?}")))?;
    Ok(CotanLaplacian {
        stiffness,
        mass,
        degenerate_triangles,
        clamped_triangles,
    })
}

impl CotanLaplacian {
    /// Number of vertices (matrix size).
    pub fn vertex_count(&self) -> usize {
        self.mass.len()
    }

    /// `out = C · x` (allocation-free). Errors on length mismatch.
    pub fn apply_stiffness(&self, x: &[f64], out: &mut [f64]) -> Result<(), MeshError> {
        let n = self.vertex_count();
        if x.len() != n || out.len() != n {
            return Err(MeshError::LengthMismatch {
                what: "vector",
                len: x.len().min(out.len()),
                other: "Laplacian",
                other_len: n,
            });
        }
        out.fill(0.0);
        let c = self.stiffness.as_ref();
        for (j, &xj) in x.iter().enumerate() {
            let rows = c.symbolic().row_idx_of_col_raw(j);
            for (&i, &v) in rows.iter().zip(c.val_of_col(j)) {
                if let Some(o) = out.get_mut(i) {
                    *o += v * xj;
                }
            }
        }
        Ok(())
    }

    /// The diagonal lumped mass matrix `M` as a sparse matrix.
    pub fn mass_matrix(&self) -> Result<SparseColMat<usize, f64>, MeshError> {
        let n = self.vertex_count();
        let triplets: Vec<_> = self
            .mass
            .iter()
            .enumerate()
            .map(|(i, &m)| Triplet::new(i, i, m))
            .collect();
        SparseColMat::try_new_from_triplets(n, n, &triplets)
            .map_err(|e| MeshError::Invalid(format!("cannot assemble the mass matrix: {e:?}")))
    }

    /// `L = −M⁻¹ C`, the (negative semi-definite) Laplace–Beltrami matrix in mm⁻².
    /// Rows of vertices with zero mass (isolated or only degenerate triangles) are zero.
    pub fn laplace_beltrami(&self) -> Result<SparseColMat<usize, f64>, MeshError> {
        let n = self.vertex_count();
        let mut triplets = Vec::with_capacity(self.stiffness.compute_nnz());
        for t in self.stiffness.triplet_iter() {
            let m = self.mass[t.row];
            if m > 0.0 {
                triplets.push(Triplet::new(t.row, t.col, -*t.val / m));
            }
        }
        SparseColMat::try_new_from_triplets(n, n, &triplets)
            .map_err(|e| MeshError::Invalid(format!("cannot assemble the Laplacian: {e:?}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_triangle_values() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let l = cotan_laplacian(&p, &[[0, 1, 2]], &CotanOptions::default()).unwrap();
        // Angles: 90° at 0 (cot 0), 45° at 1 and 2 (cot 1).
        let get = |i: usize, j: usize| *l.stiffness.get(i, j).unwrap_or(&0.0);
        assert!((get(1, 2) - 0.0).abs() < 1e-12);
        assert!((get(0, 1) + 0.5).abs() < 1e-12);
        assert!((get(0, 0) - 1.0).abs() < 1e-12);
        assert!((l.mass.iter().sum::<f64>() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn degenerate_triangles_do_not_produce_nan() {
        let p = [
            Vec3::ZERO,
            Vec3::X,
            Vec3::X * 2.0,
            Vec3::new(1.0, 1e-7, 0.0),
            Vec3::Y,
        ];
        let tris = [[0, 1, 2], [0, 0, 1], [0, 2, 3], [0, 1, 4]];
        let l = cotan_laplacian(&p, &tris, &CotanOptions::default()).unwrap();
        assert!(l.stiffness.val().iter().all(|v| v.is_finite()));
        assert!(l.degenerate_triangles >= 2);
        assert!(l.clamped_triangles >= 1);
    }
}
