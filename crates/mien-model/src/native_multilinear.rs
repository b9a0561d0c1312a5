//! The native multilinear decoder: `x = mean + U (C ×2 w_id ×3 w_exp)`, without ONNX
//! Runtime, from the bundle's `multilinear.bin`.
//!
//! Shapes (n = vertex count, r = rank, I / J = dims of the first / second factor):
//! - `mean`: `[3 n]`, xyz interleaved, mm;
//! - `basis` U: `[3 n, r]`, row-major;
//! - `core` C: `[r, I, J]`, row-major;
//! - codes: `w_id` `[I]`, `w_exp` `[J]` (the two factors in manifest order);
//! - output: `[3 n]` vertex positions, mm, template order.
//!
//! Evaluation is two steps: `t[k] = Σ_j w_exp[j] Σ_i w_id[i] C[k, i, j]` (r·I·J
//! multiply-adds as contiguous axpys over j, scratch of r + J floats), then the
//! matrix-vector product `x = mean + U t`, streaming U once, four rows at a time (3n·r
//! multiply-adds: this is the cost, bounded by memory bandwidth: U is 29 MB for the ICT
//! model). The product uses AVX2 + FMA when the CPU has them (detected at run time) and a
//! portable kernel otherwise. No allocation after construction.
//!
//! Compact basis ([`NativeOptions::compact_basis`], on by default): when every value of U
//! is exactly a float16 (the exporter rounds the weights to fp16) and the CPU has F16C,
//! U is kept as float16 bit patterns and widened in registers. The values, the order of
//! operations and so the results are the same as with the float32 basis, bit for bit;
//! memory and bytes read per decode are halved. The scalar conversions (the exactness
//! check at construction, the widening of the few tail values the vector loop leaves)
//! are the `half` crate's.
//!
//! It is the reference that the ONNX decoder is checked against, and a fallback for
//! bundles whose decoder is multilinear when ONNX Runtime is unavailable.

use std::path::Path;

use crate::ModelError;
use crate::codes::Codes;
use crate::manifest::{Manifest, NativeSpec, TensorLocation};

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

/// The tensors of a multilinear decoder and a scratch vector.
#[derive(Debug, Clone)]
pub struct NativeMultilinear {
    vertex_count: usize,
    rank: usize,
    dims: [usize; 2],
    mean: Vec<f32>,
    basis: Basis,
    core: Vec<f32>,
    /// `t`, `[rank]`.
    scratch: Vec<f32>,
    /// `Σ_i w_id[i] C[k, i, :]`, `[J]`.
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
        let core_len = rank * dims[0] * dims[1];
        if core.len() != core_len || core_len == 0 {
            return Err(ModelError::Length {
                what: "native core [rank, I, J]".into(),
                expected: core_len,
                got: core.len(),
            });
        }
        for (what, v) in [("mean", &mean), ("basis", &basis), ("core", &core)] {
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(ModelError::Unsupported(format!(
                    "native {what} value {k} is not finite ({})",
                    v[k]
                )));
            }
        }
        let compact = if options.compact_basis && f16_kernel_available() {
            basis
                .iter()
                .map(|&v| f32_to_f16_exact(v))
                .collect::<Option<Vec<u16>>>()
        } else {
            None
        };
        let basis = match compact {
            Some(h) => Basis::F16(h),
            None => Basis::F32(basis),
        };
        Ok(NativeMultilinear {
            vertex_count: three_n / 3,
            rank,
            dims,
            mean,
            basis,
            core,
            scratch: vec![0.0; rank],
            scratch_exp: vec![0.0; dims[1]],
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
        let read = |name: &str, loc: &TensorLocation| -> Result<Vec<f32>, ModelError> {
            let count: u64 = loc.shape.iter().product();
            let end = count.checked_mul(4).and_then(|b| b.checked_add(loc.offset));
            match end {
                Some(end) if end <= bytes.len() as u64 => {}
                _ => {
                    return Err(ModelError::invalid(
                        dir.join("manifest.json"),
                        format!("native.tensors.{name}"),
                        format!(
                            "offset {} + {count} float32 lies outside {} ({} bytes)",
                            loc.offset,
                            path.display(),
                            bytes.len()
                        ),
                    ));
                }
            }
            let start = loc.offset as usize;
            let data: Vec<f32> = bytes[start..start + 4 * count as usize]
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            if let Some(k) = data.iter().position(|x| !x.is_finite()) {
                return Err(ModelError::invalid(
                    &path,
                    format!("native.tensors.{name}[{k}]"),
                    format!("is {}; tensors must be finite", data[k]),
                ));
            }
            Ok(data)
        };
        let t = &native.tensors;
        let mean = read("mean", &t.mean)?;
        let basis = read("basis", &t.basis)?;
        let core = read("core", &t.core)?;
        let rank = t.basis.shape[1] as usize;
        let dims = [manifest.factors[0].dim, manifest.factors[1].dim];
        NativeMultilinear::new(mean, basis, core, rank, dims)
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
        // t = C ×2 w_id ×3 w_exp
        let v = &mut self.scratch_exp;
        for (k, t) in self.scratch.iter_mut().enumerate() {
            v.fill(0.0);
            let slab = &self.core[k * di * dj..(k + 1) * di * dj];
            for (row, &wi) in slab.chunks_exact(dj).zip(w_id) {
                for (acc, &c) in v.iter_mut().zip(row) {
                    *acc += wi * c;
                }
            }
            *t = dot(v, w_exp);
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
