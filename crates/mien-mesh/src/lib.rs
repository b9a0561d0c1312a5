//! `mien-mesh`: CPU geometry for mien.
//!
//! Owns the [`TriangleMesh`] type (millimetres, +y up, +z out of the face) and the
//! algorithms on it: loading OBJ/PLY/glTF with unit detection ([`load_mesh`]), writing
//! OBJ and PLY (the project's only OBJ writer, [`write_obj`]), atomic file writes
//! ([`io::write_atomically`], on `tempfile`), normals, tangents, the cotangent Laplacian,
//! a BVH for closest-point queries, rigid alignment and ICP.
//!
//! glTF *reading* ([`io::glb`]) lives here rather than in `mien-gltf` (which writes
//! glTF): it needs only the `gltf` crate, produces a plain [`TriangleMesh`], and is one
//! reader behind [`load_mesh`], sharing its limits, validation, unit handling and
//! file-vertex mapping with OBJ and PLY. `mien-gltf` depends on this crate, so the
//! load-by-extension entry point could not move up without a third crate, and
//! `mien-model` (templates) and the fuzzers load meshes through this crate alone.
//!
//! Must not depend on any GUI or GPU crate (egui, eframe, wgpu) nor on the model crate:
//! everything here runs headless and is shared by the renderer, the model runtime, the
//! registration code and the command-line tools.
//!
//! Modules (one algorithm each): [`io`] (with [`io::obj`], [`io::ply`], [`io::glb`]),
//! [`units`], [`normals`], [`tangents`], [`cotan_laplacian`], [`bvh`],
//! [`closest_point`], [`svd3`], [`kabsch`], [`cholesky`], [`icp`],
//! [`rigid_transform`], [`procedural`].

pub mod bvh;
pub mod cholesky;
pub mod closest_point;
pub mod cotan_laplacian;
mod error;
pub mod heightmap;
pub mod icp;
pub mod io;
pub mod kabsch;
mod mesh;
pub mod normals;
pub mod procedural;
pub mod rigid_transform;
pub mod svd3;
pub mod tangents;
pub mod units;

pub use bvh::Bvh;
pub use closest_point::{ClosestHit, closest_point_on_triangle};
pub use cotan_laplacian::{CotanLaplacian, CotanOptions, cotan_laplacian};
pub use error::MeshError;
pub use icp::{IcpOptions, IcpResult, IcpStop, IcpTarget, IcpWorkspace, icp_point_to_plane};
pub use io::{
    LoadOptions, LoadedMesh, MeshFormat, ObjNormals, ObjWriteOptions, PlyEncoding, PlyWriteOptions,
    load_mesh, load_mesh_from_bytes, save_obj, save_ply, write_obj, write_ply,
};
pub use kabsch::{KabschOptions, KabschResult, kabsch};
pub use mesh::{Aabb, TriangleMesh};
pub use normals::{compute_face_normals, compute_vertex_normals, face_normals, vertex_normals};
pub use rigid_transform::RigidTransform;
pub use tangents::compute_tangents;
pub use units::{LengthUnit, UnitChoice, UnitSource, detect_length_unit};
