//! Integration tests of the geometry algorithms: Laplacian, BVH / closest point, Kabsch,
//! normals, tangents and ICP.

mod common;

use glam::{DQuat, DVec3, Vec3};
use mien_mesh::procedural::{face_like, icosphere};
use mien_mesh::{
    Bvh, CotanOptions, IcpOptions, IcpStop, IcpTarget, IcpWorkspace, KabschOptions, RigidTransform,
    cotan_laplacian, icp_point_to_plane, kabsch, vertex_normals,
};
use rand::Rng;

// ---------------------------------------------------------------- cotangent Laplacian

#[test]
fn laplacian_of_constant_is_zero_and_matrix_is_symmetric_on_irregular_mesh() {
    let mesh = common::irregular_mesh(30, 7);
    let l = cotan_laplacian(&mesh.positions, &mesh.triangles, &CotanOptions::default()).unwrap();
    let n = mesh.positions.len();
    let ones = vec![1.0; n];
    let mut out = vec![0.0; n];
    l.apply_stiffness(&ones, &mut out).unwrap();
    let worst = out.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    assert!(worst < 1e-9, "C·1 has an entry of {worst}");
    let mut obtuse_entries = 0;
    for t in l.stiffness.triplet_iter() {
        let other = l.stiffness.get(t.col, t.row).copied().unwrap_or(0.0);
        assert!(
            (other - *t.val).abs() <= 1e-12 * t.val.abs().max(1.0),
            "C[{},{}] = {} but C[{},{}] = {other}",
            t.row,
            t.col,
            t.val,
            t.col,
            t.row
        );
        if t.row != t.col && *t.val > 0.0 {
            obtuse_entries += 1;
        }
    }
    assert!(
        obtuse_entries > 0,
        "the test mesh should contain obtuse configurations"
    );
    assert!(l.stiffness.val().iter().all(|v| v.is_finite()));
    assert!(l.mass.iter().all(|&m| m > 0.0));
}

#[test]
fn laplacian_is_positive_semidefinite_and_exact_on_linear_functions() {
    // Cotangent weights reproduce linear functions exactly on a planar mesh, so the
    // Laplacian of x vanishes at interior vertices, obtuse triangles included.
    let mesh = common::planar_irregular_grid(21, 3);
    let l = cotan_laplacian(&mesh.positions, &mesh.triangles, &CotanOptions::default()).unwrap();
    let n = mesh.positions.len();
    let x: Vec<f64> = mesh.positions.iter().map(|p| f64::from(p.x)).collect();
    let mut out = vec![0.0; n];
    l.apply_stiffness(&x, &mut out).unwrap();
    let side = 21;
    for (i, v) in out.iter().enumerate() {
        let (a, b) = (i % side, i / side);
        if a > 0 && b > 0 && a < side - 1 && b < side - 1 {
            assert!(v.abs() < 1e-4, "interior vertex {i}: (C x)_i = {v}");
        }
    }
    let mut r = common::rng(11);
    for _ in 0..10 {
        let f: Vec<f64> = (0..n).map(|_| r.random_range(-1.0..1.0)).collect();
        l.apply_stiffness(&f, &mut out).unwrap();
        let energy: f64 = f.iter().zip(&out).map(|(a, b)| a * b).sum();
        assert!(energy >= -1e-9, "fᵀCf = {energy}");
    }
    let lb = l.laplace_beltrami().unwrap();
    assert_eq!(lb.nrows(), n);
}

// ---------------------------------------------------------------- BVH and closest point

#[test]
fn closest_point_agrees_with_brute_force_on_1000_random_queries() {
    let mesh = common::irregular_mesh(50, 5);
    let bvh = Bvh::from_mesh(&mesh).unwrap();
    let b = mesh.bounds().unwrap();
    let mut r = common::rng(42);
    for q in 0..1000 {
        let t = Vec3::new(r.random(), r.random(), r.random());
        let query = (b.min - Vec3::splat(40.0)) + t * (b.size() + Vec3::splat(80.0));
        let fast = bvh.closest_point(query).unwrap();
        let slow = bvh.closest_point_brute_force(query, f32::INFINITY).unwrap();
        let tol = 1e-5 * slow.distance_sq.max(1.0);
        assert!(
            (fast.distance_sq - slow.distance_sq).abs() <= tol,
            "query {q}: {} vs {}",
            fast.distance_sq,
            slow.distance_sq
        );
        assert!(((fast.point - query).length_squared() - fast.distance_sq).abs() <= tol);
        // The barycentric coordinates reproduce the point on the reported triangle.
        let tri = mesh.triangles[fast.triangle as usize].map(|v| mesh.positions[v as usize]);
        let rebuilt =
            tri[0] * fast.barycentric.x + tri[1] * fast.barycentric.y + tri[2] * fast.barycentric.z;
        assert!((rebuilt - fast.point).length() < 1e-3, "query {q}");
        assert!(
            fast.barycentric.min_element() >= -1e-6
                && (fast.barycentric.element_sum() - 1.0).abs() < 1e-5
        );
    }
}

#[test]
fn closest_point_respects_max_distance() {
    let mesh = face_like(20);
    let bvh = Bvh::from_mesh(&mesh).unwrap();
    let far = Vec3::new(0.0, 0.0, 500.0);
    let d = bvh.closest_point(far).unwrap().distance();
    assert!(bvh.closest_point_within(far, d * 0.99).is_none());
    assert!(bvh.closest_point_within(far, d * 1.01).is_some());
    assert!(bvh.closest_point(Vec3::NAN).is_none());
}

#[test]
fn bvh_refit_after_deformation_matches_rebuild() {
    let mesh = face_like(30);
    let mut bvh = Bvh::from_mesh(&mesh).unwrap();
    let moved: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|p| *p + Vec3::new(0.0, 0.0, 0.01 * p.x * p.x))
        .collect();
    bvh.refit(&moved).unwrap();
    let fresh = Bvh::build(&moved, &mesh.triangles).unwrap();
    let mut r = common::rng(9);
    for _ in 0..200 {
        let q = Vec3::new(
            r.random_range(-100.0..100.0),
            r.random_range(-120.0..120.0),
            r.random_range(-50.0..150.0),
        );
        let (a, b) = (
            bvh.closest_point(q).unwrap(),
            fresh.closest_point(q).unwrap(),
        );
        assert!((a.distance_sq - b.distance_sq).abs() <= 1e-4 * b.distance_sq.max(1.0));
    }
    assert!(bvh.refit(&moved[1..]).is_err());
}

// ---------------------------------------------------------------- Kabsch / Umeyama

fn known_transform(scale: f64) -> RigidTransform {
    RigidTransform {
        rotation: DQuat::from_axis_angle(DVec3::new(0.2, -1.0, 0.4).normalize(), 0.9),
        translation: DVec3::new(12.0, -30.0, 4.5),
        scale,
    }
}

#[test]
fn kabsch_recovers_a_rigid_transform() {
    let src = face_like(10).positions;
    let truth = known_transform(1.0);
    let dst: Vec<Vec3> = src.iter().map(|&p| truth.apply(p)).collect();
    let k = kabsch(&src, &dst, None, &KabschOptions::default()).unwrap();
    assert!(k.rmse < 1e-4, "rmse {}", k.rmse);
    assert!(k.target_from_source.rotation.angle_between(truth.rotation) < 1e-6);
    assert!((k.target_from_source.translation - truth.translation).length() < 1e-4);
    assert_eq!(k.target_from_source.scale, 1.0);
}

#[test]
fn kabsch_recovers_a_similarity_transform_with_scale() {
    let src = face_like(10).positions;
    let truth = known_transform(1.37);
    let dst: Vec<Vec3> = src.iter().map(|&p| truth.apply(p)).collect();
    let k = kabsch(&src, &dst, None, &KabschOptions { allow_scale: true }).unwrap();
    assert!(
        (k.target_from_source.scale - 1.37).abs() < 1e-6,
        "scale {}",
        k.target_from_source.scale
    );
    assert!(k.target_from_source.rotation.angle_between(truth.rotation) < 1e-6);
    assert!(k.rmse < 1e-4);
    // Without allow_scale the scale stays 1 and the residual is not zero.
    let rigid = kabsch(&src, &dst, None, &KabschOptions::default()).unwrap();
    assert_eq!(rigid.target_from_source.scale, 1.0);
    assert!(rigid.rmse > 1.0);
}

#[test]
fn kabsch_with_weights_ignores_zero_weight_outliers() {
    let src = face_like(8).positions;
    let truth = known_transform(1.0);
    let mut dst: Vec<Vec3> = src.iter().map(|&p| truth.apply(p)).collect();
    let mut w = vec![1.0f32; src.len()];
    for i in (0..src.len()).step_by(7) {
        dst[i] += Vec3::new(50.0, -80.0, 20.0);
        w[i] = 0.0;
    }
    let k = kabsch(&src, &dst, Some(&w), &KabschOptions::default()).unwrap();
    assert!(k.target_from_source.rotation.angle_between(truth.rotation) < 1e-6);
    assert!(k.rmse < 1e-4);
}

#[test]
fn kabsch_never_returns_a_reflection() {
    // The target is the source mirrored in x: the best orthogonal map is a reflection,
    // Kabsch must return a proper rotation instead.
    let src = face_like(8).positions;
    let dst: Vec<Vec3> = src.iter().map(|p| Vec3::new(-p.x, p.y, p.z)).collect();
    let k = kabsch(&src, &dst, None, &KabschOptions { allow_scale: true }).unwrap();
    let r = k.target_from_source.rotation_matrix();
    assert!((r.determinant() - 1.0).abs() < 1e-9);
    assert!(k.target_from_source.scale > 0.0);
    // Planar input (rank-2 covariance) still gives the exact rotation.
    let flat: Vec<Vec3> = src.iter().map(|p| Vec3::new(p.x, p.y, 0.0)).collect();
    let truth = known_transform(1.0);
    let moved: Vec<Vec3> = flat.iter().map(|&p| truth.apply(p)).collect();
    let k = kabsch(&flat, &moved, None, &KabschOptions::default()).unwrap();
    assert!(k.target_from_source.rotation.angle_between(truth.rotation) < 1e-6);
}

// ---------------------------------------------------------------- normals and tangents

#[test]
fn normals_of_a_sphere_point_outward() {
    let mut sphere = icosphere(80.0, 3);
    sphere.normals = None;
    let normals = vertex_normals(&sphere.positions, &sphere.triangles).unwrap();
    for (p, n) in sphere.positions.iter().zip(&normals) {
        assert!((n.length() - 1.0).abs() < 1e-5);
        assert!(n.dot(p.normalize()) > 0.99, "normal {n} at {p}");
    }
    let faces = mien_mesh::face_normals(&sphere.positions, &sphere.triangles).unwrap();
    for (t, n) in sphere.triangles.iter().zip(&faces) {
        let c = (sphere.positions[t[0] as usize]
            + sphere.positions[t[1] as usize]
            + sphere.positions[t[2] as usize])
            / 3.0;
        assert!(n.dot(c.normalize()) > 0.98);
    }
}

#[test]
fn tangents_are_unit_orthogonal_to_normals_with_unit_handedness() {
    let mut mesh = common::irregular_mesh(40, 2);
    mesh.uvs = face_like(40).uvs;
    mesh.compute_tangents().unwrap();
    let normals = mesh.normals.as_ref().unwrap();
    let tangents = mesh.tangents.as_ref().unwrap();
    assert_eq!(tangents.len(), mesh.positions.len());
    for (i, (t, n)) in tangents.iter().zip(normals).enumerate() {
        let t3 = t.truncate();
        assert!(
            (t3.length() - 1.0).abs() < 1e-4,
            "vertex {i}: |t| = {}",
            t3.length()
        );
        assert!(t3.dot(*n).abs() < 1e-4, "vertex {i}: t·n = {}", t3.dot(*n));
        assert!(t.w == 1.0 || t.w == -1.0);
    }
    // u grows with x and v with y on this surface: tangents point along +x, w = +1.
    let centre = 20 * 41 + 20;
    assert!(tangents[centre].x > 0.8, "{}", tangents[centre]);
    assert_eq!(tangents[centre].w, 1.0);
    mesh.validate().unwrap();
}

#[test]
fn tangents_without_uvs_are_an_error() {
    let mut sphere = icosphere(10.0, 1);
    assert!(sphere.compute_tangents().is_err());
}

// ---------------------------------------------------------------- ICP

fn rms_error(t: &RigidTransform, source: &[Vec3], truth: &[Vec3]) -> f64 {
    let sum: f64 = source
        .iter()
        .zip(truth)
        .map(|(s, q)| (t.apply_f64(s.as_dvec3()) - q.as_dvec3()).length_squared())
        .sum();
    (sum / source.len() as f64).sqrt()
}

fn motion_5deg_3mm() -> RigidTransform {
    RigidTransform::from_rotation_translation(
        DQuat::from_axis_angle(DVec3::new(0.3, 1.0, 0.2).normalize(), 5f64.to_radians()),
        DVec3::new(1.0, -0.5, 0.7).normalize() * 3.0,
    )
}

#[test]
fn icp_recovers_a_known_rigid_motion_of_a_face_like_mesh() {
    let target = face_like(100);
    assert!(target.vertex_count() > 10_000);
    let target_from_source_truth = motion_5deg_3mm();
    let source_from_target = target_from_source_truth.inverse();
    let source: Vec<Vec3> = target
        .positions
        .iter()
        .map(|&p| source_from_target.apply(p))
        .collect();
    let icp_target = IcpTarget::from_mesh(&target).unwrap();
    let mut ws = IcpWorkspace::with_capacity(source.len());
    let options = IcpOptions {
        max_distance_mm: 20.0,
        ..IcpOptions::default()
    };
    let result = icp_point_to_plane(
        &icp_target,
        &source,
        None,
        &RigidTransform::IDENTITY,
        &options,
        &mut ws,
    )
    .unwrap();
    let err = rms_error(&result.target_from_source, &source, &target.positions);
    println!("ICP: {result:?}, vertex RMS error {err:.2e} mm");
    assert!(result.converged, "{result:?}");
    assert!(err < 1e-3, "vertex RMS error {err} mm");
    assert_eq!(result.inlier_count, source.len());
    assert!(result.rmse < 1e-3);
}

#[test]
fn icp_rejects_outliers_and_uses_source_normals() {
    let target = face_like(80);
    let truth = motion_5deg_3mm();
    let inv = truth.inverse();
    let mut source: Vec<Vec3> = target.positions.iter().map(|&p| inv.apply(p)).collect();
    let mut normals: Vec<Vec3> = target
        .normals
        .clone()
        .unwrap()
        .iter()
        .map(|&n| inv.apply_to_direction(n))
        .collect();
    let clean = source.len();
    let mut r = common::rng(4);
    for _ in 0..clean / 20 {
        source.push(Vec3::new(
            r.random_range(-80.0..80.0),
            r.random_range(-100.0..100.0),
            r.random_range(60.0..120.0),
        ));
        normals.push(Vec3::Z);
    }
    let icp_target = IcpTarget::from_mesh(&target).unwrap();
    let mut ws = IcpWorkspace::new();
    let result = icp_point_to_plane(
        &icp_target,
        &source,
        Some(&normals),
        &RigidTransform::IDENTITY,
        &IcpOptions::default(),
        &mut ws,
    )
    .unwrap();
    let err = rms_error(
        &result.target_from_source,
        &source[..clean],
        &target.positions,
    );
    assert!(result.converged, "{result:?}");
    assert!(err < 1e-3, "vertex RMS error {err} mm");
    assert!(result.inlier_count >= clean && result.inlier_count < source.len());
}

#[test]
fn icp_with_scale_recovers_a_similarity() {
    let target = face_like(60);
    let mut truth = motion_5deg_3mm();
    truth.scale = 1.03;
    let inv = truth.inverse();
    let source: Vec<Vec3> = target.positions.iter().map(|&p| inv.apply(p)).collect();
    let icp_target = IcpTarget::from_mesh(&target).unwrap();
    let options = IcpOptions {
        allow_scale: true,
        max_distance_mm: 20.0,
        ..IcpOptions::default()
    };
    let result = icp_point_to_plane(
        &icp_target,
        &source,
        None,
        &RigidTransform::IDENTITY,
        &options,
        &mut IcpWorkspace::new(),
    )
    .unwrap();
    assert!(result.converged, "{result:?}");
    assert!(
        (result.target_from_source.scale - 1.03).abs() < 1e-5,
        "{result:?}"
    );
    assert!(rms_error(&result.target_from_source, &source, &target.positions) < 1e-3);
}

#[test]
fn icp_with_no_overlap_stops_with_too_few_inliers() {
    let target = face_like(20);
    let source: Vec<Vec3> = target
        .positions
        .iter()
        .map(|&p| p + Vec3::new(0.0, 0.0, 500.0))
        .collect();
    let icp_target = IcpTarget::from_mesh(&target).unwrap();
    let result = icp_point_to_plane(
        &icp_target,
        &source,
        None,
        &RigidTransform::IDENTITY,
        &IcpOptions::default(),
        &mut IcpWorkspace::new(),
    )
    .unwrap();
    assert_eq!(result.stop, IcpStop::TooFewInliers);
    assert!(!result.converged);
    assert!(
        icp_point_to_plane(
            &icp_target,
            &[],
            None,
            &RigidTransform::IDENTITY,
            &IcpOptions::default(),
            &mut IcpWorkspace::new()
        )
        .is_err()
    );
}
