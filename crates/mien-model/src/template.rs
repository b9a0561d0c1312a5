//! Reading a bundle's template mesh (`template.obj`) and checking it against the manifest.
//!
//! The template is an OBJ with positions in mm (no unit detection: bundles are mm by
//! definition) and one `vt` per vertex, so vertex `i` of the file is vertex `i` of every
//! decoded mesh (`vertices[3 i .. 3 i + 3]`). It is read with `mien_mesh::load_mesh`,
//! which keeps the file's vertex order and appends a vertex for every extra
//! (position, uv, normal) combination at a seam; a template with seams would break the
//! one-to-one correspondence with the decoder output, so it is refused.

use std::path::Path;

use mien_mesh::{LengthUnit, LoadOptions, TriangleMesh, UnitChoice, load_mesh};

use crate::ModelError;
use crate::manifest::TemplateSpec;

/// Reads `path` (mm) and checks vertex and triangle counts against `spec`.
pub(crate) fn load(path: &Path, spec: &TemplateSpec) -> Result<TriangleMesh, ModelError> {
    let fail = |message: String| ModelError::Template {
        path: path.to_path_buf(),
        message,
    };
    let options = LoadOptions {
        units: UnitChoice::Fixed(LengthUnit::Millimetre),
        ..LoadOptions::default()
    };
    let loaded = load_mesh(path, &options).map_err(|e| fail(e.to_string()))?;
    if loaded.mesh.vertex_count() != loaded.source_vertex_count {
        return Err(fail(format!(
            "has UV or normal seams: its {} vertices become {} when split per (position, uv, normal); \
             a template needs exactly one vt per vertex",
            loaded.source_vertex_count,
            loaded.mesh.vertex_count()
        )));
    }
    let mesh = loaded.mesh;
    if mesh.vertex_count() != spec.vertex_count {
        return Err(fail(format!(
            "has {} vertices, manifest.json template.vertex_count says {}",
            mesh.vertex_count(),
            spec.vertex_count
        )));
    }
    if mesh.triangle_count() != spec.triangle_count {
        return Err(fail(format!(
            "has {} triangles, manifest.json template.triangle_count says {}",
            mesh.triangle_count(),
            spec.triangle_count
        )));
    }
    mesh.validate().map_err(|e| fail(e.to_string()))?;
    Ok(mesh)
}
