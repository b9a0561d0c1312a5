//! Closest-point correspondences from the model mesh to the scan, with the rejection of
//! thesis §4.2.2 (eq. 4.8): a vertex keeps its closest scan point only within
//! `max_distance_mm` and when the normals agree within `max_normal_angle_deg`.
//!
//! Input: the model mesh `x` (template topology, model frame, mm) and its unit vertex
//! normals, the scan and `scan_from_model`. Output per vertex: the signed normal offset
//! `r_j = n_j · (p_j − x_j)` (mm, + outwards) of its scan point `p_j` (model frame), a
//! weight (1 kept, 0 rejected) and the distance (NaN when rejected).

use glam::Vec3;
use mien_mesh::RigidTransform;

use crate::scan::Scan;

#[derive(Debug, Clone, Default)]
pub struct Correspondences {
    pub residual: Vec<f32>,
    pub weight: Vec<f32>,
    pub distance: Vec<f32>,
}

/// Finds the correspondences of every vertex of `x`.
pub fn find(
    scan: &Scan,
    scan_from_model: &RigidTransform,
    x: &[Vec3],
    normals: &[Vec3],
    max_distance_mm: f32,
    max_normal_angle_deg: f32,
    out: &mut Correspondences,
) {
    let all: Vec<usize> = (0..x.len()).collect();
    find_for(
        scan,
        scan_from_model,
        x,
        normals,
        &all,
        max_distance_mm,
        max_normal_angle_deg,
        out,
    );
}

/// Finds the correspondences of `vertices` of `x` (entry `i` of the output belongs to
/// `vertices[i]`).
#[allow(clippy::too_many_arguments)]
pub fn find_for(
    scan: &Scan,
    scan_from_model: &RigidTransform,
    x: &[Vec3],
    normals: &[Vec3],
    vertices: &[usize],
    max_distance_mm: f32,
    max_normal_angle_deg: f32,
    out: &mut Correspondences,
) {
    let n = vertices.len();
    out.residual.clear();
    out.weight.clear();
    out.distance.clear();
    out.residual.resize(n, 0.0);
    out.weight.resize(n, 0.0);
    out.distance.resize(n, f32::NAN);
    let cos_max = max_normal_angle_deg.to_radians().cos();
    let model_from_scan = scan_from_model.inverse();
    let bvh = scan.target.bvh();
    for (i, &j) in vertices.iter().enumerate() {
        let q = scan_from_model.apply(x[j]);
        let Some(hit) = bvh.closest_point_within(q, max_distance_mm) else {
            continue;
        };
        let nj = normals[j];
        let Some(sn) = scan.face_normals.get(hit.triangle as usize) else {
            continue;
        };
        if sn.dot(scan_from_model.apply_to_direction(nj)) < cos_max {
            continue;
        }
        let p = model_from_scan.apply(hit.point);
        out.residual[i] = nj.dot(p - x[j]);
        out.weight[i] = 1.0;
        out.distance[i] = hit.distance();
    }
}

/// `(median distance of the matched vertices, matched fraction)` over vertices `0..count`.
pub fn quality(c: &Correspondences, count: usize) -> (f32, f32) {
    let mut d: Vec<f32> = c.distance[..count.min(c.distance.len())]
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let fraction = d.len() as f32 / count.max(1) as f32;
    if d.is_empty() {
        return (f32::NAN, 0.0);
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f32::total_cmp);
    (*m, fraction)
}
