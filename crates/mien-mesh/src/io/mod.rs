//! Loading meshes (OBJ, PLY ASCII and binary, glTF/GLB) and saving them (OBJ, PLY),
//! with unit handling.
//!
//! Objective: turn a file (or bytes) into a validated [`TriangleMesh`] in millimetres,
//! telling the caller which unit was assumed and why, so the UI can show it and let the
//! user override it.
//!
//! Pipeline of [`load_mesh`] / [`load_mesh_from_bytes`]:
//! 1. parse with the format's reader (limits from [`LoadOptions`] are enforced *before*
//!    large allocations; declared counts are checked against the file size);
//! 2. [`TriangleMesh::validate`]: NaN/∞ coordinates → [`MeshError::NonFinite`] naming the
//!    vertex, no triangles → [`MeshError::Empty`], bad index →
//!    [`MeshError::IndexOutOfRange`] naming the triangle;
//! 3. units: the raw bounding-box diagonal gives [`LoadedMesh::detected_units`]
//!    ([`crate::units`]); the applied unit is the override if any, else the format's
//!    declared unit (glTF: metres), else the detected one; positions are scaled to mm;
//! 4. degenerate triangles are kept and counted, with a warning.
//!
//! Vertex order: vertex `i < source_vertex_count` of the result is vertex `i` of the file
//! (OBJ `v` lines, PLY vertex elements, glTF primitives concatenated in scene order).
//! Where an OBJ file has seams (one position used with several UVs/normals), the extra
//! copies are appended after them and [`LoadedMesh::source_vertex`] maps every vertex
//! back to its file vertex — the model crate relies on this to keep the ICT topology.

use std::path::Path;

use crate::units::{
    LengthUnit, UnitChoice, UnitSource, detect_length_unit, is_plausible_face_diagonal_mm,
};
use crate::{MeshError, TriangleMesh};

pub mod atomic_write;
pub mod glb;
pub mod obj;
pub mod ply;

pub use atomic_write::{AtomicWriteError, write_atomically};
pub use obj::{ObjNormals, ObjWriteOptions, save_obj, write_obj};
pub use ply::{PlyEncoding, PlyWriteOptions, save_ply, write_ply};

/// File formats the loader understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeshFormat {
    /// Wavefront OBJ (text).
    Obj,
    /// Stanford PLY (ASCII, binary little- or big-endian).
    Ply,
    /// Binary glTF 2.0 container.
    Glb,
    /// glTF 2.0 JSON (buffers embedded as data URIs, or next to the file for [`load_mesh`]).
    Gltf,
}

impl MeshFormat {
    /// The format for a file extension (case-insensitive, without the dot).
    pub fn from_extension(ext: &str) -> Option<Self> {
        match ext.to_ascii_lowercase().as_str() {
            "obj" => Some(Self::Obj),
            "ply" => Some(Self::Ply),
            "glb" => Some(Self::Glb),
            "gltf" => Some(Self::Gltf),
            _ => None,
        }
    }

    /// The format recognised from the first bytes ("ply", "glTF", a JSON object), if any.
    /// OBJ has no magic number and is never sniffed.
    pub fn sniff(bytes: &[u8]) -> Option<Self> {
        if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
            return Some(Self::Ply);
        }
        if bytes.starts_with(b"glTF") {
            return Some(Self::Glb);
        }
        let first = bytes.iter().find(|b| !b.is_ascii_whitespace());
        (first == Some(&b'{')).then_some(Self::Gltf)
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Obj => "OBJ",
            Self::Ply => "PLY",
            Self::Glb => "GLB",
            Self::Gltf => "glTF",
        }
    }
}

/// Options of [`load_mesh`] / [`load_mesh_from_bytes`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadOptions {
    /// Unit of the file's coordinates: automatic (format / detection) or forced.
    pub units: UnitChoice,
    /// Refuse files with more triangles than this (after triangulation).
    pub max_triangles: u64,
    /// Refuse files with more vertices than this.
    pub max_vertices: u64,
    /// Refuse files larger than this many bytes.
    pub max_file_bytes: u64,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            units: UnitChoice::Auto,
            max_triangles: 20_000_000,
            max_vertices: 20_000_000,
            max_file_bytes: 4 << 30,
        }
    }
}

/// A loaded mesh in millimetres and what the loader decided about it.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedMesh {
    /// The mesh, positions in mm.
    pub mesh: TriangleMesh,
    pub format: MeshFormat,
    /// The unit the file's coordinates were interpreted in (positions were multiplied by
    /// its [`LengthUnit::mm_per_unit`]).
    pub source_units: LengthUnit,
    /// What the size heuristic says, whatever was applied.
    pub detected_units: LengthUnit,
    /// Why `source_units` was chosen.
    pub unit_source: UnitSource,
    /// Bounding-box diagonal of the raw file coordinates (file units).
    pub raw_diagonal: f32,
    /// For every vertex of `mesh`, the index of the file vertex it comes from.
    pub source_vertex: Vec<u32>,
    /// Number of vertices in the file; vertices `0..source_vertex_count` are the file's.
    pub source_vertex_count: usize,
    /// Triangles with repeated indices or zero area (kept in the mesh).
    pub degenerate_triangles: usize,
    /// Human-readable notes about anything unusual (skipped data, implausible size…).
    pub warnings: Vec<String>,
}

impl LoadedMesh {
    /// Whether the applied unit came from the size heuristic.
    pub fn unit_was_detected(&self) -> bool {
        self.unit_source == UnitSource::Detected
    }

    /// Re-interprets the file in `unit` (e.g. after the user overrides the unit):
    /// rescales the positions and records the override.
    pub fn reinterpret_units(&mut self, unit: LengthUnit) {
        let factor = unit.mm_per_unit() / self.source_units.mm_per_unit();
        if factor != 1.0 {
            self.mesh.scale(factor);
        }
        self.source_units = unit;
        self.unit_source = UnitSource::Override;
    }
}

/// What a format reader produces: the mesh in file units plus bookkeeping.
#[derive(Debug, Default)]
pub(crate) struct ParsedMesh {
    pub mesh: TriangleMesh,
    /// File vertex of each vertex; empty means the identity.
    pub source_vertex: Vec<u32>,
    pub source_vertex_count: usize,
    /// The unit the format declares (glTF: metres).
    pub declared_unit: Option<LengthUnit>,
    pub warnings: Vec<String>,
}

pub(crate) fn parse_error(format: &'static str, message: impl Into<String>) -> MeshError {
    MeshError::Parse {
        format,
        message: message.into(),
    }
}

pub(crate) fn check_limit(what: &'static str, count: u64, limit: u64) -> Result<(), MeshError> {
    if count > limit {
        Err(MeshError::TooLarge { what, count, limit })
    } else {
        Ok(())
    }
}

/// Loads a mesh file. The format is recognised from the content (PLY, GLB, glTF JSON)
/// or else from the extension; a `.gltf` file may reference buffers next to it.
pub fn load_mesh(path: impl AsRef<Path>, options: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    let path = path.as_ref();
    let io_err = |source| MeshError::Io {
        path: path.display().to_string(),
        source,
    };
    let size = std::fs::metadata(path).map_err(io_err)?.len();
    check_limit("file bytes", size, options.max_file_bytes)?;
    let bytes = std::fs::read(path).map_err(io_err)?;
    let by_extension = path
        .extension()
        .and_then(|e| e.to_str())
        .and_then(MeshFormat::from_extension);
    let sniffed = MeshFormat::sniff(&bytes);
    let format = match (sniffed, by_extension) {
        (Some(f), _) => f,
        (None, Some(MeshFormat::Obj)) => MeshFormat::Obj,
        (None, Some(f)) => {
            return Err(parse_error(
                f.name(),
                format!("{} does not start like a {} file", path.display(), f.name()),
            ));
        }
        (None, None) => {
            return Err(MeshError::UnsupportedFormat(format!(
                "{} (expected .obj, .ply, .glb or .gltf)",
                path.display()
            )));
        }
    };
    let base = path.parent().map(|p| {
        if p.as_os_str().is_empty() {
            Path::new(".")
        } else {
            p
        }
    });
    let mut loaded = load_impl(&bytes, format, base, options)?;
    if let (Some(s), Some(e)) = (sniffed, by_extension)
        && s != e
    {
        loaded.warnings.push(format!(
            "the file extension says {} but the content is {}",
            e.name(),
            s.name()
        ));
    }
    Ok(loaded)
}

/// Loads a mesh from bytes in a known format. glTF JSON must embed its buffers (data URIs).
pub fn load_mesh_from_bytes(
    bytes: &[u8],
    format: MeshFormat,
    options: &LoadOptions,
) -> Result<LoadedMesh, MeshError> {
    check_limit("file bytes", bytes.len() as u64, options.max_file_bytes)?;
    load_impl(bytes, format, None, options)
}

fn load_impl(
    bytes: &[u8],
    format: MeshFormat,
    base: Option<&Path>,
    options: &LoadOptions,
) -> Result<LoadedMesh, MeshError> {
    let parsed = match format {
        MeshFormat::Obj => obj::parse_obj(bytes, options)?,
        MeshFormat::Ply => ply::parse_ply(bytes, options)?,
        MeshFormat::Glb | MeshFormat::Gltf => glb::parse_gltf(bytes, base, options)?,
    };
    finish(parsed, format, options)
}

fn finish(
    parsed: ParsedMesh,
    format: MeshFormat,
    options: &LoadOptions,
) -> Result<LoadedMesh, MeshError> {
    let ParsedMesh {
        mut mesh,
        mut source_vertex,
        source_vertex_count,
        declared_unit,
        mut warnings,
    } = parsed;
    check_limit(
        "vertices",
        mesh.positions.len() as u64,
        options.max_vertices,
    )?;
    check_limit(
        "triangles",
        mesh.triangles.len() as u64,
        options.max_triangles,
    )?;
    mesh.validate()?;
    let raw_diagonal = mesh.bounds().map_or(0.0, |b| b.diagonal());
    if !raw_diagonal.is_finite() {
        return Err(MeshError::Invalid(
            "the mesh is too large to measure (coordinates overflow)".into(),
        ));
    }
    let detected_units = detect_length_unit(raw_diagonal);
    let (source_units, unit_source) = match (options.units, declared_unit) {
        (UnitChoice::Fixed(u), _) => (u, UnitSource::Override),
        (UnitChoice::Auto, Some(u)) => (u, UnitSource::FormatSpecification),
        (UnitChoice::Auto, None) => (detected_units, UnitSource::Detected),
    };
    if unit_source == UnitSource::FormatSpecification && detected_units != source_units {
        warnings.push(format!(
            "{} files are in {} by specification, but the size ({raw_diagonal} across) looks like {}; override the unit if the mesh looks wrong",
            format.name(),
            source_units,
            detected_units
        ));
    }
    let factor = source_units.mm_per_unit();
    if factor != 1.0 {
        mesh.scale(factor);
    }
    let diagonal_mm = raw_diagonal * factor;
    if !is_plausible_face_diagonal_mm(diagonal_mm) {
        warnings.push(format!(
            "the mesh is {diagonal_mm:.1} mm across, which is unusual for a face or head; check the unit ({source_units})"
        ));
    }
    let degenerate_triangles = mesh.count_degenerate_triangles();
    if degenerate_triangles > 0 {
        warnings.push(format!("{degenerate_triangles} degenerate triangle(s) (repeated vertices or zero area) were kept"));
    }
    if source_vertex.is_empty() {
        source_vertex = (0..mesh.positions.len() as u32).collect();
    }
    Ok(LoadedMesh {
        mesh,
        format,
        source_units,
        detected_units,
        unit_source,
        raw_diagonal,
        source_vertex,
        source_vertex_count,
        degenerate_triangles,
        warnings,
    })
}
