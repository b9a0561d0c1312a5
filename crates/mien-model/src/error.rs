//! Typed errors of the model crate.
//!
//! Every error that concerns a bundle names the file it is about (as the path the caller
//! gave, joined with the file name: `assets/models/x/decoder.onnx`) and, for manifest
//! problems, the field (`factors[1].prior.std[3]`), so the app can show it verbatim.

use std::path::PathBuf;

/// Everything that can go wrong when loading a bundle or evaluating a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file the bundle lists (or `manifest.json` itself) does not exist.
    #[error("{}: file is missing (required by {needed_by})", path.display())]
    MissingFile { path: PathBuf, needed_by: String },

    /// A file exists but could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// `manifest.json` is not valid JSON or does not have the v1 structure.
    #[error("{}: not a valid bundle manifest: {message}", path.display())]
    ManifestSyntax { path: PathBuf, message: String },

    /// A manifest field breaks a rule of docs/bundle-format.md.
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },

    /// ONNX Runtime refused to load a graph file.
    #[error("{}: not a valid ONNX model: {message}", path.display())]
    InvalidOnnx { path: PathBuf, message: String },

    /// A graph's real inputs/outputs differ from what the manifest declares.
    #[error("{}: graph does not match {field} in manifest.json: {message}", path.display())]
    GraphMismatch {
        path: PathBuf,
        field: String,
        message: String,
    },

    /// The template mesh could not be parsed or does not match the manifest.
    #[error("{}: invalid template mesh: {message}", path.display())]
    Template { path: PathBuf, message: String },

    /// The ONNX Runtime shared library could not be found or loaded.
    #[error("{0}")]
    Runtime(String),

    /// ONNX Runtime failed while evaluating a graph.
    #[error("{}: inference failed: {message}", path.display())]
    Inference { path: PathBuf, message: String },

    /// A code value is NaN or infinite.
    #[error("code {factor}[{index}] is not a finite number ({value})")]
    NonFiniteCode {
        factor: String,
        index: usize,
        value: f32,
    },

    /// A code or input has the wrong number of values.
    #[error("{what}: expected {expected} values, got {got}")]
    Length {
        what: String,
        expected: usize,
        got: usize,
    },

    /// A factor or preset name that the model does not have.
    #[error("unknown {what} {name:?}; the model has: {known}")]
    Unknown {
        what: &'static str,
        name: String,
        known: String,
    },

    /// The bundle has no graph or tensors for the requested operation.
    #[error("{0}")]
    Unsupported(String),
}

impl ModelError {
    pub(crate) fn invalid(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ModelError::Invalid {
            path: path.into(),
            field: field.into(),
            message: message.into(),
        }
    }
}
