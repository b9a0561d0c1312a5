//! Typed errors of the rig crate; messages are meant to be shown to the user as they are.

use std::path::PathBuf;

/// Everything that can go wrong when baking or exporting a rig.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The model refused the codes or failed to evaluate them.
    #[error("{0}")]
    Model(#[from] mien_model::ModelError),

    /// The codes belong to another model (their factors differ from the bundle's).
    #[error("the codes do not fit this model: {0}")]
    CodesMismatch(String),

    /// A requested preset group does not exist in the bundle.
    #[error("the model has no preset group {group:?}; it has: {known}")]
    UnknownGroup { group: String, known: String },

    /// Nothing to bake.
    #[error("no presets to bake (groups: {groups}); the model's preset groups are: {known}")]
    NoPresets { groups: String, known: String },

    /// The model produced a NaN or an infinite coordinate.
    #[error("the model produced a non-finite vertex coordinate for {what} (vertex {vertex})")]
    NonFiniteOutput { what: String, vertex: usize },

    /// A bake option is out of range.
    #[error("invalid bake option: {0}")]
    Options(String),

    /// Normals or tangents of the baked face could not be computed.
    #[error("geometry of the baked face: {0}")]
    Mesh(#[from] mien_mesh::MeshError),

    /// The GLB export failed (nothing was written).
    #[error("{}: export failed: {source}", path.display())]
    Export {
        path: PathBuf,
        #[source]
        source: mien_gltf::GltfError,
    },

    /// The OBJ export failed (that file was not written).
    #[error("{}: export failed: {source}", path.display())]
    ExportObj {
        path: PathBuf,
        #[source]
        source: mien_mesh::MeshError,
    },
}
