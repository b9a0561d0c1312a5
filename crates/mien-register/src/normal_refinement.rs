//! Geometric refinement of a registration along its vertex normals (thesis §4.2.2,
//! "Geometric refinement", eq. 4.8; also the "Final refinement" with a larger β).
//!
//! Objective: per-vertex scalar displacements `δ` (mm, along each vertex's **unit**
//! normal, **+ = outwards**, the direction of the normal) minimising
//!
//! `E(δ) = α Σ_j w_j (δ_j − r_j)² + β Σ_j (L δ)_j² + γ Σ_j δ_j²`
//!
//! where `r_j = n_j · (p_j − v_j)` (mm) is the signed normal offset of vertex `j`'s
//! correspondence `p_j` and `w_j ≥ 0` its weight (in `[0, 1]` in the pipeline; 0 for a
//! rejected correspondence — farther than 5 mm or normals deviating more than 45°). The
//! caller computes `r` and `w`. This is eq. 4.8: for a unit normal,
//! `|v + δ n − p|² = (δ − r)² + |p − v|² − r²`, and the last two terms do not depend
//! on `δ`.
//!
//! Laplacian scaling (a choice of ours: the thesis gives the cotangent discretisation but
//! not the scale of its β): `L = D⁻¹ C`, with `C` the cotangent stiffness matrix of the
//! **template** (`mien_mesh::cotan_laplacian`, PSD, Neumann boundary: its null space is
//! the constants of each connected component) and `D = diag(C)`. Then
//! `(L δ)_j = δ_j − Σ_k (c_jk / Σ_k c_jk) δ_k` is `δ_j` minus the cotangent-weighted mean
//! of its neighbours: in mm, independent of the mesh resolution's absolute size and of
//! the triangle areas, so that α and β are dimensionless and comparable (β = 1 weighs a
//! 1 mm deviation from the neighbours' mean like a 1 mm data misfit at α = 1). A vertex
//! with `D_j = 0` (isolated, or only in degenerate triangles) has a zero row.
//!
//! `γ` ([`NormalRefinementOptions::ridge`], default 1e-4, same unit as `α w`) is a tiny
//! ridge that makes the system positive definite: a connected component without any
//! weighted vertex gets `δ = 0` instead of an undetermined constant.
//!
//! Solver: the normal equations `(α W + β LᵀL + γ I) δ = α W r` are sparse symmetric
//! positive definite. The sparsity pattern of `LᵀL + I` (two-ring neighbourhoods) is
//! fixed by the template, so the fill-reducing ordering (AMD) and the symbolic Cholesky
//! factorisation are computed once in [`NormalRefinement::new`]; each
//! [`NormalRefinement::solve`] only refills the values, runs faer's numeric sparse
//! Cholesky and two triangular solves, single-threaded, without allocating.
//! On the shipped template (9409 vertices, 18 461 triangles) the factor has 0.94 M
//! non-zeros (≈ 112 M multiply-adds, supernodal); one solve takes ≈ 9–14 ms of CPU time
//! on one core (benches/normal_refinement.rs), independent of the data. A Jacobi-
//! preconditioned CG was measured as an alternative: faster (3–8 ms) only when most
//! vertices are weighted and β ≈ 1, but 30–400 ms with a contiguous unweighted region
//! or a larger β (the final refinement), where the smoothing has to travel far.
//!
//! Input shapes: `n` template positions (mm) and `m` triangles; per solve `n` residuals
//! (mm), `n` weights, `n` outputs (mm).

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Par, Side};
use glam::Vec3;
use mien_mesh::{CotanOptions, cotan_laplacian};
use std::sync::Arc;

use crate::RegisterError;

/// Options of [`NormalRefinement::with_options`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalRefinementOptions {
    /// `γ`: ridge on `δ` (must be > 0), in the unit of `α w` (dimensionless).
    pub ridge: f64,
    /// How the cotangent matrix treats degenerate triangles.
    pub cotan: CotanOptions,
}

impl Default for NormalRefinementOptions {
    fn default() -> Self {
        Self {
            ridge: 1e-4,
            cotan: CotanOptions::default(),
        }
    }
}

/// The eq. 4.8 solver for one template topology (see the module documentation).
///
/// Cloning shares the symbolic factorisation (cheap) and gives the clone its own
/// numeric buffers, e.g. one per worker thread.
pub struct NormalRefinement {
    n: usize,
    options: NormalRefinementOptions,
    /// `L = D⁻¹ C` by rows (CSR; `C` is symmetric so its columns are its rows).
    lap_ptr: Vec<usize>,
    lap_col: Vec<usize>,
    lap_val: Vec<f64>,
    /// Lower triangle of the system matrix, pattern of `LᵀL + I`; values refilled per solve.
    system: SparseColMat<usize, f64>,
    /// Values of `LᵀL` in the pattern of `system`.
    ltl: Vec<f64>,
    /// Index of the diagonal entry of each column in `system`'s values.
    diag: Vec<usize>,
    symbolic: Arc<SymbolicCholesky<usize>>,
    factor: Vec<f64>,
    scratch_req: StackReq,
    scratch: MemBuffer,
    rhs: Mat<f64>,
}

impl std::fmt::Debug for NormalRefinement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NormalRefinement")
            .field("vertices", &self.n)
            .field("options", &self.options)
            .field("system_nnz_lower", &self.ltl.len())
            .field("factor_len", &self.factor.len())
            .finish_non_exhaustive()
    }
}

impl Clone for NormalRefinement {
    fn clone(&self) -> Self {
        Self {
            n: self.n,
            options: self.options,
            lap_ptr: self.lap_ptr.clone(),
            lap_col: self.lap_col.clone(),
            lap_val: self.lap_val.clone(),
            system: self.system.clone(),
            ltl: self.ltl.clone(),
            diag: self.diag.clone(),
            symbolic: Arc::clone(&self.symbolic),
            factor: self.factor.clone(),
            scratch_req: self.scratch_req,
            scratch: MemBuffer::new(self.scratch_req),
            rhs: self.rhs.clone(),
        }
    }
}

fn invalid(message: impl Into<String>) -> RegisterError {
    RegisterError::Invalid(message.into())
}

impl NormalRefinement {
    /// Builds `L` from the template (`positions` in mm, counter-clockwise triangles) and
    /// the symbolic factorisation, with the default options.
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Self, RegisterError> {
        Self::with_options(positions, triangles, &NormalRefinementOptions::default())
    }

    /// [`NormalRefinement::new`] with explicit options.
    pub fn with_options(
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        options: &NormalRefinementOptions,
    ) -> Result<Self, RegisterError> {
        if !(options.ridge.is_finite() && options.ridge > 0.0) {
            return Err(invalid(format!(
                "normal refinement: the ridge must be a positive number (got {})",
                options.ridge
            )));
        }
        let n = positions.len();
        let cotan = cotan_laplacian(positions, triangles, &options.cotan)?;
        let c = cotan.stiffness.as_ref();

        // Rows of L = D⁻¹ C (C symmetric: row j = column j).
        let mut lap_ptr = Vec::with_capacity(n + 1);
        let mut lap_col = Vec::with_capacity(c.compute_nnz());
        let mut lap_val = Vec::with_capacity(c.compute_nnz());
        lap_ptr.push(0);
        for j in 0..n {
            let rows = c.symbolic().row_idx_of_col_raw(j);
            let vals = c.val_of_col(j);
            let d = rows
                .iter()
                .zip(vals)
                .find(|&(&i, _)| i == j)
                .map_or(0.0, |(_, &v)| v);
            if d > 0.0 && d.is_finite() {
                for (&i, &v) in rows.iter().zip(vals) {
                    if v != 0.0 {
                        lap_col.push(i);
                        lap_val.push(v / d);
                    }
                }
            }
            lap_ptr.push(lap_col.len());
        }

        // Lower triangle of LᵀL: (LᵀL)_ab = Σ_j L_ja L_jb, plus an explicit diagonal.
        let mut triplets: Vec<Triplet<usize, usize, f64>> = Vec::new();
        for j in 0..n {
            let (Some(&s), Some(&e)) = (lap_ptr.get(j), lap_ptr.get(j + 1)) else {
                continue;
            };
            let (cols, vals) = (&lap_col[s..e], &lap_val[s..e]);
            for (&a, &la) in cols.iter().zip(vals) {
                for (&b, &lb) in cols.iter().zip(vals) {
                    if a >= b {
                        triplets.push(Triplet::new(a, b, la * lb));
                    }
                }
            }
        }
        triplets.extend((0..n).map(|j| Triplet::new(j, j, 0.0)));
        let system = SparseColMat::try_new_from_triplets(n, n, &triplets)
            .map_err(|e| invalid(format!("normal refinement: cannot assemble LᵀL: {e:?}")))?;
        drop(triplets);
        let ltl = system.val().to_vec();
        let mut diag = Vec::with_capacity(n);
        {
            let s = system.symbolic();
            for j in 0..n {
                let start = s.col_ptr().get(j).copied().unwrap_or(0);
                let pos = s
                    .row_idx_of_col_raw(j)
                    .iter()
                    .position(|&i| i == j)
                    .ok_or_else(|| invalid("normal refinement: missing diagonal entry"))?;
                diag.push(start + pos);
            }
        }

        let symbolic = factorize_symbolic_cholesky(
            system.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| {
            invalid(format!(
                "normal refinement: symbolic Cholesky failed: {e:?}"
            ))
        })?;
        let scratch_req = symbolic
            .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let scratch = MemBuffer::try_new(scratch_req)
            .map_err(|_| invalid("normal refinement: out of memory for the factorisation"))?;
        let factor = vec![0.0; symbolic.len_val()];
        Ok(Self {
            n,
            options: *options,
            lap_ptr,
            lap_col,
            lap_val,
            system,
            ltl,
            diag,
            symbolic: Arc::new(symbolic),
            factor,
            scratch_req,
            scratch,
            rhs: Mat::zeros(n, 1),
        })
    }

    /// Number of template vertices `n`.
    pub fn vertex_count(&self) -> usize {
        self.n
    }

    /// The options it was built with.
    pub fn options(&self) -> &NormalRefinementOptions {
        &self.options
    }

    /// Number of non-zeros of the Cholesky factor (a size/cost indicator).
    pub fn factor_nnz(&self) -> usize {
        self.factor.len()
    }

    /// Solves eq. 4.8 into `out` (`δ`, mm along the unit normals, + outwards).
    ///
    /// `residual` (`r`, mm) and `weights` (`w`) have one entry per vertex; a vertex of
    /// weight 0 ignores its residual (which may be NaN). Errors on length mismatch, a
    /// negative or non-finite weight, a non-finite residual of positive weight, or a
    /// negative or non-finite `alpha` / `beta`.
    pub fn solve(
        &mut self,
        residual: &[f32],
        weights: &[f32],
        alpha: f64,
        beta: f64,
        out: &mut [f32],
    ) -> Result<(), RegisterError> {
        let n = self.n;
        if residual.len() != n || weights.len() != n || out.len() != n {
            return Err(invalid(format!(
                "normal refinement: {} residuals, {} weights and {} outputs for {n} vertices",
                residual.len(),
                weights.len(),
                out.len()
            )));
        }
        if !(alpha.is_finite() && alpha >= 0.0 && beta.is_finite() && beta >= 0.0) {
            return Err(invalid(format!(
                "normal refinement: α = {alpha} and β = {beta} must be finite and ≥ 0"
            )));
        }
        let gamma = self.options.ridge;
        {
            let values = self.system.val_mut();
            for (v, &b) in values.iter_mut().zip(&self.ltl) {
                *v = beta * b;
            }
            let mut rhs = self.rhs.as_mut().col_mut(0);
            for j in 0..n {
                let w = weights.get(j).copied().unwrap_or(0.0);
                if !(w.is_finite() && w >= 0.0) {
                    return Err(invalid(format!(
                        "normal refinement: weight {w} of vertex {j} is not finite and ≥ 0"
                    )));
                }
                let aw = alpha * f64::from(w);
                let mut b = 0.0;
                if aw > 0.0 {
                    let r = residual.get(j).copied().unwrap_or(f32::NAN);
                    if !r.is_finite() {
                        return Err(invalid(format!(
                            "normal refinement: residual {r} of vertex {j} (weight {w}) is not finite"
                        )));
                    }
                    b = aw * f64::from(r);
                }
                rhs[j] = b;
                if let Some(&p) = self.diag.get(j)
                    && let Some(v) = values.get_mut(p)
                {
                    *v += aw + gamma;
                }
            }
        }
        let stack = MemStack::new(&mut self.scratch);
        let llt = self
            .symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.factor,
                self.system.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                stack,
                Default::default(),
            )
            .map_err(|e| invalid(format!("normal refinement: Cholesky failed: {e:?}")))?;
        llt.solve_in_place_with_conj(Conj::No, self.rhs.as_mut(), Par::Seq, stack);
        let x = self.rhs.as_ref().col(0);
        for (j, o) in out.iter_mut().enumerate() {
            *o = x[j] as f32;
        }
        Ok(())
    }

    /// `out = L δ` (mm): each vertex's displacement minus the cotangent-weighted mean of
    /// its neighbours'. Errors on length mismatch.
    pub fn apply_laplacian(&self, delta: &[f32], out: &mut [f32]) -> Result<(), RegisterError> {
        if delta.len() != self.n || out.len() != self.n {
            return Err(invalid(format!(
                "normal refinement: {} / {} values for {} vertices",
                delta.len(),
                out.len(),
                self.n
            )));
        }
        for (j, o) in out.iter_mut().enumerate() {
            let (s, e) = (
                self.lap_ptr.get(j).copied().unwrap_or(0),
                self.lap_ptr.get(j + 1).copied().unwrap_or(0),
            );
            let mut sum = 0.0_f64;
            for (&k, &l) in self.lap_col[s..e].iter().zip(&self.lap_val[s..e]) {
                sum += l * f64::from(delta.get(k).copied().unwrap_or(0.0));
            }
            *o = sum as f32;
        }
        Ok(())
    }

    /// `Σ_j (L δ)_j²` (mm²), the smoothness term of eq. 4.8 without β.
    pub fn smoothness_energy(&self, delta: &[f32]) -> Result<f64, RegisterError> {
        let mut l = vec![0.0_f32; self.n];
        self.apply_laplacian(delta, &mut l)?;
        Ok(l.iter().map(|&v| f64::from(v) * f64::from(v)).sum())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mien_mesh::procedural::face_like;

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

    fn face(resolution: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let m = face_like(resolution);
        (m.positions, m.triangles)
    }

    /// Vertices on an edge used by a single triangle (and their one-ring).
    fn boundary_vertices(n: usize, triangles: &[[u32; 3]]) -> Vec<bool> {
        let mut edges = std::collections::HashMap::new();
        for tri in triangles {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        let mut on = vec![false; n];
        for (&(a, b), &count) in &edges {
            if count == 1 {
                on[a as usize] = true;
                on[b as usize] = true;
            }
        }
        let mut ring = on.clone();
        for tri in triangles {
            if tri.iter().any(|&v| on[v as usize]) {
                for &v in tri {
                    ring[v as usize] = true;
                }
            }
        }
        ring
    }

    /// Energy of eq. 4.8 (with the ridge), computed independently of the solver.
    fn energy(
        nr: &NormalRefinement,
        delta: &[f32],
        r: &[f32],
        w: &[f32],
        alpha: f64,
        beta: f64,
    ) -> f64 {
        let data: f64 = (0..delta.len())
            .filter(|&j| w[j] > 0.0)
            .map(|j| f64::from(w[j]) * f64::from(delta[j] - r[j]).powi(2))
            .sum();
        let ridge: f64 = delta.iter().map(|&d| f64::from(d).powi(2)).sum();
        alpha * data + beta * nr.smoothness_energy(delta).unwrap() + nr.options.ridge * ridge
    }

    #[test]
    fn laplacian_of_constants_is_zero_and_rows_are_centred() {
        let (p, t) = face(12);
        let nr = NormalRefinement::new(&p, &t).unwrap();
        let ones = vec![2.5_f32; p.len()];
        let mut out = vec![1.0_f32; p.len()];
        nr.apply_laplacian(&ones, &mut out).unwrap();
        assert!(out.iter().all(|v| v.abs() < 1e-5));
        // (L e_j)_j = 1: the diagonal of L is one.
        let mut e = vec![0.0_f32; p.len()];
        e[40] = 1.0;
        nr.apply_laplacian(&e, &mut out).unwrap();
        assert!((out[40] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn constant_offset_is_reproduced() {
        let (p, t) = face(16);
        let mut nr = NormalRefinement::new(&p, &t).unwrap();
        let n = p.len();
        let r = vec![1.5_f32; n];
        let w = vec![1.0_f32; n];
        let mut d = vec![0.0_f32; n];
        nr.solve(&r, &w, 0.9, 1.0, &mut d).unwrap();
        // Exact answer: δ = α c / (α + γ).
        let expected = 1.5 * 0.9 / (0.9 + 1e-4);
        for &v in &d {
            assert!((f64::from(v) - expected).abs() < 1e-5, "{v}");
        }
    }

    #[test]
    fn solution_minimises_the_energy() {
        let (p, t) = face(14);
        let mut nr = NormalRefinement::new(&p, &t).unwrap();
        let n = p.len();
        let r: Vec<f32> = noise(3, n).iter().map(|v| 2.0 * v).collect();
        let w: Vec<f32> = noise(4, n).iter().map(|v| 0.5 * (v + 1.0)).collect();
        let (alpha, beta) = (0.9, 2.0);
        let mut d = vec![0.0_f32; n];
        nr.solve(&r, &w, alpha, beta, &mut d).unwrap();
        let e0 = energy(&nr, &d, &r, &w, alpha, beta);
        // Any perturbation increases the energy (the gradient is zero at δ).
        for (seed, scale) in [(5, 1e-2_f32), (6, 1e-1), (7, 1.0)] {
            let pert = noise(seed, n);
            let moved: Vec<f32> = d.iter().zip(&pert).map(|(a, b)| a + scale * b).collect();
            assert!(energy(&nr, &moved, &r, &w, alpha, beta) > e0);
        }
        let mut single = d.clone();
        single[100] += 0.01;
        assert!(energy(&nr, &single, &r, &w, alpha, beta) > e0);
    }

    #[test]
    fn half_weights_give_a_smooth_bounded_result() {
        let (p, t) = face(20);
        let mut nr = NormalRefinement::new(&p, &t).unwrap();
        let n = p.len();
        let raw = noise(11, n);
        let mut r: Vec<f32> = p
            .iter()
            .zip(&raw)
            .map(|(q, e)| 2.0 * (q.x / 40.0).sin() + 0.5 * e)
            .collect();
        // Every other vertex (a random half) is rejected, its residual NaN.
        let mask = noise(12, n);
        let w: Vec<f32> = mask
            .iter()
            .map(|&m| if m > 0.0 { 1.0 } else { 0.0 })
            .collect();
        for j in 0..n {
            if w[j] == 0.0 {
                r[j] = f32::NAN;
            }
        }
        let max_r = (0..n)
            .filter(|&j| w[j] > 0.0)
            .map(|j| r[j].abs())
            .fold(0.0_f32, f32::max);
        let mut d = vec![0.0_f32; n];
        nr.solve(&r, &w, 0.9, 1.0, &mut d).unwrap();
        assert!(d.iter().all(|v| v.is_finite()));
        // A squared-Laplacian energy has no maximum principle: near the mesh boundary
        // (free, Neumann) and where obtuse triangles give negative cotangent weights the
        // solution may overshoot slightly; in the interior it stays within the data.
        let boundary = boundary_vertices(n, &t);
        for j in 0..n {
            let bound = if boundary[j] { 1.1 * max_r } else { max_r };
            assert!(d[j].abs() <= bound, "vertex {j}: |{}| > {bound}", d[j]);
        }
        // Smoother than the data it follows (the residual with the gaps filled by 0).
        // Smoother than the noisy signal sampled everywhere, let alone with the gaps.
        let full: Vec<f32> = p
            .iter()
            .zip(&raw)
            .map(|(q, e)| 2.0 * (q.x / 40.0).sin() + 0.5 * e)
            .collect();
        let filled: Vec<f32> = r
            .iter()
            .map(|&v| if v.is_nan() { 0.0 } else { v })
            .collect();
        let smooth = nr.smoothness_energy(&d).unwrap();
        let noisy = nr.smoothness_energy(&full).unwrap();
        let gappy = nr.smoothness_energy(&filled).unwrap();
        assert!(
            smooth < 0.1 * noisy && noisy < gappy,
            "{smooth} vs {noisy}, {gappy}"
        );
        // And it still follows the smooth part of the signal.
        let err: f64 = (0..n)
            .map(|j| f64::from(d[j] - 2.0 * (p[j].x / 40.0).sin()).powi(2))
            .sum::<f64>()
            / n as f64;
        assert!(err.sqrt() < 0.3, "rms {}", err.sqrt());
    }

    #[test]
    fn larger_beta_is_smoother() {
        let (p, t) = face(16);
        let mut nr = NormalRefinement::new(&p, &t).unwrap();
        let n = p.len();
        let r = noise(21, n);
        let w = vec![1.0_f32; n];
        let mut last = f64::INFINITY;
        let mut d = vec![0.0_f32; n];
        for beta in [0.0, 0.1, 1.0, 10.0, 100.0] {
            nr.solve(&r, &w, 1.0, beta, &mut d).unwrap();
            let s = nr.smoothness_energy(&d).unwrap();
            assert!(s < last, "β = {beta}: {s} ≥ {last}");
            last = s;
        }
        // β = 0: the data term alone, δ = α r / (α + γ).
        nr.solve(&r, &w, 1.0, 0.0, &mut d).unwrap();
        for (a, b) in d.iter().zip(&r) {
            assert!((a - b / (1.0 + 1e-4) as f32).abs() < 1e-5);
        }
    }

    #[test]
    fn zero_weights_give_zero() {
        let (p, t) = face(10);
        let mut nr = NormalRefinement::new(&p, &t).unwrap();
        let n = p.len();
        let r = vec![f32::NAN; n];
        let w = vec![0.0_f32; n];
        let mut d = vec![7.0_f32; n];
        nr.solve(&r, &w, 0.9, 1.0, &mut d).unwrap();
        assert!(d.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn invalid_inputs_are_refused() {
        let (p, t) = face(6);
        let mut nr = NormalRefinement::new(&p, &t).unwrap();
        let n = nr.vertex_count();
        assert_eq!(n, p.len());
        let ok = vec![1.0_f32; n];
        let mut d = vec![0.0_f32; n];
        assert!(nr.solve(&ok[1..], &ok, 1.0, 1.0, &mut d).is_err());
        assert!(nr.solve(&ok, &ok[1..], 1.0, 1.0, &mut d).is_err());
        assert!(nr.solve(&ok, &ok, 1.0, 1.0, &mut d[1..]).is_err());
        let mut bad = ok.clone();
        bad[3] = -0.5;
        assert!(nr.solve(&ok, &bad, 1.0, 1.0, &mut d).is_err());
        bad[3] = f32::INFINITY;
        assert!(nr.solve(&ok, &bad, 1.0, 1.0, &mut d).is_err());
        let mut nan_r = ok.clone();
        nan_r[2] = f32::NAN;
        assert!(nr.solve(&nan_r, &ok, 1.0, 1.0, &mut d).is_err());
        assert!(nr.solve(&ok, &ok, -1.0, 1.0, &mut d).is_err());
        assert!(nr.solve(&ok, &ok, 1.0, f64::NAN, &mut d).is_err());
        assert!(nr.solve(&ok, &ok, 1.0, 1.0, &mut d).is_ok());
        assert!(NormalRefinement::new(&[], &[]).is_err());
        assert!(NormalRefinement::new(&p, &[[0, 1, n as u32]]).is_err());
        let zero_ridge = NormalRefinementOptions {
            ridge: 0.0,
            ..Default::default()
        };
        assert!(NormalRefinement::with_options(&p, &t, &zero_ridge).is_err());
    }

    #[test]
    fn component_without_weights_stays_put() {
        let (mut p, mut t) = face(8);
        let first = p.len();
        let (p2, t2) = face(8);
        p.extend(p2.iter().map(|q| *q + Vec3::new(500.0, 0.0, 0.0)));
        t.extend(t2.iter().map(|tri| tri.map(|i| i + first as u32)));
        // An isolated vertex, in no triangle.
        p.push(Vec3::new(0.0, 0.0, 900.0));
        let n = p.len();
        let mut nr = NormalRefinement::new(&p, &t).unwrap();
        let r: Vec<f32> = (0..n)
            .map(|j| if j < first { 2.0 } else { f32::NAN })
            .collect();
        let w: Vec<f32> = (0..n).map(|j| if j < first { 1.0 } else { 0.0 }).collect();
        let mut d = vec![0.0_f32; n];
        nr.solve(&r, &w, 1.0, 1.0, &mut d).unwrap();
        for (j, &v) in d.iter().enumerate() {
            if j < first {
                assert!((v - 2.0).abs() < 1e-3, "{j}: {v}");
            } else {
                assert!(v.abs() < 1e-6, "{j}: {v}");
            }
        }
        // The isolated vertex follows its own data when it has a weight.
        let mut w2 = w.clone();
        let mut r2 = r.clone();
        w2[n - 1] = 1.0;
        r2[n - 1] = -3.0;
        nr.solve(&r2, &w2, 1.0, 1.0, &mut d).unwrap();
        assert!((d[n - 1] + 3.0).abs() < 1e-3);
    }

    #[test]
    fn repeated_solves_and_clones_agree() {
        let (p, t) = face(12);
        let mut nr = NormalRefinement::new(&p, &t).unwrap();
        let n = p.len();
        let r = noise(31, n);
        let w: Vec<f32> = noise(32, n).iter().map(|v| v.abs()).collect();
        let mut a = vec![0.0_f32; n];
        nr.solve(&r, &w, 0.9, 1.0, &mut a).unwrap();
        let mut other = vec![0.0_f32; n];
        nr.solve(&noise(33, n), &vec![1.0; n], 0.5, 5.0, &mut other)
            .unwrap();
        let mut clone = nr.clone();
        let mut b = vec![0.0_f32; n];
        clone.solve(&r, &w, 0.9, 1.0, &mut b).unwrap();
        assert_eq!(a, b);
        nr.solve(&r, &w, 0.9, 1.0, &mut b).unwrap();
        assert_eq!(a, b);
    }
}
