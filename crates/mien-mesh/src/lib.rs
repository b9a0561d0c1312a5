//! `mien-mesh`: CPU geometry for mien.
//!
//! Owns the [`TriangleMesh`] type (millimetres, +y up, +z out of the face) and the
//! algorithms on it: loading OBJ/PLY/GLB with unit detection, normals, tangents, the
//! cotangent Laplacian, a BVH for closest-point queries, rigid alignment and ICP.
//!
//! Must not depend on any GUI or GPU crate (egui, eframe, wgpu) nor on the model crate:
//! everything here runs headless and is shared by the renderer, the model runtime, the
//! registration code and the command-line tools.

mod error;
pub mod heightmap;
mod mesh;

pub use error::MeshError;
pub use mesh::{Aabb, TriangleMesh};
