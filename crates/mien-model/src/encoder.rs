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
    /// For each graph output (manifest order): the factor it fills and a buffer for it.
    outputs: Vec<(String, Vec<f32>)>,
}

impl Encoder {
    /// Wraps a session whose inputs/outputs were validated against `manifest`.
    pub(crate) fn new(
        path: &Path,
        session: Session,
        manifest: &Manifest,
    ) -> Result<Self, ModelError> {
        let Some(spec) = &manifest.graphs.encoder else {
            return Err(ModelError::Unsupported(
                "the manifest declares no encoder".into(),
            ));
        };
        let resolution = manifest.heightmap.map(|h| h.resolution).unwrap_or(0);
        let graph = BoundGraph::new(path, session, &spec.inputs, &spec.outputs)?;
        let outputs = spec
            .outputs
            .iter()
            .enumerate()
            .map(|(o, t)| (t.name.clone(), vec![0.0; graph.output_len(o)]))
            .collect();
        Ok(Encoder {
            graph,
            resolution,
            outputs,
        })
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
            return Err(ModelError::Length {
                what: format!("heightmap ({0} × {0})", self.resolution),
                expected,
                got: heightmap.len(),
            });
        }
        for (name, buffer) in &self.outputs {
            let got = codes.factor(name)?.len();
            if got != buffer.len() {
                return Err(ModelError::Length {
                    what: format!("code {name:?} for {}", self.graph.path().display()),
                    expected: buffer.len(),
                    got,
                });
            }
        }
        let outputs = &mut self.outputs;
        self.graph
            .run(&[heightmap], |o, data| outputs[o].1.copy_from_slice(data))?;
        for (name, buffer) in &self.outputs {
            if let Some(k) = buffer.iter().position(|v| !v.is_finite()) {
                return Err(ModelError::Inference {
                    path: self.graph.path().to_path_buf(),
                    message: format!("the encoder produced {name}[{k}] = {}", buffer[k]),
                });
            }
        }
        for (name, buffer) in &self.outputs {
            codes.set_factor(name, buffer)?;
        }
        Ok(())
    }

    /// Encodes a heightmap into fresh codes of `space`.
    pub fn encode(
        &mut self,
        heightmap: &[f32],
        space: &std::sync::Arc<CodeSpace>,
    ) -> Result<Codes, ModelError> {
        let mut codes = space.prior_mean();
        self.encode_into(heightmap, &mut codes)?;
        Ok(codes)
    }
}
