//! The multilinear model as registration needs it: decoding, and the least-squares
//! projections of a mesh onto the expression code (identity fixed) and onto the identity
//! code (expression codes fixed), eq. 4.1/4.3–4.5.
//!
//! Model: `x = x̄ + U (C ×2 a_id ×3 a_exp)`, `x` the `3 n` coordinates (mm, model frame:
//! +y up, +z out of the face), U `[3 n, r]`, C `[r, 1 + I, 1 + J]` with constant terms
//! (`a_id = [1, w_id]`, `a_exp = [1, w_exp]`) or `[r, I, J]` without (`a = w`).
//!
//! Projections are point-to-plane over the fit region S (the bundle's evaluation region,
//! the narrow face): a target gives each vertex `j` of the current mesh a unit normal
//! `n_j` and a target point `p_j`, and the codes minimise `Σ_j w_j (n_jᵀ (x_j − p_j))²`.
//! Only the normal component is penalised, so vertices may slide along the surface to
//! where the model puts them (a point-to-point target would freeze the tangential error
//! of the initialisation). With `a_j = n_jᵀ U_j` (`1 × r`) and `c_j = n_jᵀ (p_j − x̄_j)`
//! the objective is `zᵀ H z − 2 zᵀ q + const`, `H = Σ w a aᵀ`, `q = Σ w a c`
//! ([`ProjectionSystem`]), so every solve is `r`-dimensional whatever the number of
//! vertices. Codes carry a ridge towards the prior mean, in prior σ units (mm² per σ²).

use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::{Accum, ColRef, Mat, MatRef, Par, Side};
use glam::Vec3;
use mien_mesh::heightmap::HeightmapSpec;
use mien_mesh::vertex_normals;
use mien_model::Bundle;

use crate::RegisterError;

/// A bundle's model prepared for registration.
#[derive(Debug, Clone)]
pub struct FaceModel {
    pub bundle_id: String,
    pub vertex_count: usize,
    pub triangles: Vec<[u32; 3]>,
    /// Vertices `0..region_count` are the fit region (the narrow face).
    pub region_count: usize,
    /// The 68 landmark vertices (Multi-PIE order).
    pub landmarks: Vec<usize>,
    /// Encoder input window.
    pub heightmap: HeightmapSpec,
    /// `[I, J]` code dims (identity, expression).
    pub dims: [usize; 2],
    pub id_mean: Vec<f64>,
    pub id_std: Vec<f64>,
    pub exp_mean: Vec<f64>,
    pub exp_std: Vec<f64>,
    /// The prior-mean face (identity mean, expression mean), model frame, mm.
    pub mean_face: Vec<Vec3>,
    rank: usize,
    constant: usize,
    mean: Vec<f64>,
    /// U `[3 n, r]`, row-major (a vertex's three rows are contiguous); f32 as stored in
    /// the bundle, which halves the memory every decode streams through.
    basis: Vec<f32>,
    /// C, `[r, mi, mj]` row-major.
    core: Vec<f32>,
}

/// The normal equations of a point-to-plane projection: `zᵀ H z − 2 zᵀ q`.
#[derive(Debug, Clone)]
pub struct ProjectionSystem {
    /// `H = Σ_j w_j a_j a_jᵀ`, `r × r`.
    pub h: Mat<f64>,
    /// `q = Σ_j w_j a_j c_j`, `[r]`.
    pub q: Vec<f64>,
}

/// The weighted rows of a point-to-plane least-squares problem `Σ_j (√w_j (a_j z − c_j))²`.
#[derive(Debug, Clone)]
pub struct PlaneRows {
    pub(crate) rank: usize,
    /// The mesh vertex of each row.
    pub vertices: Vec<usize>,
    /// `√w_j` of each row.
    pub sqrt_w: Vec<f32>,
    /// `√w_j a_j`, `[rows, r]` row-major.
    pub a: Vec<f32>,
    /// `√w_j c_j`, `[rows]`.
    pub c: Vec<f32>,
}

impl PlaneRows {
    /// The rows as a `[rows, r]` matrix.
    pub fn matrix(&self) -> MatRef<'_, f32> {
        MatRef::from_row_major_slice(&self.a, self.vertices.len(), self.rank)
    }

    /// The normal equations `H = AᵀA`, `q = Aᵀc` (f32 products, f64 result).
    pub fn system(&self) -> ProjectionSystem {
        let r = self.rank;
        let a = self.matrix();
        let mut h = Mat::<f32>::zeros(r, r);
        matmul(h.as_mut(), Accum::Replace, a.transpose(), a, 1.0, Par::Seq);
        let mut q = Mat::<f32>::zeros(r, 1);
        matmul(
            q.as_mut(),
            Accum::Replace,
            a.transpose(),
            ColRef::from_slice(&self.c).as_mat(),
            1.0,
            Par::Seq,
        );
        ProjectionSystem {
            h: Mat::from_fn(r, r, |i, k| f64::from(h[(i, k)])),
            q: (0..r).map(|k| f64::from(q[(k, 0)])).collect(),
        }
    }
}

fn bundle_err(bundle: &Bundle, reason: impl Into<String>) -> RegisterError {
    RegisterError::Bundle {
        bundle: bundle.manifest().id.clone(),
        reason: reason.into(),
    }
}

impl FaceModel {
    /// Reads the native multilinear tensors, template, landmarks and priors of `bundle`.
    pub fn new(bundle: &Bundle) -> Result<FaceModel, RegisterError> {
        let m = bundle.manifest();
        let native = bundle
            .native()
            .ok_or_else(|| bundle_err(bundle, "it has no native multilinear tensors"))?;
        let heightmap = bundle
            .heightmap_spec()
            .ok_or_else(|| bundle_err(bundle, "it declares no heightmap (encoder input)"))?;
        if m.factors.len() != 2 {
            return Err(bundle_err(
                bundle,
                "it needs exactly two factors (identity, expression)",
            ));
        }
        let n = native.vertex_count();
        let landmarks: Vec<usize> = m.template.landmarks.iter().map(|&l| l as usize).collect();
        if landmarks.len() != 68 || landmarks.iter().any(|&l| l >= n) {
            return Err(bundle_err(bundle, "it needs 68 template landmarks"));
        }
        let region_count = m
            .template
            .evaluation_region
            .as_ref()
            .map_or(n, |r| r.vertex_count.min(n));
        let rank = native.rank();
        let dims = native.dims();
        let constant = usize::from(native.constant_terms());
        let rows: Vec<usize> = (0..3 * n).collect();
        let basis = native.basis_rows_f32(&rows)?;
        let mean: Vec<f64> = native.mean().iter().map(|&v| f64::from(v)).collect();
        let core: Vec<f32> = native.core().to_vec();
        let prior = |k: usize| -> (Vec<f64>, Vec<f64>) {
            let p = &m.factors[k].prior;
            (
                p.mean.iter().map(|&v| f64::from(v)).collect(),
                p.std.iter().map(|&v| f64::from(v).max(1e-6)).collect(),
            )
        };
        let (id_mean, id_std) = prior(0);
        let (exp_mean, exp_std) = prior(1);
        let mut model = FaceModel {
            bundle_id: m.id.clone(),
            vertex_count: n,
            triangles: bundle.template().triangles.clone(),
            region_count,
            landmarks,
            heightmap,
            dims,
            id_mean,
            id_std,
            exp_mean,
            exp_std,
            mean_face: Vec::new(),
            rank,
            constant,
            mean,
            basis,
            core,
        };
        let (w, b) = (model.id_mean.clone(), model.exp_mean.clone());
        model.mean_face = model.decode(&w, &b);
        Ok(model)
    }

    pub fn rank(&self) -> usize {
        self.rank
    }

    fn modes(&self) -> (usize, usize) {
        (self.dims[0] + self.constant, self.dims[1] + self.constant)
    }

    fn mode_vector(&self, code: &[f64]) -> Vec<f64> {
        let mut a = Vec::with_capacity(code.len() + self.constant);
        if self.constant == 1 {
            a.push(1.0);
        }
        a.extend_from_slice(code);
        a
    }

    /// `z = C ×2 a_id ×3 a_exp`, `[r]`.
    pub fn latent(&self, w_id: &[f64], w_exp: &[f64]) -> Vec<f64> {
        let mi = self.modes().0;
        let ai = self.mode_vector(w_id);
        let n = self.core_times_expression(&self.mode_vector(w_exp));
        n.chunks_exact(mi)
            .map(|row| row.iter().zip(&ai).map(|(a, b)| a * b).sum())
            .collect()
    }

    /// `N = C ×3 a_exp`, `[r, mi]` row-major (one SIMD f32 matrix–vector product over
    /// the f32 core: the core is streamed once per frame and round).
    fn core_times_expression(&self, aj: &[f64]) -> Vec<f64> {
        let (mi, mj) = self.modes();
        let c = MatRef::from_row_major_slice(&self.core, self.rank * mi, mj);
        let aj: Vec<f32> = aj.iter().map(|&v| v as f32).collect();
        let mut n = Mat::<f32>::zeros(self.rank * mi, 1);
        matmul(
            n.as_mut(),
            Accum::Replace,
            c,
            ColRef::from_slice(&aj).as_mat(),
            1.0,
            Par::Seq,
        );
        (0..self.rank * mi).map(|i| f64::from(n[(i, 0)])).collect()
    }

    /// `M = C ×2 a_id`, `[r, mj]` row-major (contiguous axpys over each core slab).
    fn core_times_identity(&self, ai: &[f64]) -> Vec<f64> {
        let (mi, mj) = self.modes();
        let mut m = vec![0.0_f32; self.rank * mj];
        for (k, out) in m.chunks_exact_mut(mj).enumerate() {
            let slab = &self.core[k * mi * mj..(k + 1) * mi * mj];
            for (row, &a) in slab.chunks_exact(mj).zip(ai) {
                let a = a as f32;
                for (o, c) in out.iter_mut().zip(row) {
                    *o += a * c;
                }
            }
        }
        m.into_iter().map(f64::from).collect()
    }

    /// The mesh of latent `z`, model frame, mm: one f32 matrix–vector product `U z`
    /// (SIMD, about 1e-4 mm from the f64 sum) plus the mean.
    pub fn decode_latent(&self, z: &[f64]) -> Vec<Vec3> {
        let (rows, r) = (3 * self.vertex_count, self.rank);
        let zf: Vec<f32> = z.iter().map(|&v| v as f32).collect();
        let u = MatRef::from_row_major_slice(&self.basis, rows, r);
        let mut y = Mat::<f32>::zeros(rows, 1);
        matmul(
            y.as_mut(),
            Accum::Replace,
            u,
            ColRef::from_slice(&zf).as_mat(),
            1.0,
            Par::Seq,
        );
        let coordinate = |i: usize| (self.mean[i] + f64::from(y[(i, 0)])) as f32;
        (0..self.vertex_count)
            .map(|v| {
                Vec3::new(
                    coordinate(3 * v),
                    coordinate(3 * v + 1),
                    coordinate(3 * v + 2),
                )
            })
            .collect()
    }

    /// The mesh of the codes, model frame, mm.
    pub fn decode(&self, w_id: &[f64], w_exp: &[f64]) -> Vec<Vec3> {
        self.decode_latent(&self.latent(w_id, w_exp))
    }

    /// Unit vertex normals of a mesh in template topology.
    pub fn normals(&self, positions: &[Vec3]) -> Result<Vec<Vec3>, RegisterError> {
        Ok(vertex_normals(positions, &self.triangles)?)
    }

    /// The point-to-plane system of targets `p_j = x_j + δ_j n_j` (mm, model frame) for
    /// the current mesh `x` with unit normals `n`, offsets `δ` and weights `w` (0 skips a
    /// vertex) given for `vertices` (`offsets[i]`, `weights[i]` belong to `vertices[i]`).
    pub fn point_to_plane_system(
        &self,
        x: &[Vec3],
        normals: &[Vec3],
        vertices: &[usize],
        offsets: &[f32],
        weights: &[f32],
    ) -> ProjectionSystem {
        self.point_to_plane_rows(x, normals, vertices, offsets, weights)
            .system()
    }

    /// The rows `√w_j a_j` and `√w_j c_j` of the point-to-plane least squares (see
    /// [`FaceModel::point_to_plane_system`]); vertices with zero weight or a non-finite
    /// offset are left out.
    pub fn point_to_plane_rows(
        &self,
        x: &[Vec3],
        normals: &[Vec3],
        vertices: &[usize],
        offsets: &[f32],
        weights: &[f32],
    ) -> PlaneRows {
        let r = self.rank;
        let kept: Vec<(usize, f32, f32)> = vertices
            .iter()
            .zip(offsets)
            .zip(weights)
            .filter(|((_, o), w)| **w > 0.0 && o.is_finite())
            .map(|((&j, &o), &w)| (j, o, w))
            .collect();
        // f32 rows: they are O(1) and only feed ridge-regularised solves, so f32 rounding
        // is far below the scan noise, and the Gram product runs twice as wide.
        let mut a = vec![0.0_f32; kept.len() * r];
        let mut c = vec![0.0_f32; kept.len()];
        let mut sqrt_w = vec![0.0_f32; kept.len()];
        for (i, &(j, offset, weight)) in kept.iter().enumerate() {
            let n = normals[j].as_dvec3();
            let sw = f64::from(weight).sqrt();
            let p = x[j].as_dvec3() + n * f64::from(offset);
            let xbar =
                glam::DVec3::new(self.mean[3 * j], self.mean[3 * j + 1], self.mean[3 * j + 2]);
            c[i] = (sw * n.dot(p - xbar)) as f32;
            sqrt_w[i] = sw as f32;
            let u = &self.basis[3 * j * r..(3 * j + 3) * r];
            let (ux, rest) = u.split_at(r);
            let (uy, uz) = rest.split_at(r);
            let (nx, ny, nz) = ((sw * n.x) as f32, (sw * n.y) as f32, (sw * n.z) as f32);
            let row = &mut a[i * r..(i + 1) * r];
            for (k, v) in row.iter_mut().enumerate() {
                *v = nx * ux[k] + ny * uy[k] + nz * uz[k];
            }
        }
        PlaneRows {
            rank: r,
            vertices: kept.iter().map(|k| k.0).collect(),
            sqrt_w,
            a,
            c,
        }
    }

    /// `(Kᵀ H K, Kᵀ (q − H k₀))` of a system for the code-to-latent map `K`: the columns
    /// `constant..` of `full` (`[r, cols]` row-major), `k₀` its constant column 0 (only
    /// with constant terms). Sequential contiguous products: these run per frame inside
    /// the frame-parallel fit.
    fn reduced_system(
        &self,
        full: &[f64],
        cols: usize,
        system: &ProjectionSystem,
    ) -> (Mat<f64>, Vec<f64>) {
        let r = self.rank;
        let c = self.constant;
        // f32 products (H is an f32 Gram matrix already), f64 results.
        let k = Mat::from_fn(r, cols, |i, j| full[i * cols + j] as f32);
        let h = Mat::from_fn(r, r, |i, j| system.h[(i, j)] as f32);
        let mut g = Mat::<f32>::zeros(r, cols);
        matmul(
            g.as_mut(),
            Accum::Replace,
            h.as_ref(),
            k.as_ref(),
            1.0,
            Par::Seq,
        );
        let mut p = Mat::<f32>::zeros(cols, cols);
        matmul(
            p.as_mut(),
            Accum::Replace,
            k.transpose(),
            g.as_ref(),
            1.0,
            Par::Seq,
        );
        let d = cols - c;
        let lhs = Mat::from_fn(d, d, |i, j| f64::from(p[(c + i, c + j)]));
        let rhs = (0..d)
            .map(|j| {
                let kq: f64 = (0..r).map(|i| full[i * cols + c + j] * system.q[i]).sum();
                if c == 1 {
                    kq - f64::from(p[(c + j, 0)])
                } else {
                    kq
                }
            })
            .collect();
        (lhs, rhs)
    }

    /// The expression code minimising `zᵀ H z − 2 zᵀ q + λ |(b − μ)/σ|²` with
    /// `z = z(w_id, b)` for a [`ProjectionSystem`].
    pub fn solve_expression(
        &self,
        w_id: &[f64],
        system: &ProjectionSystem,
        ridge: f64,
    ) -> Result<Vec<f64>, RegisterError> {
        self.solve_expression_mapped(&self.identity_map(w_id), system, ridge)
    }

    /// `M = C ×2 a_id`, `[r, 1 + J]` (or `[r, J]`) row-major: the expression-to-latent map
    /// of an identity, shared by every frame's [`FaceModel::solve_expression_mapped`].
    pub fn identity_map(&self, w_id: &[f64]) -> Vec<f64> {
        self.core_times_identity(&self.mode_vector(w_id))
    }

    /// [`FaceModel::solve_expression`] with the identity's [`FaceModel::identity_map`].
    pub fn solve_expression_mapped(
        &self,
        m_rows: &[f64],
        system: &ProjectionSystem,
        ridge: f64,
    ) -> Result<Vec<f64>, RegisterError> {
        let mj = self.modes().1;
        let (mut lhs, mut rhs_vec) = self.reduced_system(m_rows, mj, system);
        for j in 0..self.dims[1] {
            let l = ridge / (self.exp_std[j] * self.exp_std[j]);
            lhs[(j, j)] += l;
            rhs_vec[j] += l * self.exp_mean[j];
        }
        solve_spd(&lhs, &rhs_vec)
    }

    /// The identity code minimising `Σ_t ω_t (zᵀ H_t z − 2 zᵀ q_t) + λ |(w − μ)/σ|²` with
    /// `z = z(w, b_t)` over frames `(b_t, system_t, ω_t)`.
    pub fn solve_identity(
        &self,
        frames: &[(&[f64], &ProjectionSystem, f64)],
        ridge: f64,
    ) -> Result<Vec<f64>, RegisterError> {
        let terms: Vec<(IdentityTerms, f64)> = frames
            .iter()
            .filter(|f| f.2 > 0.0)
            .map(|&(b, system, weight)| (self.identity_terms(b, system), weight))
            .collect();
        self.solve_identity_terms(&terms, ridge)
    }

    /// One frame's normal equations in the identity code, `(Nᵀ H N, Nᵀ (q − H n₀))` with
    /// `N = C ×3 a_exp` (`n₀` its constant column); frames' terms are independent.
    pub fn identity_terms(&self, b: &[f64], system: &ProjectionSystem) -> IdentityTerms {
        let mi = self.modes().0;
        // N = C ×3 a_exp, [r, mi].
        let n_rows = self.core_times_expression(&self.mode_vector(b));
        let (lhs, rhs) = self.reduced_system(&n_rows, mi, system);
        IdentityTerms { lhs, rhs }
    }

    /// The identity code from weighted per-frame [`IdentityTerms`] plus the ridge.
    pub fn solve_identity_terms(
        &self,
        terms: &[(IdentityTerms, f64)],
        ridge: f64,
    ) -> Result<Vec<f64>, RegisterError> {
        let di = self.dims[0];
        let mut lhs = Mat::<f64>::zeros(di, di);
        let mut rhs = vec![0.0; di];
        for (t, weight) in terms {
            if *weight <= 0.0 {
                continue;
            }
            for i in 0..di {
                rhs[i] += weight * t.rhs[i];
                for j in 0..di {
                    lhs[(i, j)] += weight * t.lhs[(i, j)];
                }
            }
        }
        for i in 0..di {
            let l = ridge / (self.id_std[i] * self.id_std[i]);
            lhs[(i, i)] += l;
            rhs[i] += l * self.id_mean[i];
        }
        solve_spd(&lhs, &rhs)
    }
}

/// One frame's share of the identity normal equations ([`FaceModel::identity_terms`]).
#[derive(Debug, Clone)]
pub struct IdentityTerms {
    /// `[I, I]`.
    pub lhs: Mat<f64>,
    /// `[I]`.
    pub rhs: Vec<f64>,
}

/// Solves a small SPD system by Cholesky.
fn solve_spd(lhs: &Mat<f64>, rhs: &[f64]) -> Result<Vec<f64>, RegisterError> {
    let llt = lhs.llt(Side::Lower).map_err(|e| {
        RegisterError::Invalid(format!("projection system not positive definite: {e:?}"))
    })?;
    let b = Mat::from_fn(rhs.len(), 1, |i, _| rhs[i]);
    let x = llt.solve(&b);
    let out: Vec<f64> = (0..rhs.len()).map(|i| x[(i, 0)]).collect();
    if out.iter().any(|v| !v.is_finite()) {
        return Err(RegisterError::Invalid(
            "projection gave non-finite codes".into(),
        ));
    }
    Ok(out)
}
