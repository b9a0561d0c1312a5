//! Typed errors of the photo crate.
//!
//! Each message is written for the person who dropped the photo: it names the file (as
//! the caller gave it) and says what to do. The app shows them verbatim.

use std::path::PathBuf;

/// Everything that can go wrong between a photo file and its landmarks.
#[derive(Debug, thiserror::Error)]
pub enum PhotoError {
    /// The file could not be opened or read.
    #[error("{}: cannot read the file", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The bytes are not an image in a format mien reads (PNG or JPEG).
    #[error("{what}: not an image mien can read (PNG or JPEG): {message}")]
    NotAnImage { what: String, message: String },

    /// The file starts like an image but is truncated or corrupt.
    #[error("{what}: the image file is truncated or corrupt: {message}")]
    Corrupt { what: String, message: String },

    /// The image is larger than the decoding limits (per side, or in decoded bytes).
    #[error(
        "{what}: the image is {width} × {height} pixels; mien reads photos of at most \
         {limit} pixels per side and {max_mib} MiB decoded. Scale it down and try again"
    )]
    TooLarge {
        what: String,
        width: u32,
        height: u32,
        limit: u32,
        max_mib: u64,
    },

    /// The image is too small to show a face.
    #[error(
        "{what}: the image is {width} × {height} pixels; a face photo needs at least \
         {min} pixels on each side"
    )]
    TooSmall {
        what: String,
        width: u32,
        height: u32,
        min: u32,
    },

    /// Neither the detector nor the landmark model found a face.
    #[error("no face found in the photo: {detail}")]
    NoFace { detail: String },

    /// A MediaPipe model file is not where it was looked for.
    #[error("{}: face model is missing. {hint}", path.display())]
    ModelMissing { path: PathBuf, hint: String },

    /// The face-normal network bundle (its manifest or graph) is not where it was looked for.
    #[error("{}: the face-normal network is missing. {hint}", path.display())]
    NetworkMissing { path: PathBuf, hint: String },

    /// The face-normal network bundle is there but unusable: a corrupt or wrong manifest,
    /// a graph ONNX Runtime cannot open, or inputs and outputs of the wrong names or shapes.
    #[error("{}: not a usable face-normal network: {message}", path.display())]
    BadNetwork { path: PathBuf, message: String },

    /// A normal map or mask could not be written.
    #[error("{}: cannot write the file: {message}", path.display())]
    Write { path: PathBuf, message: String },

    /// The face model could not be fitted to the landmarks (bad input, a face model of
    /// the wrong kind, a failed solve).
    #[error("cannot fit the face to the photo: {0}")]
    Fit(String),

    /// The normals could not be baked onto the face's UV map.
    #[error("cannot bake the normal map: {0}")]
    Bake(String),

    /// The caller asked to stop.
    #[error("cancelled")]
    Cancelled,

    /// ONNX Runtime could not be loaded, a model could not be opened, or inference failed.
    #[error("{0}")]
    Runtime(String),
}

impl From<mien_model::ModelError> for PhotoError {
    fn from(e: mien_model::ModelError) -> Self {
        PhotoError::Runtime(e.to_string())
    }
}
