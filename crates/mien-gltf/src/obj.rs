//! Wavefront OBJ export of a face (geometry only: OBJ has no blendshapes).
//!
//! Positions are written in **millimetres** by default (mien's unit, what most DCC OBJ
//! importers treat as "unitless"), or in metres with [`ObjUnit::Metres`]; a header
//! comment names the unit. UVs keep the OBJ convention (origin bottom-left), so they are
//! written unchanged. Normals are the mesh's, or area-weighted ones when it has none.
//! Every attribute is per vertex, so faces are written `f a/a/a` with one index.
//! Numbers use Rust's shortest round-trip formatting, so reading the file back gives the
//! same `f32` values (in the chosen unit).

use std::fmt::Write as _;
use std::path::Path;

use mien_mesh::TriangleMesh;

use crate::input::MM_TO_M;
use crate::normals::{area_weighted_normals, unit_or};
use crate::{GltfError, file, validate};

/// Length unit of OBJ positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObjUnit {
    #[default]
    Millimetres,
    Metres,
}

/// OBJ writer settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjOptions {
    pub unit: ObjUnit,
    /// Write `vt` lines (when the mesh has UVs).
    pub uvs: bool,
    /// Write `vn` lines.
    pub normals: bool,
    /// `o` line; none when `None`.
    pub object_name: Option<String>,
}

impl Default for ObjOptions {
    fn default() -> Self {
        ObjOptions { unit: ObjUnit::Millimetres, uvs: true, normals: true, object_name: None }
    }
}

/// The OBJ text of `mesh` (validated first: empty or non-finite meshes are refused).
pub fn export_obj(mesh: &TriangleMesh, options: &ObjOptions) -> Result<String, GltfError> {
    validate::validate_mesh(mesh)?;
    let (scale, unit) = match options.unit {
        ObjUnit::Millimetres => (1.0, "millimetres"),
        ObjUnit::Metres => (MM_TO_M, "metres"),
    };
    let n = mesh.vertex_count();
    let mut out = String::with_capacity(n * 96 + mesh.triangle_count() * 40);
    // `write!` into a String cannot fail.
    let _ = writeln!(out, "# mien face, positions in {unit}, +y up, +z out of the face");
    let _ = writeln!(out, "# {} vertices, {} triangles", n, mesh.triangle_count());
    if let Some(name) = &options.object_name {
        let _ = writeln!(out, "o {}", name.replace(['\n', '\r'], " "));
    }
    for p in &mesh.positions {
        let p = *p * scale;
        let _ = writeln!(out, "v {} {} {}", p.x, p.y, p.z);
    }
    let uvs = mesh.uvs.as_ref().filter(|_| options.uvs);
    if let Some(uvs) = uvs {
        for uv in uvs {
            let _ = writeln!(out, "vt {} {}", uv.x, uv.y);
        }
    }
    let normals = options.normals.then(|| {
        let mut computed = Vec::new();
        area_weighted_normals(&mesh.positions, &mesh.triangles, &mut computed);
        match &mesh.normals {
            Some(given) => given.iter().zip(&computed).map(|(&g, &c)| unit_or(g, c)).collect(),
            None => computed,
        }
    });
    if let Some(normals) = &normals {
        for nrm in normals {
            let _ = writeln!(out, "vn {} {} {}", nrm.x, nrm.y, nrm.z);
        }
    }
    for tri in &mesh.triangles {
        let [a, b, c] = tri.map(|i| i + 1);
        let _ = match (uvs.is_some(), normals.is_some()) {
            (true, true) => writeln!(out, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}"),
            (true, false) => writeln!(out, "f {a}/{a} {b}/{b} {c}/{c}"),
            (false, true) => writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}"),
            (false, false) => writeln!(out, "f {a} {b} {c}"),
        };
    }
    Ok(out)
}

/// Writes [`export_obj`]'s text to `path` atomically (temporary file, then rename).
pub fn write_obj(path: impl AsRef<Path>, mesh: &TriangleMesh, options: &ObjOptions) -> Result<(), GltfError> {
    let text = export_obj(mesh, options)?;
    file::write_atomically(path.as_ref(), text.as_bytes())
}
