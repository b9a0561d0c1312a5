//! Checks on the converted MediaPipe graphs as ONNX Runtime opened them.
//!
//! The graphs' tensor names come from the TFLite files (`input`, `input_1`, `conv2d_21`,
//! ...); inputs are checked by shape and outputs are recognised by element count, so
//! a re-conversion that renames them still works.

use std::path::Path;

use ort::session::Session;
use ort::value::ValueType;

use crate::PhotoError;

/// The name of the graph's only input, which must be a float tensor of shape `shape`.
pub(crate) fn single_input(
    session: &Session,
    path: &Path,
    shape: &[i64],
) -> Result<String, PhotoError> {
    let wrong = |what: String| {
        PhotoError::Runtime(format!(
            "{}: {what}; expected one float input of shape {shape:?}. Delete \
             third_party/mediapipe/ and re-run scripts/setup.sh",
            path.display()
        ))
    };
    let inputs = session.inputs();
    let [input] = inputs else {
        return Err(wrong(format!("the graph has {} inputs", inputs.len())));
    };
    let ValueType::Tensor { shape: dims, .. } = input.dtype() else {
        return Err(wrong(format!("input {:?} is not a tensor", input.name())));
    };
    let dims: &[i64] = dims;
    let agree =
        dims.len() == shape.len() && dims.iter().zip(shape).all(|(&g, &want)| g < 0 || g == want);
    if !agree {
        return Err(wrong(format!(
            "input {:?} has shape {dims:?}",
            input.name()
        )));
    }
    Ok(input.name().to_string())
}
