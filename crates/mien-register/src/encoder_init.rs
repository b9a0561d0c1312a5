//! Regression-based initialisation (thesis §4.2.2, "Frame-wise Initialization", and
//! §3.4.2): crop the scan around the nose tip, render its heightmap in the model frame
//! (`docs/heightmap.md`), regress identity and expression codes with the bundle's encoder,
//! then align the scan rigidly to the decoded face by point-to-plane ICP.
//!
//! The thesis seeds that ICP with depth-image correspondences (pixels at the same place in
//! the scan's and the decoded face's heightmaps); here the localisation already gives a
//! pose of a few mm, so ICP starts from it directly.

use std::sync::Arc;

use glam::Vec3;
use mien_mesh::heightmap::render_heightmap;
use mien_mesh::{IcpOptions, IcpTarget, IcpWorkspace, RigidTransform, icp_point_to_plane};
use mien_model::{CodeSpace, Encoder};

use crate::RegisterError;
use crate::face_model::FaceModel;
use crate::scan::Scan;

/// The scan around the face, in the model frame.
#[derive(Debug, Clone)]
pub struct Crop {
    /// Positions (model frame, mm) of the kept scan vertices.
    pub positions: Vec<Vec3>,
    /// Triangles over `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Scan vertex index of each kept vertex.
    pub scan_vertex: Vec<u32>,
}

/// Keeps the scan vertices within `radius_mm` of the model's nose tip (model frame) and
/// the triangles between them.
pub fn crop(scan: &Scan, scan_from_model: &RigidTransform, nose_tip: Vec3, radius_mm: f32) -> Crop {
    let model_from_scan = scan_from_model.inverse();
    let mut map = vec![u32::MAX; scan.mesh.positions.len()];
    let mut positions = Vec::new();
    let mut scan_vertex = Vec::new();
    for (i, p) in scan.mesh.positions.iter().enumerate() {
        let q = model_from_scan.apply(*p);
        if q.distance(nose_tip) <= radius_mm {
            map[i] = positions.len() as u32;
            positions.push(q);
            scan_vertex.push(i as u32);
        }
    }
    let triangles = scan
        .mesh
        .triangles
        .iter()
        .filter_map(|t| {
            let m = [map[t[0] as usize], map[t[1] as usize], map[t[2] as usize]];
            m.iter().all(|&v| v != u32::MAX).then_some(m)
        })
        .collect();
    Crop {
        positions,
        triangles,
        scan_vertex,
    }
}

/// Regresses `(identity, expression)` codes from the crop's heightmap.
pub fn encode(
    encoder: &mut Encoder,
    space: &Arc<CodeSpace>,
    model: &FaceModel,
    crop: &Crop,
) -> Result<(Vec<f64>, Vec<f64>), RegisterError> {
    let r = model.heightmap.resolution;
    let mut image = vec![0.0_f32; r * r];
    render_heightmap(
        &crop.positions,
        &crop.triangles,
        &model.heightmap,
        &mut image,
    )?;
    let mut codes = space.prior_mean();
    encoder.encode_into(&image, &mut codes)?;
    let values = codes.values();
    let to64 = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
    let (id, exp) = (to64(&values[0]), to64(&values[1]));
    if id.iter().chain(&exp).any(|v| !v.is_finite()) {
        return Err(RegisterError::Invalid(
            "the encoder returned non-finite codes".into(),
        ));
    }
    Ok((id, exp))
}

/// Scan points (scan frame) and normals of the crop, at most `max_points`, for ICP.
pub fn icp_points(scan: &Scan, crop: &Crop, max_points: usize) -> (Vec<Vec3>, Vec<Vec3>) {
    let step = (crop.scan_vertex.len() / max_points.max(1)).max(1);
    crop.scan_vertex
        .iter()
        .step_by(step)
        .map(|&v| (scan.mesh.positions[v as usize], scan.normals[v as usize]))
        .unzip()
}

/// Rigidly aligns the scan's crop points onto the model mesh `x` (model frame); returns
/// the improved `scan_from_model`, or the start when ICP fails.
pub fn align_to_model(
    points: &[Vec3],
    normals: &[Vec3],
    model: &FaceModel,
    x: &[Vec3],
    scan_from_model: &RigidTransform,
    max_distance_mm: f32,
    iterations: u32,
) -> Result<(RigidTransform, f64, usize), RegisterError> {
    let target = IcpTarget::new(x, &model.triangles)?;
    let options = IcpOptions {
        max_iterations: iterations,
        max_distance_mm,
        max_normal_angle_deg: Some(45.0),
        convergence_tolerance_mm: 1e-2,
        allow_scale: false,
        point_to_point_iterations: 0,
        min_inliers: 50,
    };
    let mut ws = IcpWorkspace::with_capacity(points.len());
    let start = scan_from_model.inverse();
    let result = icp_point_to_plane(&target, points, Some(normals), &start, &options, &mut ws)?;
    if result.inlier_count < options.min_inliers
        || !result.target_from_source.translation.is_finite()
    {
        return Ok((*scan_from_model, f64::INFINITY, result.inlier_count));
    }
    Ok((
        result.target_from_source.inverse(),
        result.rmse,
        result.inlier_count,
    ))
}
