//! The ONNX decoder of a bundle: codes → vertex positions.
//!
//! Graph contract (docs/bundle-format.md): one input per factor, named like the factor,
//! `[-1, dim]` float32; one output `[-1, n, 3]` float32, vertex positions in mm in
//! template order. [`Decoder::decode_into`] evaluates batch 1 into a caller-provided
//! `[3 n]` buffer (xyz interleaved), through preallocated bound tensors (see `graph.rs`).

use std::path::Path;

use ort::session::Session;

use crate::ModelError;
use crate::codes::Codes;
use crate::graph::BoundGraph;
use crate::manifest::Manifest;

/// Evaluates the decoder graph. Not `Sync` by use (`decode_into` takes `&mut self`); move
/// it to the worker thread that evaluates the model.
#[derive(Debug)]
pub struct Decoder {
    graph: BoundGraph,
    factor_dims: Vec<usize>,
    vertex_count: usize,
}

impl Decoder {
    /// Wraps a session whose inputs/outputs were validated against `manifest`.
    pub(crate) fn new(
        path: &Path,
        session: Session,
        manifest: &Manifest,
    ) -> Result<Self, ModelError> {
        let spec = &manifest.graphs.decoder;
        let graph = BoundGraph::new(path, session, &spec.inputs, &spec.outputs)?;
        Ok(Decoder {
            graph,
            factor_dims: manifest.factors.iter().map(|f| f.dim).collect(),
            vertex_count: manifest.template.vertex_count,
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// The graph file this decoder runs.
    pub fn path(&self) -> &Path {
        self.graph.path()
    }

    /// The ONNX Runtime session (metadata, profiling).
    pub fn session(&self) -> &Session {
        self.graph.session()
    }

    /// Decodes `codes` into `out`: `3 · vertex_count` floats, xyz interleaved, mm.
    pub fn decode_into(&mut self, codes: &Codes, out: &mut [f32]) -> Result<(), ModelError> {
        let values = codes.values();
        let dims_ok = values.len() == self.factor_dims.len()
            && values
                .iter()
                .zip(&self.factor_dims)
                .all(|(v, &d)| v.len() == d);
        if !dims_ok {
            return Err(ModelError::Length {
                what: format!(
                    "codes for {} (factor dims {:?})",
                    self.graph.path().display(),
                    self.factor_dims
                ),
                expected: self.factor_dims.iter().sum(),
                got: values.iter().map(Vec::len).sum(),
            });
        }
        let expected = 3 * self.vertex_count;
        if out.len() != expected || self.graph.output_len(0) != expected {
            return Err(ModelError::Length {
                what: "vertex buffer (3 · vertex_count)".into(),
                expected,
                got: out.len(),
            });
        }
        debug_assert!((0..values.len()).all(|i| self.graph.input_len(i) == values[i].len()));
        let mut inputs: [&[f32]; 8] = [&[]; 8];
        let slices: &[&[f32]] = if values.len() <= inputs.len() {
            for (slot, v) in inputs.iter_mut().zip(values) {
                *slot = v;
            }
            &inputs[..values.len()]
        } else {
            return self.decode_many_factors(values, out);
        };
        self.graph.run(slices, |_, data| out.copy_from_slice(data))
    }

    /// Models with more than 8 factors: same as `decode_into`, with one small allocation.
    fn decode_many_factors(
        &mut self,
        values: &[Vec<f32>],
        out: &mut [f32],
    ) -> Result<(), ModelError> {
        let slices: Vec<&[f32]> = values.iter().map(Vec::as_slice).collect();
        self.graph.run(&slices, |_, data| out.copy_from_slice(data))
    }
}
