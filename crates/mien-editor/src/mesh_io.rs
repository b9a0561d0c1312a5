//! The app's bridge to `mien-mesh`: reading files into [`MeshEntry`]s (with the unit
//! bookkeeping the UI shows) and the default face. Runs on loader threads.
//!
//! Must not depend on egui or the GPU.

use std::path::Path;

use anyhow::Context as _;
use mien_mesh::{LengthUnit, LoadOptions, MeshFormat, TriangleMesh, UnitSource};

use crate::document::{MeshEntry, MeshSource, UnitInfo, UnitSetting};
use crate::loader::display_name;

/// Grid resolution of the default face (`(r + 1)²` vertices).
const DEFAULT_FACE_RESOLUTION: u32 = 160;

/// The name and mesh of the built-in default face (procedural, no external data).
pub fn default_face() -> (&'static str, TriangleMesh) {
    (
        "Default face",
        mien_mesh::procedural::face_like(DEFAULT_FACE_RESOLUTION),
    )
}

/// Reads a mesh file, converts it to millimetres and prepares it for display (normals
/// and, where UVs exist, tangents are computed here, off the UI thread).
pub fn load_file(path: &Path, units: UnitSetting) -> anyhow::Result<MeshEntry> {
    let options = LoadOptions {
        units: units.choice(),
        ..LoadOptions::default()
    };
    let loaded = mien_mesh::load_mesh(path, &options)?;

    let declared = matches!(loaded.format, MeshFormat::Glb | MeshFormat::Gltf);
    // What "Auto" resolves to for this file: the format's declared unit (glTF: metres)
    // or the size heuristic.
    let auto_unit = if declared {
        LengthUnit::Metre
    } else {
        loaded.detected_units
    };
    let applied = loaded.source_units;
    let units_info = UnitInfo {
        setting: units,
        detected: Some(auto_unit),
        declared_by: declared.then(|| loaded.format.name()),
        builtin: false,
        applied,
    };
    if loaded.unit_source == UnitSource::Override && units == UnitSetting::Auto {
        log::warn!("loader reports an override although Auto was requested");
    }

    let mut warnings = loaded.warnings;
    let mut mesh = loaded.mesh;
    prepare_for_display(&mut mesh, &mut warnings);

    let mut entry = MeshEntry::new(
        display_name(path),
        MeshSource::File(path.to_path_buf()),
        mesh,
        units_info,
    );
    entry.warnings = warnings;
    if entry.bounds.is_none() {
        return Err(mien_mesh::MeshError::Empty).context("the mesh has no vertices");
    }
    Ok(entry)
}

/// Computes missing normals and tangents so the renderer need not do it on the UI thread.
fn prepare_for_display(mesh: &mut TriangleMesh, warnings: &mut Vec<String>) {
    if mesh.normals.is_none()
        && let Err(e) = mesh.recompute_normals()
    {
        warnings.push(format!("could not compute normals: {e}"));
    }
    if mesh.uvs.is_some()
        && mesh.tangents.is_none()
        && let Err(e) = mesh.compute_tangents()
    {
        warnings.push(format!("could not compute tangents: {e}"));
    }
}
