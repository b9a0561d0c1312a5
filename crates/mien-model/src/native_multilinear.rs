//! The native multilinear decoder: `x = mean + U (C ×2 w_id ×3 w_exp)`, without ONNX
//! Runtime, from the bundle's `multilinear.bin`.
//!
//! Shapes (n = vertex count, r = rank, I / J = dims of the first / second factor):
//! - `mean`: `[3 n]`, xyz interleaved, mm;
//! - `basis` U: `[3 n, r]`, row-major;
//! - `core` C: `[r, I, J]`, row-major; with constant terms (`native.constant_terms`)
//!   `[r, 1 + I, 1 + J]`, index 0 of each code mode being a constant 1 prepended to the
//!   code: `x = mean + U (C ×2 [1, w_id] ×3 [1, w_exp])`, which holds an additive model
//!   (`C[:, 0, 0]` a mean offset, `C[:, 1 + i, 0]` the identity basis, `C[:, 0, 1 + j]`
//!   the expression units, `C[:, 1 + i, 1 + j]` the interactions);
//! - codes: `w_id` `[I]`, `w_exp` `[J]` (the two factors in manifest order);
//! - output: `[3 n]` vertex positions, mm, template order.
//!
//! Evaluation is two steps: the codes are copied into scratch vectors of the core's
//! mode sizes (after the constant 1 when there are constant terms), then
//! `t[k] = Σ_j a_exp[j] Σ_i a_id[i] C[k, i, j]` (r·I·J multiply-adds as contiguous axpys
//! over j, scratch of r + J floats), then the matrix-vector product `x = mean + U t`,
//! streaming U once, four rows at a time (3n·r multiply-adds: this is the cost, bounded
//! by memory bandwidth: U is 29 MB for the ICT model). The product uses AVX2 + FMA when
//! the CPU has them (detected at run time) and a portable kernel otherwise. No
//! allocation after construction.
//!
//! Compact basis ([`NativeOptions::compact_basis`], on by default): when every value of U
//! is exactly a float16 (the exporter rounds the weights to fp16, or stores U as float16,
//! `dtype: "float16"`) and the CPU has F16C, U is kept as float16 bit patterns and
//! widened in registers. The values, the order of operations and so the results are the
//! same as with the float32 basis, bit for bit; memory and bytes read per decode are
//! halved. A float16 basis read from the file is used as it is (no round trip through
//! float32); without F16C (or with the option off) it is widened to float32, exactly.
//! The scalar conversions (the exactness check at construction, the widening of the few
//! tail values the vector loop leaves) are the `half` crate's.
//!
//! It is the reference that the ONNX decoder is checked against, and a fallback for
//! bundles whose decoder is multilinear when ONNX Runtime is unavailable.

use std::path::Path;

use crate::ModelError;
use crate::codes::Codes;
use crate::manifest::{Manifest, NativeSpec, TensorDtype, TensorLocation};

/// Options of [`NativeMultilinear::new_with`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NativeOptions {
    /// Store U as float16 when that is exact and the CPU can widen it (default true).
    pub compact_basis: bool,
}

impl Default for NativeOptions {
    fn default() -> Self {
        NativeOptions {
            compact_basis: true,
        }
    }
}

/// U, `[3 n, r]` row-major, as float32 or as exact float16 bit patterns.
#[derive(Debug, Clone)]
enum Basis {
    F32(Vec<f32>),
    F16(Vec<u16>),
}

/// The values of U given to [`NativeMultilinear::from_parts`]: float32, or float16 (as
/// stored with `dtype: "float16"`).
#[derive(Debug, Clone, PartialEq)]
pub enum BasisValues {
    F32(Vec<f32>),
    F16(Vec<half::f16>),
}

impl BasisValues {
    fn len(&self) -> usize {
        match self {
            BasisValues::F32(v) => v.len(),
            BasisValues::F16(v) => v.len(),
        }
    }
}

/// Everything that defines a native multilinear decoder (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct NativeParts {
    /// `[3 n]`, mm.
    pub mean: Vec<f32>,
    /// U, `[3 n, rank]` row-major.
    pub basis: BasisValues,
    /// C, `[rank, I, J]` row-major, or `[rank, 1 + I, 1 + J]` with `constant_terms`.
    pub core: Vec<f32>,
    pub rank: usize,
    /// `[I, J]`: the dims of the two factors (the codes), in manifest order.
    pub dims: [usize; 2],
    /// Index 0 of each code mode of the core is a constant 1 before the code.
    pub constant_terms: bool,
}

/// The tensors of a multilinear decoder and its scratch vectors.
#[derive(Debug, Clone)]
pub struct NativeMultilinear {
    vertex_count: usize,
    rank: usize,
    dims: [usize; 2],
    constant_terms: bool,
    mean: Vec<f32>,
    basis: Basis,
    core: Vec<f32>,
    /// The first code as the core's mode 2 sees it: `[1, w_id]` with constant terms
    /// (the 1 written at construction), else `w_id`.
    mode_id: Vec<f32>,
    /// The second code as mode 3 sees it: `[1, w_exp]` or `w_exp`.
    mode_exp: Vec<f32>,
    /// `t`, `[rank]`.
    scratch: Vec<f32>,
    /// `Σ_i a_id[i] C[k, i, :]`, one value per entry of `mode_exp`.
    scratch_exp: Vec<f32>,
}

impl NativeMultilinear {
    /// Builds a decoder from tensors; checks shapes and finiteness.
    ///
    /// `mean` is `[3 n]`, `basis` `[3 n, rank]` row-major, `core` `[rank, dims[0], dims[1]]`.
    pub fn new(
        mean: Vec<f32>,
        basis: Vec<f32>,
        core: Vec<f32>,
        rank: usize,
        dims: [usize; 2],
    ) -> Result<Self, ModelError> {
        Self::new_with(mean, basis, core, rank, dims, &NativeOptions::default())
    }

    /// [`NativeMultilinear::new`] with options.
    pub fn new_with(
        mean: Vec<f32>,
        basis: Vec<f32>,
        core: Vec<f32>,
        rank: usize,
        dims: [usize; 2],
        options: &NativeOptions,
    ) -> Result<Self, ModelError> {
        Self::from_parts(
            NativeParts {
                mean,
                basis: BasisValues::F32(basis),
                core,
                rank,
                dims,
                constant_terms: false,
            },
            options,
        )
    }

    /// Builds a decoder from [`NativeParts`] (any basis storage, constant terms or not);
    /// checks shapes and finiteness.
    pub fn from_parts(parts: NativeParts, options: &NativeOptions) -> Result<Self, ModelError> {
        let NativeParts {
            mean,
            basis,
            core,
            rank,
            dims,
            constant_terms,
        } = parts;
        let three_n = mean.len();
        if three_n == 0 || !three_n.is_multiple_of(3) {
            return Err(ModelError::Length {
                what: "native mean (3 · vertex_count)".into(),
                expected: three_n.div_ceil(3).max(1) * 3,
                got: three_n,
            });
        }
        if basis.len() != three_n * rank {
            return Err(ModelError::Length {
                what: "native basis [3n, rank]".into(),
                expected: three_n * rank,
                got: basis.len(),
            });
        }
        let c = usize::from(constant_terms);
        let modes = [dims[0] + c, dims[1] + c];
        let core_len = rank * modes[0] * modes[1];
        if core.len() != core_len || core_len == 0 || dims.contains(&0) {
            return Err(ModelError::Length {
                what: if constant_terms {
                    "native core [rank, 1 + I, 1 + J] (constant terms)".into()
                } else {
                    "native core [rank, I, J]".into()
                },
                expected: core_len,
                got: core.len(),
            });
        }
        let not_finite = |what: &str, k: usize, v: f32| {
            ModelError::Unsupported(format!("native {what} value {k} is not finite ({v})"))
        };
        for (what, v) in [("mean", &mean), ("core", &core)] {
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(not_finite(what, k, v[k]));
            }
        }
        let compact = options.compact_basis && f16_kernel_available();
        let basis = match basis {
            BasisValues::F32(u) => {
                if let Some(k) = u.iter().position(|x| !x.is_finite()) {
                    return Err(not_finite("basis", k, u[k]));
                }
                let exact = if compact {
                    u.iter()
                        .map(|&v| f32_to_f16_exact(v))
                        .collect::<Option<Vec<u16>>>()
                } else {
                    None
                };
                match exact {
                    Some(h) => Basis::F16(h),
                    None => Basis::F32(u),
                }
            }
            BasisValues::F16(u) => {
                if let Some(k) = u.iter().position(|x| !x.is_finite()) {
                    return Err(not_finite("basis", k, u[k].to_f32()));
                }
                if compact {
                    Basis::F16(u.into_iter().map(half::f16::to_bits).collect())
                } else {
                    Basis::F32(u.into_iter().map(half::f16::to_f32).collect())
                }
            }
        };
        let mut mode_id = vec![0.0; modes[0]];
        let mut mode_exp = vec![0.0; modes[1]];
        if constant_terms {
            mode_id[0] = 1.0;
            mode_exp[0] = 1.0;
        }
        Ok(NativeMultilinear {
            vertex_count: three_n / 3,
            rank,
            dims,
            constant_terms,
            mean,
            basis,
            core,
            mode_id,
            mode_exp,
            scratch: vec![0.0; rank],
            scratch_exp: vec![0.0; modes[1]],
        })
    }

    /// Reads the tensors listed in `manifest.native` from `dir` (validated manifest).
    pub(crate) fn load(
        dir: &Path,
        manifest: &Manifest,
        native: &NativeSpec,
    ) -> Result<Self, ModelError> {
        let path = dir.join(&native.file);
        let bytes = std::fs::read(&path).map_err(|source| ModelError::Io {
            path: path.clone(),
            source,
        })?;
        let manifest_path = dir.join("manifest.json");
        // The bytes of one tensor, after checking its type and extent.
        let slice =
            |name: &str, loc: &TensorLocation| -> Result<(TensorDtype, &[u8]), ModelError> {
                let Some(dtype) = loc.element_type() else {
                    return Err(ModelError::invalid(
                        &manifest_path,
                        format!("native.tensors.{name}.dtype"),
                        format!("{:?} is not a native tensor type", loc.dtype),
                    ));
                };
                let count = loc.shape.iter().try_fold(1u64, |n, &d| n.checked_mul(d));
                let end = count
                    .and_then(|c| c.checked_mul(dtype.size()))
                    .and_then(|b| b.checked_add(loc.offset));
                match (count, end) {
                    (Some(count), Some(end)) if end <= bytes.len() as u64 => {
                        let start = loc.offset as usize;
                        Ok((
                            dtype,
                            &bytes[start..start + (count * dtype.size()) as usize],
                        ))
                    }
                    _ => Err(ModelError::invalid(
                        &manifest_path,
                        format!("native.tensors.{name}"),
                        format!(
                            "offset {} + {} {} values of shape {:?} lies outside {} ({} bytes)",
                            loc.offset,
                            count.map_or_else(|| "too many".to_string(), |c| c.to_string()),
                            dtype.name(),
                            loc.shape,
                            path.display(),
                            bytes.len()
                        ),
                    )),
                }
            };
        let refuse_non_finite = |name: &str, k: usize, v: f32| {
            ModelError::invalid(
                &path,
                format!("native.tensors.{name}[{k}]"),
                format!("is {v}; tensors must be finite"),
            )
        };
        // A tensor as float32 (float16 widened exactly), all finite.
        let read_f32 = |name: &str, loc: &TensorLocation| -> Result<Vec<f32>, ModelError> {
            let (dtype, raw) = slice(name, loc)?;
            let data: Vec<f32> = match dtype {
                TensorDtype::Float32 => raw
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect(),
                TensorDtype::Float16 => raw
                    .chunks_exact(2)
                    .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
                    .collect(),
            };
            match data.iter().position(|x| !x.is_finite()) {
                Some(k) => Err(refuse_non_finite(name, k, data[k])),
                None => Ok(data),
            }
        };
        let t = &native.tensors;
        let mean = read_f32("mean", &t.mean)?;
        let basis = match slice("basis", &t.basis)? {
            (TensorDtype::Float16, raw) => {
                let h: Vec<half::f16> = raw
                    .chunks_exact(2)
                    .map(|b| half::f16::from_le_bytes([b[0], b[1]]))
                    .collect();
                if let Some(k) = h.iter().position(|x| !x.is_finite()) {
                    return Err(refuse_non_finite("basis", k, h[k].to_f32()));
                }
                BasisValues::F16(h)
            }
            (TensorDtype::Float32, _) => BasisValues::F32(read_f32("basis", &t.basis)?),
        };
        let core = read_f32("core", &t.core)?;
        let parts = NativeParts {
            mean,
            basis,
            core,
            rank: t.basis.shape[1] as usize,
            dims: [manifest.factors[0].dim, manifest.factors[1].dim],
            constant_terms: native.constant_terms,
        };
        NativeMultilinear::from_parts(parts, &NativeOptions::default())
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }
    pub fn rank(&self) -> usize {
        self.rank
    }
    /// Dims of the two factors, in manifest order.
    pub fn dims(&self) -> [usize; 2] {
        self.dims
    }
    /// Whether the core has constant terms (`[rank, 1 + I, 1 + J]`, see the module docs).
    pub fn constant_terms(&self) -> bool {
        self.constant_terms
    }
    /// The mean `[3 n]`, mm.
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }
    /// The core `C`, `[rank, I, J]` row-major, or `[rank, 1 + I, 1 + J]` with constant terms.
    pub fn core(&self) -> &[f32] {
        &self.core
    }
    /// Rows `rows` of U (`[3 n, rank]`) widened to float32, row-major `[rows.len(), rank]`.
    /// Row `3 v + c` is coordinate `c` of vertex `v`. Out-of-range rows are an error.
    pub fn basis_rows_f32(&self, rows: &[usize]) -> Result<Vec<f32>, ModelError> {
        let r = self.rank;
        let three_n = 3 * self.vertex_count;
        if let Some(&bad) = rows.iter().find(|&&row| row >= three_n) {
            return Err(ModelError::Length {
                what: format!("basis row {bad} (3 · vertex_count rows)"),
                expected: three_n,
                got: bad + 1,
            });
        }
        let mut out = Vec::with_capacity(rows.len() * r);
        for &row in rows {
            match &self.basis {
                Basis::F32(u) => out.extend_from_slice(&u[row * r..(row + 1) * r]),
                Basis::F16(u) => out.extend(
                    u[row * r..(row + 1) * r]
                        .iter()
                        .map(|&b| half::f16::from_bits(b).to_f32()),
                ),
            }
        }
        Ok(out)
    }
    /// Whether U is stored as exact float16 (see the module docs).
    pub fn has_compact_basis(&self) -> bool {
        matches!(self.basis, Basis::F16(_))
    }

    /// Decodes `codes` into `out` (`[3 n]`, mm). Allocation-free.
    pub fn decode_into(&mut self, codes: &Codes, out: &mut [f32]) -> Result<(), ModelError> {
        let values = codes.values();
        if values.len() != 2 || values[0].len() != self.dims[0] || values[1].len() != self.dims[1] {
            return Err(ModelError::Length {
                what: "codes for the native decoder (factor dims)".into(),
                expected: self.dims[0] + self.dims[1],
                got: values.iter().map(Vec::len).sum(),
            });
        }
        self.decode_slices(&values[0], &values[1], out)
    }

    /// Decodes from raw code slices `w_id` `[I]` and `w_exp` `[J]` into `out` `[3 n]`.
    pub fn decode_slices(
        &mut self,
        w_id: &[f32],
        w_exp: &[f32],
        out: &mut [f32],
    ) -> Result<(), ModelError> {
        let [di, dj] = self.dims;
        if w_id.len() != di || w_exp.len() != dj {
            return Err(ModelError::Length {
                what: "native decoder codes".into(),
                expected: di + dj,
                got: w_id.len() + w_exp.len(),
            });
        }
        if out.len() != 3 * self.vertex_count {
            return Err(ModelError::Length {
                what: "vertex buffer (3 · vertex_count)".into(),
                expected: 3 * self.vertex_count,
                got: out.len(),
            });
        }
        // a_id = [1, w_id] or w_id, a_exp likewise (the 1s were written at construction).
        let c = usize::from(self.constant_terms);
        self.mode_id[c..].copy_from_slice(w_id);
        self.mode_exp[c..].copy_from_slice(w_exp);
        let (mi, mj) = (self.mode_id.len(), self.mode_exp.len());
        // t = C ×2 a_id ×3 a_exp
        let v = &mut self.scratch_exp;
        for (k, t) in self.scratch.iter_mut().enumerate() {
            v.fill(0.0);
            let slab = &self.core[k * mi * mj..(k + 1) * mi * mj];
            for (row, &wi) in slab.chunks_exact(mj).zip(&self.mode_id) {
                for (acc, &c) in v.iter_mut().zip(row) {
                    *acc += wi * c;
                }
            }
            *t = dot(v, &self.mode_exp);
        }
        // x = mean + U t
        out.copy_from_slice(&self.mean);
        match &self.basis {
            Basis::F32(u) => matvec_add(u, self.rank, &self.scratch, out),
            Basis::F16(u) => matvec_add_f16(u, self.rank, &self.scratch, out),
        }
        Ok(())
    }
}

/// The float16 bit pattern of `v` if float16 holds `v` exactly (±0, subnormals, normals
/// up to 65504); `None` otherwise, and for infinities and NaN.
fn f32_to_f16_exact(v: f32) -> Option<u16> {
    let h = half::f16::from_f32(v);
    (v.is_finite() && h.to_f32().to_bits() == v.to_bits()).then(|| h.to_bits())
}

/// The `f32` value of a float16 bit pattern (exact).
#[inline]
fn f16_to_f32(h: u16) -> f32 {
    half::f16::from_bits(h).to_f32()
}

/// `out[i] += Σ_k u[i · cols + k] · t[k]` for a row-major `u` of `out.len()` rows and
/// `cols = t.len()` columns.
fn matvec_add(u: &[f32], cols: usize, t: &[f32], out: &mut [f32]) {
    debug_assert_eq!(u.len(), cols * out.len());
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            unsafe { avx2::matvec_add(u, cols, t, out) };
            return;
        }
    }
    matvec_add_portable(u, cols, t, out);
}

/// Whether this CPU runs the float16 kernel (x86-64 with AVX2, FMA and F16C).
fn f16_kernel_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("f16c")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`matvec_add`] for a float16 `u` (only built when [`f16_kernel_available`]).
fn matvec_add_f16(u: &[u16], cols: usize, t: &[f32], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if f16_kernel_available() {
            // SAFETY: the CPU supports AVX2, FMA and F16C, checked just above.
            unsafe { avx2::matvec_add_f16(u, cols, t, out) };
            return;
        }
    }
    // Not reached in practice (a float16 basis is only built when the kernel exists);
    // kept correct anyway.
    for (row, x) in u.chunks_exact(cols).zip(out.iter_mut()) {
        *x += row
            .iter()
            .zip(t)
            .map(|(&h, &b)| f16_to_f32(h) * b)
            .sum::<f32>();
    }
}

/// Four rows at a time, eight partial sums per row (vectorizable without reassociation).
fn matvec_add_portable(u: &[f32], cols: usize, t: &[f32], out: &mut [f32]) {
    let mut rows = u.chunks_exact(cols).zip(out.iter_mut());
    loop {
        let block: [Option<(&[f32], &mut f32)>; 4] =
            [rows.next(), rows.next(), rows.next(), rows.next()];
        if block[0].is_none() {
            break;
        }
        for (row, x) in block.into_iter().flatten() {
            let mut acc = [0.0f32; 8];
            let mut chunks = row.chunks_exact(8);
            let mut tc = t.chunks_exact(8);
            for (a, b) in (&mut chunks).zip(&mut tc) {
                for l in 0..8 {
                    acc[l] += a[l] * b[l];
                }
            }
            let tail = dot(chunks.remainder(), tc.remainder());
            *x += acc.iter().sum::<f32>() + tail;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    /// AVX2 + FMA kernel of [`super::matvec_add`]: four rows share each load of `t`.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA; `u.len() == cols * out.len()`, `t.len() == cols`.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn matvec_add(u: &[f32], cols: usize, t: &[f32], out: &mut [f32]) {
        let rows = out.len();
        assert!(u.len() == rows * cols && t.len() == cols);
        let lanes = cols / 8 * 8;
        let tp = t.as_ptr();
        let mut i = 0;
        while i + 4 <= rows {
            // SAFETY: rows i..i+4 lie inside u (asserted length), k + 8 <= lanes <= cols.
            unsafe {
                let r0 = u.as_ptr().add(i * cols);
                let (r1, r2, r3) = (r0.add(cols), r0.add(2 * cols), r0.add(3 * cols));
                let (mut a0, mut a1, mut a2, mut a3) = (
                    _mm256_setzero_ps(),
                    _mm256_setzero_ps(),
                    _mm256_setzero_ps(),
                    _mm256_setzero_ps(),
                );
                let mut k = 0;
                while k < lanes {
                    let tv = _mm256_loadu_ps(tp.add(k));
                    a0 = _mm256_fmadd_ps(_mm256_loadu_ps(r0.add(k)), tv, a0);
                    a1 = _mm256_fmadd_ps(_mm256_loadu_ps(r1.add(k)), tv, a1);
                    a2 = _mm256_fmadd_ps(_mm256_loadu_ps(r2.add(k)), tv, a2);
                    a3 = _mm256_fmadd_ps(_mm256_loadu_ps(r3.add(k)), tv, a3);
                    k += 8;
                }
                let sums = [hsum(a0), hsum(a1), hsum(a2), hsum(a3)];
                for (r, s) in sums.iter().enumerate() {
                    let row = &u[(i + r) * cols..(i + r + 1) * cols];
                    out[i + r] += s + super::dot(&row[lanes..], &t[lanes..]);
                }
            }
            i += 4;
        }
        for r in i..rows {
            let row = &u[r * cols..(r + 1) * cols];
            out[r] += super::dot(row, t);
        }
    }

    /// [`matvec_add`] with float16 rows widened by F16C; the same arithmetic in the same
    /// order, so the same results as the float32 kernel on the widened values.
    ///
    /// # Safety
    /// The CPU must support AVX2, FMA and F16C; `u.len() == cols * out.len()`,
    /// `t.len() == cols`.
    #[target_feature(enable = "avx2,fma,f16c")]
    pub(super) unsafe fn matvec_add_f16(u: &[u16], cols: usize, t: &[f32], out: &mut [f32]) {
        let rows = out.len();
        assert!(u.len() == rows * cols && t.len() == cols);
        let lanes = cols / 8 * 8;
        let tp = t.as_ptr();
        let widen = |h: &[u16]| -> f32 {
            h.iter()
                .zip(&t[lanes..])
                .map(|(&h, &b)| super::f16_to_f32(h) * b)
                .sum::<f32>()
        };
        let mut i = 0;
        while i + 4 <= rows {
            // SAFETY: rows i..i+4 lie inside u (asserted length), k + 8 <= lanes <= cols;
            // unaligned 128-bit loads of 8 u16.
            unsafe {
                let r0 = u.as_ptr().add(i * cols);
                let (r1, r2, r3) = (r0.add(cols), r0.add(2 * cols), r0.add(3 * cols));
                let (mut a0, mut a1, mut a2, mut a3) = (
                    _mm256_setzero_ps(),
                    _mm256_setzero_ps(),
                    _mm256_setzero_ps(),
                    _mm256_setzero_ps(),
                );
                let mut k = 0;
                while k < lanes {
                    let tv = _mm256_loadu_ps(tp.add(k));
                    a0 = _mm256_fmadd_ps(load8(r0.add(k)), tv, a0);
                    a1 = _mm256_fmadd_ps(load8(r1.add(k)), tv, a1);
                    a2 = _mm256_fmadd_ps(load8(r2.add(k)), tv, a2);
                    a3 = _mm256_fmadd_ps(load8(r3.add(k)), tv, a3);
                    k += 8;
                }
                let sums = [hsum(a0), hsum(a1), hsum(a2), hsum(a3)];
                for (r, s) in sums.iter().enumerate() {
                    let row = &u[(i + r) * cols..(i + r + 1) * cols];
                    out[i + r] += s + widen(&row[lanes..]);
                }
            }
            i += 4;
        }
        for r in i..rows {
            let row = &u[r * cols..(r + 1) * cols];
            out[r] += row
                .iter()
                .zip(t)
                .map(|(&h, &b)| super::f16_to_f32(h) * b)
                .sum::<f32>();
        }
    }

    /// Eight float16 at `p` (unaligned) widened to float32.
    ///
    /// # Safety
    /// `p .. p + 8` must be readable.
    #[inline]
    #[target_feature(enable = "avx2,fma,f16c")]
    unsafe fn load8(p: *const u16) -> __m256 {
        // SAFETY: the caller guarantees 16 readable bytes at p; loadu has no alignment need.
        unsafe { _mm256_cvtph_ps(_mm_loadu_si128(p.cast::<__m128i>())) }
    }

    #[target_feature(enable = "avx2,fma")]
    fn hsum(v: __m256) -> f32 {
        let lo = _mm256_castps256_ps128(v);
        let hi = _mm256_extractf128_ps::<1>(v);
        let s = _mm_add_ps(lo, hi);
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_add_ss(s, _mm_shuffle_ps::<0b01>(s, s));
        _mm_cvtss_f32(s)
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_finite_float16_round_trips() {
        for h in 0..=u16::MAX {
            let v = f16_to_f32(h);
            if !v.is_finite() {
                assert_eq!(f32_to_f16_exact(v), None);
                continue;
            }
            assert_eq!(f32_to_f16_exact(v), Some(h), "pattern {h:#06x} = {v:e}");
        }
    }

    #[test]
    fn inexact_values_are_refused() {
        // Rounding would change these values, so the basis must stay float32.
        for v in [
            0.1f32,
            1.0 + f32::EPSILON,
            65520.0,
            1e-8,
            3.0e-8,
            f32::MIN_POSITIVE,
            1e30,
            f32::INFINITY,
            f32::NAN,
        ] {
            assert_eq!(f32_to_f16_exact(v), None, "{v:e}");
        }
        assert_eq!(f32_to_f16_exact(65504.0), Some(0x7bff));
        assert_eq!(f32_to_f16_exact(f32::powi(2.0, -24)), Some(0x0001));
        assert_eq!(f32_to_f16_exact(-0.0), Some(0x8000));
    }

    #[test]
    fn float16_basis_gives_identical_results() {
        let (n3, rank, dims) = (3 * 37, 13, [3, 2]);
        // Values exactly representable in float16.
        let h = |k: usize| ((k * 7919 % 2001) as f32 - 1000.0) / 64.0;
        let mean: Vec<f32> = (0..n3).map(|k| h(k) * 0.5).collect();
        let basis: Vec<f32> = (0..n3 * rank).map(h).collect();
        let core: Vec<f32> = (0..rank * 6).map(|k| h(k + 3) / 8.0).collect();
        let mut a =
            NativeMultilinear::new(mean.clone(), basis.clone(), core.clone(), rank, dims).unwrap();
        let off = NativeOptions {
            compact_basis: false,
        };
        let mut b =
            NativeMultilinear::new_with(mean.clone(), basis, core.clone(), rank, dims, &off)
                .unwrap();
        assert!(!b.has_compact_basis());
        assert_eq!(a.has_compact_basis(), f16_kernel_available());
        let (mut xa, mut xb) = (vec![0.0; n3], vec![0.0; n3]);
        a.decode_slices(&[0.3, -1.2, 2.0], &[0.7, 0.1], &mut xa)
            .unwrap();
        b.decode_slices(&[0.3, -1.2, 2.0], &[0.7, 0.1], &mut xb)
            .unwrap();
        assert_eq!(xa, xb);
        // A value float16 cannot hold keeps the float32 basis.
        let mut inexact: Vec<f32> = (0..n3 * rank).map(h).collect();
        inexact[5] = 0.1;
        let c = NativeMultilinear::new(mean, inexact, core, rank, dims).unwrap();
        assert!(!c.has_compact_basis());
    }

    /// An additive model `x = mean + o + B w_id + E w_exp (+ interactions)` through the
    /// core with constant terms, with U = I (rank 3n) so that `t` is the displacement.
    fn additive(interaction: f32, options: &NativeOptions) -> (NativeMultilinear, Vec<f32>) {
        let (n3, di, dj) = (6, 2, 3);
        let (mi, mj) = (1 + di, 1 + dj);
        let mean: Vec<f32> = (0..n3).map(|k| 10.0 * k as f32).collect();
        let mut basis = vec![0.0f32; n3 * n3];
        for k in 0..n3 {
            basis[k * n3 + k] = 1.0;
        }
        let mut core = vec![0.0f32; n3 * mi * mj];
        for k in 0..n3 {
            let at = |i: usize, j: usize| k * mi * mj + i * mj + j;
            core[at(0, 0)] = 0.5 * k as f32; // mean offset o
            for i in 0..di {
                core[at(1 + i, 0)] = (1 + i + k) as f32; // identity basis B
            }
            for j in 0..dj {
                core[at(0, 1 + j)] = -((j + 2 * k) as f32) / 4.0; // expression units E
            }
            core[at(1, 1)] = interaction; // w_id[0] · w_exp[0]
        }
        let parts = NativeParts {
            mean: mean.clone(),
            basis: BasisValues::F32(basis),
            core,
            rank: n3,
            dims: [di, dj],
            constant_terms: true,
        };
        (NativeMultilinear::from_parts(parts, options).unwrap(), mean)
    }

    #[test]
    fn constant_terms_give_the_additive_model() {
        let off = NativeOptions {
            compact_basis: false,
        };
        for options in [NativeOptions::default(), off] {
            let (mut m, mean) = additive(0.0, &options);
            assert!(m.constant_terms());
            assert_eq!((m.dims(), m.rank(), m.vertex_count()), ([2, 3], 6, 2));
            let (w, v) = ([2.0f32, -1.0], [1.0f32, 0.5, -2.0]);
            let mut x = vec![0.0; 6];
            m.decode_slices(&w, &v, &mut x).unwrap();
            for k in 0..6 {
                let o = 0.5 * k as f32;
                let b: f32 = (0..2).map(|i| (1 + i + k) as f32 * w[i]).sum();
                let e: f32 = (0..3).map(|j| -((j + 2 * k) as f32) / 4.0 * v[j]).sum();
                assert_eq!(x[k], mean[k] + o + b + e, "component {k}");
            }
            // Zero codes give mean + offset; the codes are not modified by a decode.
            m.decode_slices(&[0.0; 2], &[0.0; 3], &mut x).unwrap();
            let want: Vec<f32> = (0..6).map(|k| mean[k] + 0.5 * k as f32).collect();
            assert_eq!(x, want);
            // Only the identity moves: x − x(0, 0) = B w, linear in w.
            let mut x2 = vec![0.0; 6];
            m.decode_slices(&w, &[0.0; 3], &mut x).unwrap();
            m.decode_slices(&[4.0, -2.0], &[0.0; 3], &mut x2).unwrap();
            for k in 0..6 {
                assert_eq!(x2[k] - want[k], 2.0 * (x[k] - want[k]));
            }
        }
        // An interaction term adds w_id[0] · w_exp[0] · g to every coordinate.
        let (mut plain, _) = additive(0.0, &NativeOptions::default());
        let (mut with, _) = additive(0.25, &NativeOptions::default());
        let (mut a, mut b) = (vec![0.0; 6], vec![0.0; 6]);
        plain
            .decode_slices(&[2.0, 1.0], &[3.0, 0.0, 1.0], &mut a)
            .unwrap();
        with.decode_slices(&[2.0, 1.0], &[3.0, 0.0, 1.0], &mut b)
            .unwrap();
        for k in 0..6 {
            assert_eq!(b[k] - a[k], 2.0 * 3.0 * 0.25, "component {k}");
        }
    }

    #[test]
    fn a_core_without_room_for_the_constant_terms_is_refused() {
        let parts = NativeParts {
            mean: vec![0.0; 3],
            basis: BasisValues::F32(vec![1.0; 3 * 2]),
            core: vec![0.0; 2 * 4 * 3], // [2, 4, 3]: right without constant terms
            rank: 2,
            dims: [4, 3],
            constant_terms: true,
        };
        let e = NativeMultilinear::from_parts(parts.clone(), &NativeOptions::default())
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "native core [rank, 1 + I, 1 + J] (constant terms): expected 40 values, got 24"
        );
        let plain = NativeParts {
            constant_terms: false,
            ..parts
        };
        assert!(NativeMultilinear::from_parts(plain, &NativeOptions::default()).is_ok());
    }

    #[test]
    fn a_float16_basis_decodes_as_its_float32_widening() {
        let (n3, rank, dims) = (3 * 11, 9, [3, 2]);
        let val = |k: usize| ((k * 7919 % 2001) as f32 - 1000.0) / 700.0;
        let mean: Vec<f32> = (0..n3).map(|k| val(k) * 30.0).collect();
        let h: Vec<half::f16> = (0..n3 * rank)
            .map(|k| half::f16::from_f32(val(k)))
            .collect();
        let widened: Vec<f32> = h.iter().map(|x| x.to_f32()).collect();
        let core: Vec<f32> = (0..rank * 6).map(|k| val(k + 3)).collect();
        let off = NativeOptions {
            compact_basis: false,
        };
        let (w, v) = ([0.3, -1.2, 2.0], [0.7, 0.1]);
        let mut want = vec![0.0; n3];
        NativeMultilinear::new_with(
            mean.clone(),
            widened.clone(),
            core.clone(),
            rank,
            dims,
            &off,
        )
        .unwrap()
        .decode_slices(&w, &v, &mut want)
        .unwrap();
        for options in [NativeOptions::default(), off] {
            let parts = NativeParts {
                mean: mean.clone(),
                basis: BasisValues::F16(h.clone()),
                core: core.clone(),
                rank,
                dims,
                constant_terms: false,
            };
            let mut m = NativeMultilinear::from_parts(parts, &options).unwrap();
            assert_eq!(
                m.has_compact_basis(),
                options.compact_basis && f16_kernel_available()
            );
            let mut x = vec![0.0; n3];
            m.decode_slices(&w, &v, &mut x).unwrap();
            assert_eq!(x, want, "{options:?}");
        }
        // A float16 infinity is refused.
        let mut bad = h;
        bad[4] = half::f16::INFINITY;
        let parts = NativeParts {
            mean,
            basis: BasisValues::F16(bad),
            core,
            rank,
            dims,
            constant_terms: false,
        };
        let e = NativeMultilinear::from_parts(parts, &NativeOptions::default()).unwrap_err();
        assert_eq!(e.to_string(), "native basis value 4 is not finite (inf)");
    }

    #[test]
    fn kernels_agree_with_a_plain_loop() {
        for (rows, cols) in [(1, 1), (7, 3), (9, 16), (13, 37), (64, 256)] {
            let u: Vec<f32> = (0..rows * cols)
                .map(|k| ((k * 37 % 101) as f32 - 50.0) / 17.0)
                .collect();
            let t: Vec<f32> = (0..cols)
                .map(|k| ((k * 11 % 13) as f32 - 6.0) / 5.0)
                .collect();
            let want: Vec<f64> = (0..rows)
                .map(|i| {
                    1.0 + (0..cols)
                        .map(|k| u[i * cols + k] as f64 * t[k] as f64)
                        .sum::<f64>()
                })
                .collect();
            let mut a = vec![1.0f32; rows];
            let mut b = vec![1.0f32; rows];
            matvec_add(&u, cols, &t, &mut a);
            matvec_add_portable(&u, cols, &t, &mut b);
            for i in 0..rows {
                assert!(
                    (a[i] as f64 - want[i]).abs() < 1e-3,
                    "{rows}x{cols} row {i}"
                );
                assert!(
                    (b[i] as f64 - want[i]).abs() < 1e-3,
                    "{rows}x{cols} row {i}"
                );
            }
        }
    }
}
