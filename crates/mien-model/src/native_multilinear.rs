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
//! Evaluation is two steps: `t[k] = Σ_i w_id[i] Σ_j C[k, i, j] w_exp[j]` (r·I·J
//! multiply-adds, a small scratch of r floats), then the matrix-vector product
//! `x = mean + U t`, streaming U once row by row (3n·r multiply-adds: this is the cost,
//! bounded by memory bandwidth). The product goes through faer, which picks the widest
//! SIMD the CPU has at run time. No allocation after construction.
//!
//! It is the reference that the ONNX decoder is checked against, and a fallback for
//! bundles whose decoder is multilinear when ONNX Runtime is unavailable.

use std::path::Path;

use faer::{Accum, MatRef, Par};

use crate::ModelError;
use crate::codes::Codes;
use crate::manifest::{Manifest, NativeSpec, TensorLocation};

/// The tensors of a multilinear decoder and a scratch vector.
#[derive(Debug, Clone)]
pub struct NativeMultilinear {
    vertex_count: usize,
    rank: usize,
    dims: [usize; 2],
    mean: Vec<f32>,
    basis: Vec<f32>,
    core: Vec<f32>,
    scratch: Vec<f32>,
}

impl NativeMultilinear {
    /// Builds a decoder from tensors; checks shapes and finiteness.
    ///
    /// `mean` is `[3 n]`, `basis` `[3 n, rank]` row-major, `core` `[rank, dims[0], dims[1]]`.
    pub fn new(mean: Vec<f32>, basis: Vec<f32>, core: Vec<f32>, rank: usize, dims: [usize; 2]) -> Result<Self, ModelError> {
        let three_n = mean.len();
        if three_n == 0 || three_n % 3 != 0 {
            return Err(ModelError::Length { what: "native mean (3 · vertex_count)".into(), expected: three_n.div_ceil(3).max(1) * 3, got: three_n });
        }
        if basis.len() != three_n * rank {
            return Err(ModelError::Length { what: "native basis [3n, rank]".into(), expected: three_n * rank, got: basis.len() });
        }
        let core_len = rank * dims[0] * dims[1];
        if core.len() != core_len || core_len == 0 {
            return Err(ModelError::Length { what: "native core [rank, I, J]".into(), expected: core_len, got: core.len() });
        }
        for (what, v) in [("mean", &mean), ("basis", &basis), ("core", &core)] {
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(ModelError::Unsupported(format!("native {what} value {k} is not finite ({})", v[k])));
            }
        }
        Ok(NativeMultilinear { vertex_count: three_n / 3, rank, dims, mean, basis, core, scratch: vec![0.0; rank] })
    }

    /// Reads the tensors listed in `manifest.native` from `dir` (validated manifest).
    pub(crate) fn load(dir: &Path, manifest: &Manifest, native: &NativeSpec) -> Result<Self, ModelError> {
        let path = dir.join(&native.file);
        let bytes = std::fs::read(&path).map_err(|source| ModelError::Io { path: path.clone(), source })?;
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
    pub fn decode_slices(&mut self, w_id: &[f32], w_exp: &[f32], out: &mut [f32]) -> Result<(), ModelError> {
        let [di, dj] = self.dims;
        if w_id.len() != di || w_exp.len() != dj {
            return Err(ModelError::Length { what: "native decoder codes".into(), expected: di + dj, got: w_id.len() + w_exp.len() });
        }
        if out.len() != 3 * self.vertex_count {
            return Err(ModelError::Length { what: "vertex buffer (3 · vertex_count)".into(), expected: 3 * self.vertex_count, got: out.len() });
        }
        // t = C ×2 w_id ×3 w_exp
        for (k, t) in self.scratch.iter_mut().enumerate() {
            let slab = &self.core[k * di * dj..(k + 1) * di * dj];
            let mut acc = 0.0f32;
            for (row, &wi) in slab.chunks_exact(dj).zip(w_id) {
                acc += wi * dot(row, w_exp);
            }
            *t = acc;
        }
        // x = mean + U t
        out.copy_from_slice(&self.mean);
        let three_n = out.len();
        let u = MatRef::from_row_major_slice(&self.basis, three_n, self.rank);
        let t = MatRef::from_column_major_slice(&self.scratch, self.rank, 1);
        let x = faer::MatMut::from_column_major_slice_mut(out, three_n, 1);
        faer::linalg::matmul::matmul(x, Accum::Add, u, t, 1.0f32, Par::Seq);
        Ok(())
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
