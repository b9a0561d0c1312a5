//! Typed errors of the export crate.
//!
//! Every input problem is found by [`crate::validate`] before a single byte is produced,
//! so an error means nothing was written. Messages name the offending attribute, target,
//! key or index so the editor can show them as they are.

use std::path::PathBuf;

use mien_mesh::MeshError;

/// Everything that can go wrong when exporting a face to glTF/GLB.
#[derive(Debug, thiserror::Error)]
pub enum GltfError {
    /// The mesh has no vertices or no triangles.
    #[error("the mesh is empty: it has {vertices} vertices and {triangles} triangles")]
    EmptyMesh { vertices: usize, triangles: usize },

    /// A NaN or an infinity in an input array (`what` names the array, e.g. `position`
    /// or `morph target "jawOpen" position`).
    #[error("{what} {index} is not a finite number (NaN or infinity)")]
    NonFinite { what: String, index: usize },

    /// A structural problem of the mesh (index out of range, attribute length).
    #[error("invalid mesh: {0}")]
    Mesh(#[from] MeshError),

    /// A morph target does not have one position per mesh vertex.
    #[error(
        "morph target \"{target}\" has {len} positions, but the mesh has {vertex_count} vertices"
    )]
    MorphVertexCount {
        target: String,
        len: usize,
        vertex_count: usize,
    },

    /// A morph target has an empty (or all-whitespace) name.
    #[error("morph target {index} has an empty name")]
    EmptyTargetName { index: usize },

    /// Two morph targets share a name (Blender and three.js address targets by name).
    #[error("morph targets {first} and {second} are both named \"{name}\"")]
    DuplicateTargetName {
        name: String,
        first: usize,
        second: usize,
    },

    /// The normal map is not a PNG file (signature or header missing).
    #[error("the normal map is not a PNG image: {reason}")]
    NormalMapNotPng { reason: &'static str },

    /// A normal map was given but the mesh has no texture coordinates to map it with.
    #[error("a normal map needs texture coordinates, but the mesh has no UVs")]
    NormalMapWithoutUvs,

    /// A material parameter is outside its glTF range.
    #[error("material {what} = {value} is outside [0, 1] (or not finite)")]
    MaterialOutOfRange { what: &'static str, value: f32 },

    /// An animation problem (`reason` says which key or value).
    #[error("animation \"{name}\": {reason}")]
    Animation { name: String, reason: String },

    /// The result would not fit a GLB container (32-bit lengths) or a glTF index.
    #[error("the export is too large: {what} is {size}, the limit is {limit}")]
    TooLarge {
        what: &'static str,
        size: u64,
        limit: u64,
    },

    /// Serialising the glTF JSON failed.
    #[error("cannot serialise the glTF JSON: {0}")]
    Json(#[from] serde_json::Error),

    /// Writing the output file failed (the original file, if any, is left untouched).
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
