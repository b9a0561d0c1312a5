//! Typed errors of the registration pipeline.

use std::path::PathBuf;

use mien_mesh::MeshError;
use mien_model::ModelError;

/// Why a registration (or one of its inputs) was refused.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    /// The scan file could not be read or parsed (empty, damaged, not a mesh).
    #[error("cannot read scan {path}: {source}")]
    Scan {
        path: PathBuf,
        #[source]
        source: MeshError,
    },
    /// The scan holds no usable geometry (no triangles, all points discarded...).
    #[error("scan {what} is unusable: {reason}")]
    UnusableScan { what: String, reason: String },
    /// No face was found in the scan: the best template match explains too little of it.
    #[error(
        "no face found in {what}: the best match covers {matched_percent:.0} % of the \
         template's face core within {distance_mm} mm (at least {needed_percent:.0} % \
         needed); if the scan is not in millimetres, metres or centimetres, set its units"
    )]
    NoFace {
        what: String,
        matched_percent: f32,
        needed_percent: f32,
        distance_mm: f32,
    },
    /// Every frame of a sequence failed, so nothing could be interpolated.
    #[error("no frame of the sequence could be registered ({failed} failed)")]
    SequenceLost { failed: usize },
    /// The bundle cannot register scans (no multilinear tensors, no template landmarks...).
    #[error("bundle {bundle} cannot register scans: {reason}")]
    Bundle { bundle: String, reason: String },
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// The caller asked to stop (the cancel flag).
    #[error("registration cancelled")]
    Cancelled,
    /// Invalid options or inputs (empty input list, NaN option...).
    #[error("invalid input: {0}")]
    Invalid(String),
    #[error("cannot write {path}: {reason}")]
    Write { path: PathBuf, reason: String },
}
