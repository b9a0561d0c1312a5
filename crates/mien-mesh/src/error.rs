//! Typed errors of the mesh crate.

/// Everything that can go wrong when loading, validating or processing a mesh.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("the mesh has no vertices or no triangles")]
    Empty,
    #[error("{what} {index} is not a finite number (NaN or infinity)")]
    NonFinite { what: &'static str, index: usize },
    #[error(
        "triangle {triangle} refers to vertex {index}, but the mesh has only {vertex_count} vertices"
    )]
    IndexOutOfRange {
        triangle: usize,
        index: u64,
        vertex_count: usize,
    },
    #[error("{what} attribute has {len} entries for {vertex_count} vertices")]
    AttributeLength {
        what: &'static str,
        len: usize,
        vertex_count: usize,
    },
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{format} parse error: {message}")]
    Parse {
        format: &'static str,
        message: String,
    },
    #[error("unsupported file format: {0}")]
    UnsupportedFormat(String),
    #[error("the file is too large: {what} = {count} exceeds the limit of {limit}")]
    TooLarge {
        what: &'static str,
        count: u64,
        limit: u64,
    },
    #[error("{what}: needs at least {needed} points, got {got}")]
    TooFewPoints {
        what: &'static str,
        needed: usize,
        got: usize,
    },
    #[error("{what} and {other} have different lengths ({len} and {other_len})")]
    LengthMismatch {
        what: &'static str,
        len: usize,
        other: &'static str,
        other_len: usize,
    },
    #[error("degenerate input: {0}")]
    Degenerate(String),
    #[error("{0}")]
    Invalid(String),
}
