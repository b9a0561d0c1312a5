//! End-to-end registration of scans made from the model itself: a decoded face in a
//! scanner's frame, resampled by subdivision (the Python simulator in
//! `training/mien_training/scans` makes the realistic raw scans), a sequence with a
//! damaged frame, and an input without a face.

use std::path::PathBuf;

use glam::{DQuat, DVec3, Vec3};
use mien_mesh::{LengthUnit, RigidTransform, TriangleMesh, UnitChoice, UnitSource};
use mien_model::Bundle;
use mien_register::{
    FrameInput, FrameStatus, Method, RegisterError, RegisterOptions, Registrar, Scan, silent,
};

fn registrar() -> Registrar {
    let dir: PathBuf = mien_tests::repo_root().join("assets/models/ict-mae");
    Registrar::new(Bundle::open(dir).expect("ict-mae opens")).expect("ict-mae registers")
}

/// A face of the model with some expression, moved into a scanner frame (y down, looking
/// along −z, tilted), resampled by subdivision.
fn model_scan(reg: &Registrar, jaw: f64, pose: &RigidTransform, name: &str) -> (Scan, Vec<Vec3>) {
    let m = reg.model();
    let mut id = m.id_mean.clone();
    for (k, v) in id.iter_mut().enumerate().take(10) {
        *v += if k % 2 == 0 { 1.0 } else { -0.8 } * m.id_std[k];
    }
    let mut exp = m.exp_mean.clone();
    exp[26] = jaw; // jawOpen in the bundle's component order
    let x = m.decode(&id, &exp);
    let truth: Vec<Vec3> = x.iter().map(|p| pose.apply(*p)).collect();
    let mesh = subdivide(&truth, &m.triangles);
    let scan = Scan::new(
        name.into(),
        mesh,
        LengthUnit::Millimetre,
        UnitSource::Detected,
        vec![],
    )
    .unwrap();
    (scan, truth)
}

/// Midpoint subdivision (each triangle into four, ~4× the vertices): a scan topology that
/// is not the template's, with a small deterministic ripple of ±0.1 mm along z.
fn subdivide(positions: &[Vec3], triangles: &[[u32; 3]]) -> TriangleMesh {
    use std::collections::HashMap;
    let mut p = positions.to_vec();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    let mut out = Vec::with_capacity(triangles.len() * 4);
    let mut midpoint = |a: u32, b: u32, p: &mut Vec<Vec3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *mid.entry(key).or_insert_with(|| {
            let m = 0.5 * (p[a as usize] + p[b as usize]);
            p.push(m + Vec3::new(0.0, 0.0, 0.1 * (m.x * 1.3 + m.y * 0.7).sin()));
            (p.len() - 1) as u32
        })
    };
    for &[a, b, c] in triangles {
        let (ab, bc, ca) = (
            midpoint(a, b, &mut p),
            midpoint(b, c, &mut p),
            midpoint(c, a, &mut p),
        );
        out.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    TriangleMesh {
        positions: p,
        triangles: out,
        ..TriangleMesh::default()
    }
}

fn scanner_pose(t: f64) -> RigidTransform {
    let r = DQuat::from_rotation_z(std::f64::consts::PI)
        * DQuat::from_rotation_y(std::f64::consts::PI + 0.2 + 0.01 * t)
        * DQuat::from_rotation_x(0.15);
    RigidTransform::from_rotation_translation(r, DVec3::new(30.0 + t, -500.0, 820.0))
}

fn median_error(a: &[Vec3], b: &[Vec3], count: usize) -> f32 {
    let mut e: Vec<f32> = a
        .iter()
        .zip(b)
        .take(count)
        .map(|(p, q)| p.distance(*q))
        .collect();
    e.sort_by(f32::total_cmp);
    e[e.len() / 2]
}

#[test]
fn a_static_scan_in_another_frame_registers_to_a_millimetre() {
    let reg = registrar();
    let (scan, truth) = model_scan(&reg, 0.3, &scanner_pose(0.0), "face.ply");
    let out = silent(|p| {
        reg.register(
            &[FrameInput::Scan(Box::new(scan))],
            &RegisterOptions::default(),
            p,
        )
    })
    .expect("registers");
    let f = &out.frames[0];
    assert_eq!(f.vertices.len(), 9409);
    let e = median_error(&f.vertices, &truth, reg.model().region_count);
    assert!(e < 1.0, "median error {e} mm");
    assert!(f.quality.median_scan_distance_mm < 0.4, "{:?}", f.quality);
    assert_eq!(f.quality.status, FrameStatus::Ok);
}

#[test]
fn a_sequence_with_a_damaged_frame_interpolates_it() {
    let reg = registrar();
    let mut frames = Vec::new();
    let mut truths = Vec::new();
    for t in 0..6 {
        let (scan, truth) = model_scan(
            &reg,
            0.1 * t as f64,
            &scanner_pose(t as f64),
            &format!("frame_{t:04}.ply"),
        );
        frames.push(FrameInput::Scan(Box::new(scan)));
        truths.push(truth);
    }
    frames[3] = FrameInput::Unusable {
        name: "frame_0003.ply".into(),
        reason: "truncated PLY".into(),
    };
    let out = silent(|p| reg.register(&frames, &RegisterOptions::default(), p)).expect("registers");
    assert_eq!(out.frames.len(), 6);
    assert_eq!(out.frames[3].quality.status, FrameStatus::Interpolated);
    assert_eq!(out.interpolated_count(), 1);
    let temporal = out
        .temporal
        .as_ref()
        .expect("a sequence has a temporal model");
    let k = RegisterOptions::default().temporal_k;
    assert_eq!(
        temporal.expression_dct.len(),
        mien_register::dct_basis::temporal_dims(6, k)
    );
    for t in [0, 2, 5] {
        let e = median_error(
            &out.frames[t].vertices,
            &truths[t],
            reg.model().region_count,
        );
        assert!(e < 1.5, "frame {t}: median error {e} mm");
    }
    let e = median_error(
        &out.frames[3].vertices,
        &truths[3],
        reg.model().region_count,
    );
    assert!(e < 3.0, "interpolated frame: median error {e} mm");
}

#[test]
fn a_scan_without_a_face_is_an_error() {
    let reg = registrar();
    // A bumpy plane, 400 mm wide: no face anywhere.
    let n = 60;
    let mut positions = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (i as f32 * 400.0 / n as f32, j as f32 * 400.0 / n as f32);
            positions.push(Vec3::new(x, y, 8.0 * (x * 0.05).sin() * (y * 0.04).cos()));
        }
    }
    let mut triangles = Vec::new();
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let a = (i * n + j) as u32;
            triangles.push([a, a + n as u32, a + 1]);
            triangles.push([a + 1, a + n as u32, a + n as u32 + 1]);
        }
    }
    let mesh = TriangleMesh {
        positions,
        triangles,
        ..TriangleMesh::default()
    };
    let scan = Scan::new(
        "plane.ply".into(),
        mesh,
        LengthUnit::Millimetre,
        UnitSource::Detected,
        vec![],
    )
    .unwrap();
    let err = silent(|p| {
        reg.register(
            &[FrameInput::Scan(Box::new(scan))],
            &RegisterOptions::default(),
            p,
        )
    })
    .expect_err("a plane holds no face");
    assert!(err.to_string().contains("no face"), "{err}");
}

#[test]
fn every_method_runs_on_a_static_scan() {
    let reg = registrar();
    let (scan, truth) = model_scan(&reg, 0.2, &scanner_pose(1.0), "face.ply");
    let input = [FrameInput::Scan(Box::new(scan))];
    let mut errors = Vec::new();
    for method in Method::ALL {
        let options = RegisterOptions {
            method,
            ..RegisterOptions::default()
        };
        let out = silent(|p| reg.register(&input, &options, p)).expect("registers");
        errors.push((
            method,
            median_error(&out.frames[0].vertices, &truth, reg.model().region_count),
        ));
    }
    let full = errors[0].1;
    let encoder = errors[2].1;
    assert!(
        full < encoder,
        "the fit must improve on the encoder: {errors:?}"
    );
    let _ = UnitChoice::Auto;
    let _: Option<RegisterError> = None;
}
