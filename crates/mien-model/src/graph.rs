//! An ONNX Runtime session with preallocated, bound batch-1 float32 inputs and outputs.
//!
//! Every input and output is a tensor owned by the session's allocator, created once with
//! its batch-1 shape (`[1, d1, d2, ...]`, the manifest shape with `-1` replaced by 1) and
//! bound by name through an [`IoBinding`]. A run then only copies the caller's values into
//! the input tensors, runs the graph, and copies the outputs out: no tensor is created
//! per call. (ort still makes a few small bookkeeping allocations per run, for the list
//! of output handles it returns.)

use std::path::{Path, PathBuf};

use ort::session::{IoBinding, Session};
use ort::value::Tensor;

use crate::ModelError;
use crate::manifest::TensorSpec;

/// A named preallocated tensor and its element count.
struct Slot {
    name: String,
    len: usize,
    tensor: Tensor<f32>,
}

/// A session plus bound batch-1 inputs and outputs.
pub(crate) struct BoundGraph {
    path: PathBuf,
    session: Session,
    binding: IoBinding,
    inputs: Vec<Slot>,
    outputs: Vec<Slot>,
}

impl std::fmt::Debug for BoundGraph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoundGraph")
            .field("path", &self.path)
            .field(
                "inputs",
                &self
                    .inputs
                    .iter()
                    .map(|s| (&s.name, s.len))
                    .collect::<Vec<_>>(),
            )
            .field(
                "outputs",
                &self
                    .outputs
                    .iter()
                    .map(|s| (&s.name, s.len))
                    .collect::<Vec<_>>(),
            )
            .finish()
    }
}

fn batch1_shape(spec: &TensorSpec) -> Vec<i64> {
    spec.shape
        .iter()
        .map(|&d| if d < 0 { 1 } else { d })
        .collect()
}

impl BoundGraph {
    /// Binds tensors for the declared `inputs` and `outputs` (already checked against the
    /// graph by `validate::graph_outlets`).
    pub(crate) fn new(
        path: &Path,
        session: Session,
        inputs: &[TensorSpec],
        outputs: &[TensorSpec],
    ) -> Result<Self, ModelError> {
        let fail = |e: ort::Error| ModelError::Inference {
            path: path.to_path_buf(),
            message: format!("cannot bind tensors: {e}"),
        };
        let mut binding = session.create_binding().map_err(fail)?;
        let make = |spec: &TensorSpec| -> Result<Slot, ModelError> {
            let shape = batch1_shape(spec);
            let len = shape.iter().product::<i64>().max(0) as usize;
            let mut tensor = Tensor::<f32>::new(session.allocator(), shape).map_err(fail)?;
            let (_, data) = tensor.try_extract_tensor_mut::<f32>().map_err(fail)?;
            data.fill(0.0);
            Ok(Slot {
                name: spec.name.clone(),
                len,
                tensor,
            })
        };
        let inputs: Vec<Slot> = inputs.iter().map(make).collect::<Result<_, _>>()?;
        let mut outputs: Vec<Slot> = outputs.iter().map(make).collect::<Result<_, _>>()?;
        for s in &inputs {
            binding
                .bind_input(s.name.as_str(), &s.tensor)
                .map_err(fail)?;
        }
        for s in &mut outputs {
            binding
                .bind_output(s.name.as_str(), &mut s.tensor)
                .map_err(fail)?;
        }
        Ok(BoundGraph {
            path: path.to_path_buf(),
            session,
            binding,
            inputs,
            outputs,
        })
    }

    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    pub(crate) fn session(&self) -> &Session {
        &self.session
    }

    /// Element count of input `i` (batch 1).
    pub(crate) fn input_len(&self, i: usize) -> usize {
        self.inputs[i].len
    }

    /// Element count of output `i` (batch 1).
    pub(crate) fn output_len(&self, i: usize) -> usize {
        self.outputs[i].len
    }

    /// Copies `values[i]` into input `i` (lengths checked by the caller), runs the graph,
    /// then calls `read(i, data)` for every output `i`.
    pub(crate) fn run(
        &mut self,
        values: &[&[f32]],
        mut read: impl FnMut(usize, &[f32]),
    ) -> Result<(), ModelError> {
        let path = &self.path;
        let fail = |e: ort::Error| ModelError::Inference {
            path: path.clone(),
            message: e.to_string(),
        };
        for (slot, v) in self.inputs.iter_mut().zip(values) {
            let (_, data) = slot.tensor.try_extract_tensor_mut::<f32>().map_err(fail)?;
            data.copy_from_slice(v);
        }
        drop(self.session.run_binding(&self.binding).map_err(fail)?);
        for (i, slot) in self.outputs.iter().enumerate() {
            let (_, data) = slot.tensor.try_extract_tensor::<f32>().map_err(fail)?;
            read(i, data);
        }
        Ok(())
    }
}
