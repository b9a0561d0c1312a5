//! `mien-gltf`: glTF 2.0 (GLB) export of mien faces with blendshapes.
//!
//! Owns turning a face — the neutral [`TriangleMesh`](mien_mesh::TriangleMesh) of the
//! current identity, its blendshapes as absolute morph targets, a normal map, a base
//! colour, an optional keyframed animation of the blendshape weights and of the node's
//! rotation and translation (a registered scan sequence's head motion) — into a GLB
//! file that Blender, three.js and the Khronos validator accept. (OBJ, which has no
//! blendshapes, is written by `mien_mesh::io::obj`, the project's one OBJ writer; glTF
//! *reading* is `mien_mesh::io::glb`, next to the other readers of `mien_mesh::load_mesh`.)
//!
//! Units and conventions: inputs are in **millimetres** (mien's unit, +y up, +z out of
//! the face, triangles counter-clockwise from outside); glTF requires **metres**, so
//! positions and morph deltas are scaled by 0.001 on export. Input UVs have their origin
//! bottom-left (OBJ convention); glTF's is top-left, so GLB export writes `v' = 1 − v`. Target names go to
//! `mesh.extras.targetNames`, the de-facto convention Blender and three.js read.
//!
//! Every input is validated before anything is built ([`validate`]); a failure is a typed
//! [`GltfError`] and nothing is written. [`write_glb`] writes a temporary file and renames
//! it (`mien_mesh::io::write_atomically`), so a failed export never leaves a half-written
//! user file.
//!
//! Must not depend on egui, eframe, wgpu, the app or the model crate: it is driven by
//! plain meshes and runs headless.
//!
//! ```
//! use glam::{Vec2, Vec3};
//! use mien_gltf::{GltfExport, GltfOptions, MorphTarget, export_glb};
//! use mien_mesh::TriangleMesh;
//!
//! let mesh = TriangleMesh {
//!     positions: vec![Vec3::ZERO, Vec3::new(10.0, 0.0, 0.0), Vec3::new(0.0, 10.0, 0.0)],
//!     triangles: vec![[0, 1, 2]],
//!     uvs: Some(vec![Vec2::ZERO, Vec2::X, Vec2::Y]),
//!     ..Default::default()
//! };
//! let mut export = GltfExport::new("face", &mesh);
//! let mut smile = mesh.positions.clone();
//! smile[2].z += 2.0; // mm
//! export.morph_targets.push(MorphTarget { name: "smile".into(), positions: smile });
//! let glb = export_glb(&export, &GltfOptions::default())?;
//! assert_eq!(&glb[..4], b"glTF");
//! # Ok::<(), mien_gltf::GltfError>(())
//! ```

mod animation;
mod buffer;
mod document;
mod error;
mod file;
mod glb;
mod input;
mod material;
mod morph;
mod validate;

use std::path::Path;

pub use error::GltfError;
pub use input::{
    DEFAULT_BASE_COLOR, GltfExport, GltfOptions, MM_TO_M, MorphStorage, MorphTarget, NodeAnimation,
    NodePose, NormalMap, WeightAnimation,
};
pub use validate::validate;

/// Exports `export` as a GLB 2.0 file in memory (validated first).
pub fn export_glb(export: &GltfExport<'_>, options: &GltfOptions) -> Result<Vec<u8>, GltfError> {
    validate(export, options)?;
    let doc = document::build(export, options)?;
    let json = doc.root.to_vec()?;
    glb::encode(&json, &doc.bin)
}

/// Exports `export` and writes it to `path` atomically (temporary file, then rename);
/// on any error the file at `path` is left as it was.
pub fn write_glb(
    path: impl AsRef<Path>,
    export: &GltfExport<'_>,
    options: &GltfOptions,
) -> Result<(), GltfError> {
    let glb = export_glb(export, options)?;
    file::write_atomically(path.as_ref(), &glb)
}
