//! A raw scan ready for registration: loaded in millimetres, with vertex normals, a BVH
//! and face normals for closest-point queries.
//!
//! Scans are kept in their own frame (the scanner's axes, converted to mm); the pipeline
//! estimates `scan_from_model` instead of moving the scan.

use std::path::Path;

use glam::Vec3;
use mien_mesh::{
    IcpTarget, LengthUnit, LoadOptions, TriangleMesh, UnitChoice, UnitSource, compute_face_normals,
    load_mesh,
};

use crate::RegisterError;

/// A scan in mm with its search structures.
#[derive(Debug, Clone)]
pub struct Scan {
    /// Display name (the file name).
    pub name: String,
    /// Positions in mm, in the scanner's frame.
    pub mesh: TriangleMesh,
    pub source_unit: LengthUnit,
    pub unit_source: UnitSource,
    /// Unit vertex normals (area-weighted, as the triangles' winding gives them).
    pub normals: Vec<Vec3>,
    /// Unit normal per triangle.
    pub face_normals: Vec<Vec3>,
    /// BVH and face normals for closest points and ICP.
    pub target: IcpTarget,
    /// Notes from loading (implausible size, skipped data...).
    pub warnings: Vec<String>,
}

/// One input frame: a loaded scan, or a file that could not be used (kept so that a
/// sequence can flag and interpolate it).
#[derive(Debug, Clone)]
pub enum FrameInput {
    Scan(Box<Scan>),
    Unusable { name: String, reason: String },
}

impl FrameInput {
    pub fn name(&self) -> &str {
        match self {
            FrameInput::Scan(s) => &s.name,
            FrameInput::Unusable { name, .. } => name,
        }
    }
}

/// Loads a scan file (OBJ, PLY, glTF/GLB) in the given units.
pub fn load_scan(path: &Path, units: UnitChoice) -> Result<Scan, RegisterError> {
    let options = LoadOptions {
        units,
        ..LoadOptions::default()
    };
    let loaded = load_mesh(path, &options).map_err(|source| RegisterError::Scan {
        path: path.to_path_buf(),
        source,
    })?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    Scan::new(
        name,
        loaded.mesh,
        loaded.source_units,
        loaded.unit_source,
        loaded.warnings,
    )
}

impl Scan {
    /// Wraps a mesh already in mm. Refuses meshes without triangles or with non-finite
    /// positions.
    pub fn new(
        name: String,
        mesh: TriangleMesh,
        source_unit: LengthUnit,
        unit_source: UnitSource,
        warnings: Vec<String>,
    ) -> Result<Scan, RegisterError> {
        let unusable = |reason: &str| RegisterError::UnusableScan {
            what: name.clone(),
            reason: reason.to_string(),
        };
        if mesh.triangles.is_empty() || mesh.positions.len() < 3 {
            return Err(unusable(
                "it has no triangles (a point cloud cannot be registered yet)",
            ));
        }
        if mesh.positions.iter().any(|p| !p.is_finite()) {
            return Err(unusable("it has non-finite vertex positions"));
        }
        mesh.validate()?;
        let mut face_normals = vec![Vec3::ZERO; mesh.triangles.len()];
        compute_face_normals(&mesh.positions, &mesh.triangles, &mut face_normals)?;
        let normals = mien_mesh::vertex_normals(&mesh.positions, &mesh.triangles)?;
        let target = IcpTarget::new(&mesh.positions, &mesh.triangles)?;
        Ok(Scan {
            name,
            mesh,
            source_unit,
            unit_source,
            normals,
            face_normals,
            target,
            warnings,
        })
    }

    /// The same scan with every triangle's winding reversed (normals inverted), for
    /// scanners that write inward-facing triangles.
    pub fn flipped(&self) -> Result<Scan, RegisterError> {
        let mut mesh = self.mesh.clone();
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
        mesh.normals = None;
        let mut warnings = self.warnings.clone();
        warnings.push("triangles face inwards: winding reversed".into());
        Scan::new(
            self.name.clone(),
            mesh,
            self.source_unit,
            self.unit_source,
            warnings,
        )
    }

    /// Area-weighted mean of the triangle normals (length ≤ 1: near 1 for a single-view
    /// scan, near 0 for a closed head).
    pub fn mean_normal(&self) -> Vec3 {
        let mut sum = Vec3::ZERO;
        let mut area = 0.0;
        for (t, n) in self.mesh.triangles.iter().zip(&self.face_normals) {
            let p = |k: usize| self.mesh.positions[t[k] as usize];
            let a = 0.5 * (p(1) - p(0)).cross(p(2) - p(0)).length();
            sum += *n * a;
            area += a;
        }
        if area > 0.0 { sum / area } else { Vec3::ZERO }
    }
}
