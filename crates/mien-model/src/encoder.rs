//! The ONNX encoder of a bundle: heightmap → codes.
//!
//! Graph contract (docs/bundle-format.md, docs/heightmap.md): one input `heightmap`
//! `[-1, 1, R, R]` float32, values in [0, 1] (row-major `R × R`, row 0 at the top, as
//! written by `mien_mesh::heightmap::render_heightmap`); one output per factor, named like
//! the factor, `[-1, dim]` float32. Batch 1, through preallocated bound tensors.

use std::path::Path;

use ort::session::Session;

use crate::ModelError;
use crate::codes::{CodeSpace, Codes};
use crate::graph::BoundGraph;
use crate::manifest::Manifest;

/// Evaluates the encoder graph.
#[derive(Debug)]
pub struct Encoder {
    graph: BoundGraph,
    resolution: usize,
    /// For each graph output (manifest order), the factor index it fills.
    output_factor: Vec<usize>,
}

impl Encoder {
    /// Wraps a session whose inputs/outputs were validated against `manifest`.
    pub(crate) fn new(path: &Path, session: Session, manifest: &Manifest) -> Result<Self, ModelError> {
        let Some(spec) = &manifest.graphs.encoder else {
            return Err(ModelError::Unsupported("the manifest declares no encoder".into()));
        };
        let resolution = manifest.heightmap.map(|h| h.resolution).unwrap_or(0);
        let output_factor = spec
            .outputs
            .iter()
            .map(|t| manifest.factor(&t.name).map(|(i, _)| i))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| ModelError::Unsupported("encoder output is not a factor".into()))?;
        let graph = BoundGraph::new(path, session, &spec.inputs, &spec.outputs)?;
        Ok(Encoder { graph, resolution, output_factor })
    }

    /// Heightmap side `R` (the input is `R × R`).
    pub fn resolution(&self) -> usize {
        self.resolution
    }

    /// The graph file this encoder runs.
    pub fn path(&self) -> &Path {
        self.graph.path()
    }

    /// Encodes a row-major `R × R` heightmap into `codes` (overwrites every factor).
    ///
    /// Fails without touching `codes` if the graph returns a non-finite value.
    pub fn encode_into(&mut self, heightmap: &[f32], codes: &mut Codes) -> Result<(), ModelError> {
        let expected = self.resolution * self.resolution;
        if heightmap.len() != expected || self.graph.input_len(0) != expected {
            return Err(ModelError::Length { what: format!("heightmap ({0} × {0})", self.resolution), expected, got: heightmap.len() });
        }
        let mut values: Vec<Vec<f32>> = codes.values().to_vec();
        for (o, &f) in self.output_factor.iter().enumerate() {
            if values[f].len() != self.graph.output_len(o) {
                return Err(ModelError::Length {
                    what: format!("codes for {}", self.graph.path().display()),
                    expected: self.graph.output_len(o),
                    got: values[f].len(),
                });
            }
        }
        let output_factor = &self.output_factor;
        self.graph.run(&[heightmap], |o, data| values[output_factor[o]].copy_from_slice(data))?;
        *codes = codes.space().codes(values).map_err(|e| ModelError::Inference {
            path: self.graph.path().to_path_buf(),
            message: format!("the encoder produced an invalid code: {e}"),
        })?;
        Ok(())
    }

    /// Encodes a heightmap into fresh codes of `space`.
    pub fn encode(&mut self, heightmap: &[f32], space: &std::sync::Arc<CodeSpace>) -> Result<Codes, ModelError> {
        let mut codes = space.prior_mean();
        self.encode_into(heightmap, &mut codes)?;
        Ok(codes)
    }
}
