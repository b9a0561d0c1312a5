//! Face localisation without an assumed orientation: nose tip, face frame and coarse
//! frontalisation (thesis §4.2.2, "Frame-wise Initialization", pre-processing).
//!
//! The thesis finds the nose tip with a network on the heightmap and frontalises with the
//! directional mean of the normals of a 100 mm crop, assuming the face is not upside
//! down. We assume neither an up direction nor the viewing axis:
//! 1. forward candidates: the area-weighted mean of the scan's normals `m` (a single-view
//!    scan faces its camera, so the face looks roughly along `m`); for a closed scan
//!    (|m| small) the six axis directions;
//! 2. nose-tip candidates: the peaks of the scan's depth image along each forward
//!    direction that protrude most above their surroundings ([`crate::nose_tip`]);
//! 3. for every candidate tip and each up direction along the principal axes of the scan
//!    around it (a face is longer than wide; both signs of both axes), the *face core* of the model's mean face (the vertices of the upper face within
//!    `core_radius_mm` of the nose tip: forehead, eyes, nose, cheeks, which expressions
//!    move least) is placed with its nose tip on the candidate and registered onto the scan
//!    by point-to-plane ICP; the score is the fraction of core points that end within
//!    `match_distance_mm` of the scan with agreeing normals. The two best starts are
//!    retried with the head turned by ±`tilt_deg` (yaw and pitch), since the face may look
//!    up to 30° away from the camera;
//! 4. the best pose wins; below `min_match_fraction` the scan holds no face
//!    ([`RegisterError::NoFace`]). A scan whose triangles face inwards is retried with the
//!    winding reversed.
//!
//! Output: `scan_from_model`, the rigid map from the model frame (mm, +y up, +z out of
//! the face) to the scan's frame (mm). A sequence tracks: each frame starts from the
//! previous frame's pose and falls back to the full search when the score drops.

use glam::{DQuat, DVec3, Vec3};
use mien_mesh::{IcpOptions, IcpWorkspace, RigidTransform, icp_point_to_plane};

use crate::RegisterError;
use crate::face_model::FaceModel;
use crate::nose_tip::{NoseTipOptions, nose_tip_candidates};
use crate::scan::Scan;

/// Options of [`localize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalizeOptions {
    /// Radius of the face core around the mean face's nose tip, mm.
    pub core_radius_mm: f32,
    /// The core keeps vertices above `nose tip y − core_below_nose_mm` (no mouth, no jaw).
    pub core_below_nose_mm: f32,
    /// Number of core points used (an even subsample).
    pub core_points: usize,
    /// Radius (mm) of the neighbourhood of a tip candidate whose principal axes give the
    /// up directions tried.
    pub axes_radius_mm: f32,
    /// Nose-tip candidates per forward direction.
    pub nose_tip: NoseTipOptions,
    /// A core point matches when the scan is this close (mm) ...
    pub match_distance_mm: f32,
    /// ... and the normals agree within this angle.
    pub match_normal_angle_deg: f32,
    /// Fewer matched core points than this fraction: no face.
    pub min_match_fraction: f32,
    /// Head turn tried around the best starts (deg).
    pub tilt_deg: f64,
    /// Tracking keeps the previous pose when its refit scores at least this.
    pub track_match_fraction: f32,
}

impl Default for LocalizeOptions {
    fn default() -> Self {
        LocalizeOptions {
            core_radius_mm: 75.0,
            core_below_nose_mm: 25.0,
            core_points: 300,
            axes_radius_mm: 90.0,
            nose_tip: NoseTipOptions::default(),
            match_distance_mm: 3.0,
            match_normal_angle_deg: 45.0,
            min_match_fraction: 0.4,
            tilt_deg: 25.0,
            track_match_fraction: 0.5,
        }
    }
}

/// The face core of the mean face, model frame.
#[derive(Debug, Clone)]
pub struct FaceCore {
    pub points: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// The mean face's nose tip (landmark 30), mm.
    pub nose_tip: Vec3,
}

impl FaceCore {
    pub fn new(model: &FaceModel, options: &LocalizeOptions) -> Result<FaceCore, RegisterError> {
        let face = &model.mean_face;
        let normals = model.normals(face)?;
        let nose_tip = face[model.landmarks[30]];
        let candidates: Vec<usize> = (0..model.region_count)
            .filter(|&v| {
                let p = face[v];
                p.distance(nose_tip) < options.core_radius_mm
                    && p.y > nose_tip.y - options.core_below_nose_mm
            })
            .collect();
        if candidates.len() < 16 {
            return Err(RegisterError::Bundle {
                bundle: model.bundle_id.clone(),
                reason: "its template has no face core around the nose tip".into(),
            });
        }
        let step = (candidates.len() / options.core_points.max(16)).max(1);
        let chosen: Vec<usize> = candidates.into_iter().step_by(step).collect();
        Ok(FaceCore {
            points: chosen.iter().map(|&v| face[v]).collect(),
            normals: chosen.iter().map(|&v| normals[v]).collect(),
            nose_tip,
        })
    }
}

/// Where the face is in a scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FacePose {
    /// Model frame → scan frame (mm).
    pub scan_from_model: RigidTransform,
    /// Fraction of face-core points matched at the final pose.
    pub match_fraction: f32,
    /// Whether the scan's winding had to be reversed.
    pub flipped: bool,
}

/// Fraction of core points within the match distance of the scan with agreeing normals.
pub fn match_fraction(
    scan: &Scan,
    core: &FaceCore,
    scan_from_model: &RigidTransform,
    options: &LocalizeOptions,
) -> f32 {
    let cos_max = options.match_normal_angle_deg.to_radians().cos();
    let bvh = scan.target.bvh();
    let matched = core
        .points
        .iter()
        .zip(&core.normals)
        .filter(|(p, n)| {
            bvh.closest_point_within(scan_from_model.apply(**p), options.match_distance_mm)
                .and_then(|hit| scan.face_normals.get(hit.triangle as usize))
                .is_some_and(|sn| sn.dot(scan_from_model.apply_to_direction(**n)) >= cos_max)
        })
        .count();
    matched as f32 / core.points.len().max(1) as f32
}

fn icp_refine(
    scan: &Scan,
    core: &FaceCore,
    start: &RigidTransform,
    max_distance_mm: f32,
    iterations: u32,
    tolerance_mm: f64,
    workspace: &mut IcpWorkspace,
) -> Option<RigidTransform> {
    let options = IcpOptions {
        max_iterations: iterations,
        max_distance_mm,
        max_normal_angle_deg: Some(60.0),
        convergence_tolerance_mm: tolerance_mm,
        allow_scale: false,
        point_to_point_iterations: 2,
        min_inliers: 24,
    };
    icp_point_to_plane(
        &scan.target,
        &core.points,
        Some(&core.normals),
        start,
        &options,
        workspace,
    )
    .ok()
    .filter(|r| r.target_from_source.translation.is_finite())
    .map(|r| r.target_from_source)
}

/// A rotation taking model +z to `forward` and model +y to `up` (orthogonalised).
fn frame_rotation(forward: DVec3, up: DVec3) -> DQuat {
    let z = forward.normalize();
    let y = (up - z * up.dot(z)).normalize();
    let x = y.cross(z);
    DQuat::from_mat3(&glam::DMat3::from_cols(x, y, z))
}

fn any_perpendicular(f: DVec3) -> DVec3 {
    let a = if f.y.abs() < 0.9 { DVec3::Y } else { DVec3::X };
    (a - f * a.dot(f)).normalize()
}

/// The principal axes (major first) of the scan points near `tip`, in the plane ⊥ `forward`.
fn principal_axes(scan: &Scan, forward: DVec3, tip: Vec3, radius: f32) -> [DVec3; 2] {
    let e1 = any_perpendicular(forward);
    let e2 = forward.cross(e1);
    let step = (scan.mesh.positions.len() / 20_000).max(1);
    let (mut sxx, mut sxy, mut syy, mut n) = (0.0, 0.0, 0.0, 0.0);
    let (mut mx, mut my) = (0.0, 0.0);
    let near: Vec<(f64, f64)> = scan
        .mesh
        .positions
        .iter()
        .step_by(step)
        .filter(|p| p.distance(tip) < radius)
        .map(|p| {
            let d = (*p - tip).as_dvec3();
            (d.dot(e1), d.dot(e2))
        })
        .collect();
    for &(a, b) in &near {
        mx += a;
        my += b;
        n += 1.0;
    }
    if n < 3.0 {
        return [e1, e2];
    }
    mx /= n;
    my /= n;
    for &(a, b) in &near {
        sxx += (a - mx) * (a - mx);
        sxy += (a - mx) * (b - my);
        syy += (b - my) * (b - my);
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let major = e1 * angle.cos() + e2 * angle.sin();
    [major, forward.cross(major)]
}

fn search(
    scan: &Scan,
    core: &FaceCore,
    forwards: &[DVec3],
    options: &LocalizeOptions,
) -> (f32, RigidTransform) {
    let mut workspace = IcpWorkspace::with_capacity(core.points.len());
    // (matched fraction, refined pose, start)
    let mut tried: Vec<(f32, RigidTransform, RigidTransform)> = Vec::new();
    let mut attempt = |start: RigidTransform, tried: &mut Vec<_>| {
        if let Some(pose) = icp_refine(scan, core, &start, 25.0, 12, 1e-3, &mut workspace) {
            tried.push((match_fraction(scan, core, &pose, options), pose, start));
        }
    };
    for &forward in forwards {
        for tip in nose_tip_candidates(scan, forward, &options.nose_tip) {
            let [major, minor] = principal_axes(scan, forward, tip, options.axes_radius_mm);
            for up in [major, -major, minor, -minor] {
                let rotation = frame_rotation(forward, up);
                let translation = tip.as_dvec3() - rotation * core.nose_tip.as_dvec3();
                attempt(
                    RigidTransform::from_rotation_translation(rotation, translation),
                    &mut tried,
                );
            }
        }
    }
    tried.sort_by(|a, b| b.0.total_cmp(&a.0));
    let seeds: Vec<RigidTransform> = tried.iter().take(2).map(|t| t.2).collect();
    let tilt = options.tilt_deg.to_radians();
    for start in seeds {
        // Turn the head about its own (model) axes, keeping the nose tip in place.
        for (axis, angle) in [
            (DVec3::Y, tilt),
            (DVec3::Y, -tilt),
            (DVec3::X, tilt),
            (DVec3::X, -tilt),
        ] {
            let rotation = start.rotation * DQuat::from_axis_angle(axis, angle);
            let tip = start.apply_f64(core.nose_tip.as_dvec3());
            let translation = tip - rotation * core.nose_tip.as_dvec3();
            attempt(
                RigidTransform::from_rotation_translation(rotation, translation),
                &mut tried,
            );
        }
    }
    tried.sort_by(|a, b| b.0.total_cmp(&a.0));
    let Some(&(best_fraction, best_pose, _)) = tried.first() else {
        return (0.0, RigidTransform::default());
    };
    let mut best = (best_fraction, best_pose);
    if let Some(pose) = icp_refine(scan, core, &best.1, 8.0, 30, 1e-3, &mut workspace) {
        let m = match_fraction(scan, core, &pose, options);
        if m >= best.0 {
            best = (m, pose);
        }
    }
    best
}

/// Finds the face in `scan` by the full search (see the module docs). Returns the pose
/// and, when the winding had to be reversed, the flipped scan to use from now on.
pub fn localize(
    scan: &Scan,
    core: &FaceCore,
    options: &LocalizeOptions,
) -> Result<(FacePose, Option<Scan>), RegisterError> {
    let mean_normal = scan.mean_normal().as_dvec3();
    let axes = [
        DVec3::X,
        DVec3::NEG_X,
        DVec3::Y,
        DVec3::NEG_Y,
        DVec3::Z,
        DVec3::NEG_Z,
    ];
    let single_view = mean_normal.length() > 0.3;
    let forwards: Vec<DVec3> = if single_view {
        vec![mean_normal.normalize()]
    } else {
        axes.to_vec()
    };
    let (m, pose) = search(scan, core, &forwards, options);
    if m >= options.min_match_fraction {
        return Ok((
            FacePose {
                scan_from_model: pose,
                match_fraction: m,
                flipped: false,
            },
            None,
        ));
    }
    // Inward-facing triangles: the face looks along −m and the normals are inverted.
    let flipped = scan.flipped()?;
    let forwards: Vec<DVec3> = if single_view {
        vec![-mean_normal.normalize()]
    } else {
        axes.to_vec()
    };
    let (fm, fpose) = search(&flipped, core, &forwards, options);
    if fm >= options.min_match_fraction && fm > m {
        return Ok((
            FacePose {
                scan_from_model: fpose,
                match_fraction: fm,
                flipped: true,
            },
            Some(flipped),
        ));
    }
    Err(RegisterError::NoFace {
        what: scan.name.clone(),
        matched_percent: 100.0 * m.max(fm),
        needed_percent: 100.0 * options.min_match_fraction,
        distance_mm: options.match_distance_mm,
    })
}

/// Tracks the face from the previous frame's pose; `None` when the refit scores below
/// `track_match_fraction` (the caller then runs [`localize`]).
pub fn track(
    scan: &Scan,
    core: &FaceCore,
    previous: &RigidTransform,
    options: &LocalizeOptions,
) -> Option<FacePose> {
    let mut workspace = IcpWorkspace::with_capacity(core.points.len());
    // Tracking starts a few mm off; the fit refines the pose jointly, so 0.01 mm is
    // converged enough here.
    let pose = icp_refine(scan, core, previous, 12.0, 30, 1e-2, &mut workspace)?;
    let m = match_fraction(scan, core, &pose, options);
    (m >= options.track_match_fraction).then_some(FacePose {
        scan_from_model: pose,
        match_fraction: m,
        flipped: false,
    })
}
