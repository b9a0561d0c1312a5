//! Point-to-plane ICP: rigid (optionally similarity) registration of a point set onto a
//! triangle mesh.
//!
//! Objective: find `target_from_source = (s, R, t)` minimising
//! `Σᵢ ((s R pᵢ + t − qᵢ) · nᵢ)²` over the inlier pairs, where `qᵢ` is the closest point
//! of the target mesh to the transformed source point and `nᵢ` the unit normal of the
//! target triangle containing it (outward, counter-clockwise convention).
//!
//! Input: source points `n × 3` (a scan, mm), optional source normals `n × 3` (unit,
//! pointing outwards like the target's), a target mesh (positions mm) wrapped in an
//! [`IcpTarget`] (BVH + face normals), an initial `target_from_source`.
//!
//! Each iteration: (1) pair every transformed source point with its closest target point
//! through the BVH, rejecting pairs farther than `max_distance_mm` and — when source
//! normals are given — pairs whose normals differ by more than `max_normal_angle_deg`;
//! (2) linearise the motion about the centroid `c` of the paired source points,
//! `p ↦ p + ω × (p − c) + σ (p − c) + t`, giving the residual Jacobian
//! `J = [(p − c) × n, n, (p − c) · n]` (the last entry only with `allow_scale`);
//! (3) solve the 6 × 6 (7 × 7) normal equations `(Σ J Jᵀ) x = −Σ J r` in f64 by Cholesky
//! ([`crate::cholesky`]) and apply the exact rotation `exp(ω)`. The first
//! `point_to_point_iterations` iterations instead take a Kabsch/Umeyama step
//! ([`crate::kabsch`]) on the pairs, which is more robust far from the solution.
//! Iteration stops when an update moves no paired point by more than
//! `convergence_tolerance_mm`, or after `max_iterations`.
//!
//! The [`IcpWorkspace`] keeps the pair buffers between iterations and calls, so after the
//! first call nothing is allocated (≈ 36 bytes per source point).

use glam::{DQuat, DVec3, Vec3};

use crate::bvh::Bvh;
use crate::cholesky::solve_spd;
use crate::kabsch::{KabschOptions, kabsch};
use crate::normals::compute_face_normals;
use crate::rigid_transform::RigidTransform;
use crate::{MeshError, TriangleMesh};

/// Options of [`icp_point_to_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpOptions {
    /// Maximum number of updates.
    pub max_iterations: u32,
    /// Pairs farther apart than this (mm) are outliers.
    pub max_distance_mm: f32,
    /// Pairs whose source and target normals differ by more than this angle are outliers.
    /// Only used when source normals are given. `None` disables the test.
    pub max_normal_angle_deg: Option<f32>,
    /// Converged when an update moves no paired point by more than this (mm).
    pub convergence_tolerance_mm: f64,
    /// Also estimate a uniform scale.
    pub allow_scale: bool,
    /// Number of initial point-to-point (Kabsch) iterations before point-to-plane.
    pub point_to_point_iterations: u32,
    /// Fewer inlier pairs than this stops the registration (at least 7 are needed).
    pub min_inliers: usize,
}

impl Default for IcpOptions {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            max_distance_mm: 10.0,
            max_normal_angle_deg: Some(60.0),
            convergence_tolerance_mm: 1e-5,
            allow_scale: false,
            point_to_point_iterations: 1,
            min_inliers: 16,
        }
    }
}

/// Why [`icp_point_to_plane`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IcpStop {
    /// The last update was below the tolerance.
    Converged,
    /// `max_iterations` updates were made.
    MaxIterations,
    /// Too few pairs survived outlier rejection.
    TooFewInliers,
    /// The normal equations were singular (e.g. a planar target lets the source slide).
    Degenerate,
}

/// Result of [`icp_point_to_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpResult {
    /// `true` iff `stop == IcpStop::Converged`.
    pub converged: bool,
    pub stop: IcpStop,
    /// Root-mean-square closest-point distance of the inliers at the final transform, mm.
    pub rmse: f64,
    /// Maps source points onto the target mesh.
    pub target_from_source: RigidTransform,
    /// Number of updates made.
    pub iterations: u32,
    /// Number of inlier pairs at the final transform.
    pub inlier_count: usize,
}

/// The target surface of ICP: a BVH and one unit normal per triangle.
#[derive(Debug, Clone)]
pub struct IcpTarget {
    bvh: Bvh,
    face_normals: Vec<Vec3>,
}

impl IcpTarget {
    /// Prepares `positions`/`triangles` (mm) as an ICP target.
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Self, MeshError> {
        let bvh = Bvh::build(positions, triangles)?;
        let mut face_normals = vec![Vec3::ZERO; triangles.len()];
        compute_face_normals(positions, triangles, &mut face_normals)?;
        Ok(Self { bvh, face_normals })
    }

    /// Prepares a mesh as an ICP target.
    pub fn from_mesh(mesh: &TriangleMesh) -> Result<Self, MeshError> {
        Self::new(&mesh.positions, &mesh.triangles)
    }

    /// The BVH of the target.
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }
}

/// Reusable buffers of [`icp_point_to_plane`].
#[derive(Debug, Clone, Default)]
pub struct IcpWorkspace {
    source: Vec<Vec3>,
    target: Vec<Vec3>,
    normal: Vec<Vec3>,
}

impl IcpWorkspace {
    pub fn new() -> Self {
        Self::default()
    }

    /// A workspace ready for `points` source points without reallocation.
    pub fn with_capacity(points: usize) -> Self {
        let mut ws = Self::default();
        ws.reserve(points);
        ws
    }

    fn reserve(&mut self, points: usize) {
        for v in [&mut self.source, &mut self.target, &mut self.normal] {
            v.clear();
            v.reserve(points);
        }
    }
}

struct Pairs {
    count: usize,
    sum_sq_distance: f64,
}

/// Pairs every transformed source point with its closest target point.
fn find_pairs(
    target: &IcpTarget,
    source: &[Vec3],
    source_normals: Option<&[Vec3]>,
    target_from_source: &RigidTransform,
    options: &IcpOptions,
    ws: &mut IcpWorkspace,
) -> Pairs {
    ws.source.clear();
    ws.target.clear();
    ws.normal.clear();
    let cos_limit = options.max_normal_angle_deg.map(|a| a.to_radians().cos());
    let mut sum_sq_distance = 0.0;
    for (i, &s) in source.iter().enumerate() {
        let p = target_from_source.apply(s);
        let Some(hit) = target.bvh.closest_point_within(p, options.max_distance_mm) else {
            continue;
        };
        let n = target
            .face_normals
            .get(hit.triangle as usize)
            .copied()
            .unwrap_or(Vec3::Z);
        if let (Some(limit), Some(normals)) = (cos_limit, source_normals)
            && let Some(&sn) = normals.get(i)
            && target_from_source.apply_to_direction(sn).dot(n) < limit
        {
            continue;
        }
        ws.source.push(p);
        ws.target.push(hit.point);
        ws.normal.push(n);
        sum_sq_distance += f64::from(hit.distance_sq);
    }
    Pairs {
        count: ws.source.len(),
        sum_sq_distance,
    }
}

/// One linearised point-to-plane step; returns the update and a bound on how far it moves
/// any paired point (mm), or `None` if the system is singular.
fn point_to_plane_step<const N: usize>(ws: &IcpWorkspace) -> Option<(RigidTransform, f64)> {
    let count = ws.source.len() as f64;
    let centroid = ws.source.iter().fold(DVec3::ZERO, |a, p| a + p.as_dvec3()) / count;
    let mut a = [[0.0_f64; N]; N];
    let mut g = [0.0_f64; N];
    let mut radius = 0.0_f64;
    for ((p, q), n) in ws.source.iter().zip(&ws.target).zip(&ws.normal) {
        let d = p.as_dvec3() - centroid;
        let n = n.as_dvec3();
        let r = (p.as_dvec3() - q.as_dvec3()).dot(n);
        let dxn = d.cross(n);
        let mut j = [0.0_f64; N];
        j[0] = dxn.x;
        j[1] = dxn.y;
        j[2] = dxn.z;
        j[3] = n.x;
        j[4] = n.y;
        j[5] = n.z;
        if N > 6 {
            j[6] = d.dot(n);
        }
        for row in 0..N {
            g[row] += j[row] * r;
            for col in 0..=row {
                a[row][col] += j[row] * j[col];
            }
        }
        radius = radius.max(d.length());
    }
    // Tiny Tikhonov damping: keeps flat directions finite without biasing the fixed point.
    let trace: f64 = (0..N).map(|k| a[k][k]).sum();
    let damping = 1e-12 * trace / N as f64;
    for (k, row) in a.iter_mut().enumerate() {
        row[k] += damping;
    }
    let rhs = g.map(|v| -v);
    let x = solve_spd(&a, &rhs)?;
    let omega = DVec3::new(x[0], x[1], x[2]);
    let t = DVec3::new(x[3], x[4], x[5]);
    let sigma = if N > 6 { x[6] } else { 0.0 };
    let rotation = DQuat::from_scaled_axis(omega);
    let scale = 1.0 + sigma;
    if scale <= 0.0 || !scale.is_finite() {
        return None;
    }
    // x ↦ c + s R (x − c) + t
    let update = RigidTransform {
        rotation,
        translation: centroid + t - scale * (rotation * centroid),
        scale,
    };
    let moved = t.length() + (omega.length() + sigma.abs()) * radius;
    Some((update, moved))
}

/// Registers `source` onto `target` starting from `initial_target_from_source` (see the
/// module documentation).
///
/// Errors: no source points, `source_normals` of the wrong length, non-finite source
/// points. Failure to converge is not an error: see [`IcpResult::stop`].
pub fn icp_point_to_plane(
    target: &IcpTarget,
    source: &[Vec3],
    source_normals: Option<&[Vec3]>,
    initial_target_from_source: &RigidTransform,
    options: &IcpOptions,
    workspace: &mut IcpWorkspace,
) -> Result<IcpResult, MeshError> {
    if source.is_empty() {
        return Err(MeshError::Empty);
    }
    if let Some(n) = source_normals
        && n.len() != source.len()
    {
        return Err(MeshError::LengthMismatch {
            what: "source",
            len: source.len(),
            other: "source normals",
            other_len: n.len(),
        });
    }
    if let Some(i) = source.iter().position(|p| !p.is_finite()) {
        return Err(MeshError::NonFinite {
            what: "source point",
            index: i,
        });
    }
    if workspace.source.capacity() < source.len() {
        workspace.reserve(source.len());
    }
    let min_inliers = options.min_inliers.max(7);
    let mut transform = *initial_target_from_source;
    let mut stop = IcpStop::MaxIterations;
    let mut iterations = 0;
    while iterations < options.max_iterations {
        let pairs = find_pairs(
            target,
            source,
            source_normals,
            &transform,
            options,
            workspace,
        );
        if pairs.count < min_inliers {
            stop = IcpStop::TooFewInliers;
            break;
        }
        let step = if iterations < options.point_to_point_iterations {
            let kabsch_options = KabschOptions {
                allow_scale: options.allow_scale,
            };
            match kabsch(&workspace.source, &workspace.target, None, &kabsch_options) {
                Ok(k) => {
                    let u = k.target_from_source;
                    let moved = workspace
                        .source
                        .iter()
                        .map(|p| (u.apply_f64(p.as_dvec3()) - p.as_dvec3()).length())
                        .fold(0.0, f64::max);
                    Some((u, moved))
                }
                Err(_) => None,
            }
        } else if options.allow_scale {
            point_to_plane_step::<7>(workspace)
        } else {
            point_to_plane_step::<6>(workspace)
        };
        let Some((update, moved)) = step else {
            stop = IcpStop::Degenerate;
            break;
        };
        transform = update * transform;
        iterations += 1;
        if moved <= options.convergence_tolerance_mm {
            stop = IcpStop::Converged;
            break;
        }
    }
    let pairs = find_pairs(
        target,
        source,
        source_normals,
        &transform,
        options,
        workspace,
    );
    let rmse = if pairs.count > 0 {
        (pairs.sum_sq_distance / pairs.count as f64).sqrt()
    } else {
        f64::INFINITY
    };
    Ok(IcpResult {
        converged: stop == IcpStop::Converged,
        stop,
        rmse,
        target_from_source: transform,
        iterations,
        inlier_count: pairs.count,
    })
}
