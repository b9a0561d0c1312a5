//! Wavefront OBJ export of a face (geometry only: OBJ has no blendshapes).
//!
//! A thin layer over mien-mesh's OBJ writer ([`mien_mesh::write_obj`]) that adds what an
//! export needs: the same input validation as GLB export, the choice of attributes, area-
//! weighted normals when the mesh has none, and an atomic file write.
//!
//! Positions are written in **millimetres** by default (mien's unit, what most DCC OBJ
//! importers treat as "unitless"), or in any [`LengthUnit`] (metres for glTF-scale
//! tools); the writer's header comment names the unit. UVs keep the OBJ convention
//! (origin bottom-left), so they are written unchanged. Every attribute is per vertex, so
//! faces are written `f a/a/a` with one index. Numbers use Rust's shortest round-trip
//! formatting, so reading the file back gives the same `f32` values (in that unit).

use std::borrow::Cow;
use std::path::Path;

use mien_mesh::{LengthUnit, ObjWriteOptions, TriangleMesh};

use crate::{GltfError, file, validate};

/// OBJ export settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjOptions {
    /// Unit of the written positions (the mesh is in mm).
    pub unit: LengthUnit,
    /// Write `vt` lines (when the mesh has UVs).
    pub uvs: bool,
    /// Write `vn` lines: the mesh's normals, or area-weighted ones when it has none.
    pub normals: bool,
}

impl Default for ObjOptions {
    fn default() -> Self {
        ObjOptions {
            unit: LengthUnit::Millimetre,
            uvs: true,
            normals: true,
        }
    }
}

/// The OBJ text of `mesh` (validated first: empty or non-finite meshes are refused).
pub fn export_obj(mesh: &TriangleMesh, options: &ObjOptions) -> Result<Vec<u8>, GltfError> {
    validate::validate_mesh(mesh)?;
    let mut mesh = Cow::Borrowed(mesh);
    if !options.uvs && mesh.uvs.is_some() {
        mesh.to_mut().uvs = None;
    }
    if !options.normals && mesh.normals.is_some() {
        mesh.to_mut().normals = None;
    }
    if options.normals && mesh.normals.is_none() {
        mesh.to_mut().recompute_normals()?;
    }
    let mut out = Vec::with_capacity(mesh.vertex_count() * 96 + mesh.triangle_count() * 40);
    mien_mesh::write_obj(
        &mut out,
        &mesh,
        &ObjWriteOptions {
            units: options.unit,
        },
    )?;
    Ok(out)
}

/// Writes [`export_obj`]'s text to `path` atomically (temporary file, then rename);
/// on any error the file at `path` is left as it was.
pub fn write_obj(
    path: impl AsRef<Path>,
    mesh: &TriangleMesh,
    options: &ObjOptions,
) -> Result<(), GltfError> {
    let text = export_obj(mesh, options)?;
    file::write_atomically(path.as_ref(), &text)
}
