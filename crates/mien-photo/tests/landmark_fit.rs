//! The landmark fit and the UV bake on faces made from the model itself: the landmarks
//! are the projections of a known face through a known camera (with noise and a
//! MediaPipe-like relative depth), the photo normals its rendered normals.

mod support;

use glam::{DQuat, DVec3, Vec2, Vec3};
use mien_model::Bundle;
use mien_photo::landmark_fit::MAPPING_FILE;
use mien_photo::{
    BakeMesh, BakeOptions, FitPose, LandmarkFitOptions, LandmarkMapping, PhotoNormals,
    bake_tangent_space, fit_landmarks, render_camera_normals,
};
use mien_register::face_model::FaceModel;

fn bundle() -> Bundle {
    support::ict_mae_native()
}

fn mapping() -> LandmarkMapping {
    let path = mien_tests::repo_root()
        .join("assets/models/face-normals")
        .join(MAPPING_FILE);
    LandmarkMapping::read(&path).expect("landmark table reads")
}

/// Deterministic values in [-1, 1].
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

struct Truth {
    vertices: Vec<Vec3>,
    pose: FitPose,
    landmarks: Vec<Vec3>,
}

fn truth(model: &FaceModel, map: &LandmarkMapping, seed: u64, yaw_deg: f64) -> Truth {
    let mut rng = Lcg(seed);
    let id: Vec<f64> = (0..model.dims[0])
        .map(|k| model.id_mean[k] + 0.8 * rng.next() * model.id_std[k])
        .collect();
    let exp: Vec<f64> = (0..model.dims[1])
        .map(|k| model.exp_mean[k] + 0.5 * rng.next().max(0.0) * model.exp_std[k])
        .collect();
    let vertices = model.decode(&id, &exp);
    let pose = FitPose {
        scale: 2.5,
        rotation: DQuat::from_euler(
            glam::EulerRot::YXZ,
            yaw_deg.to_radians(),
            (-6.0_f64).to_radians(),
            4.0_f64.to_radians(),
        ),
        translation: DVec3::new(320.0, -260.0, 40.0),
    };
    let mean_depth = map
        .vertices
        .iter()
        .map(|&v| pose.camera(vertices[v]).z)
        .sum::<f64>()
        / map.vertices.len() as f64;
    let landmarks = map
        .vertices
        .iter()
        .map(|&v| {
            let c = pose.camera(vertices[v]);
            // 1 px of noise; MediaPipe's depth: relative and 20% too flat.
            Vec3::new(
                (c.x + rng.next()) as f32,
                (-c.y + rng.next()) as f32,
                (-(c.z - mean_depth) * 0.8) as f32,
            )
        })
        .collect();
    Truth {
        vertices,
        pose,
        landmarks,
    }
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// Median distance over the narrow face after a similarity alignment of `a` onto `b`
/// (landmarks fix a face only up to its size: a larger face farther away looks the same).
fn face_error_mm(model: &FaceModel, a: &[Vec3], b: &[Vec3]) -> f32 {
    let n = model.region_count;
    let align = mien_mesh::kabsch(
        &a[..n],
        &b[..n],
        None,
        &mien_mesh::KabschOptions { allow_scale: true },
    )
    .unwrap()
    .target_from_source;
    median((0..n).map(|i| align.apply(a[i]).distance(b[i])).collect())
}

#[test]
fn the_fit_recovers_pose_and_shape_of_a_model_face() {
    let b = bundle();
    let model = FaceModel::new(&b).unwrap();
    let map = mapping();
    for (seed, yaw) in [(1, 0.0), (2, 25.0), (3, -35.0)] {
        let t = truth(&model, &map, seed, yaw);
        let fit = fit_landmarks(&model, &map, &t.landmarks, &LandmarkFitOptions::default())
            .expect("the fit runs");
        let angle = fit
            .pose
            .rotation
            .angle_between(t.pose.rotation)
            .to_degrees();
        let err = face_error_mm(&model, &fit.vertices, &t.vertices);
        let mean_err = face_error_mm(&model, &model.mean_face, &t.vertices);
        println!(
            "yaw {yaw}: rotation error {angle:.2}°, scale {:.3} (truth 2.5), rms {:.2} px, \
             face error {err:.2} mm (mean face {mean_err:.2} mm), rounds {:?}",
            fit.pose.scale, fit.rms_px, fit.data_term_per_round
        );
        assert!(angle < 3.0, "rotation off by {angle}°");
        assert!(
            (fit.pose.scale / 2.5 - 1.0).abs() < 0.08,
            "scale {}",
            fit.pose.scale
        );
        assert!(fit.rms_px < 3.0, "landmark rms {} px", fit.rms_px);
        assert!(
            err < 0.5 * mean_err,
            "fit {err} mm vs mean face {mean_err} mm"
        );
        let rounds = &fit.data_term_per_round;
        assert!(rounds.last() <= rounds.first());
    }
}

#[test]
fn bad_landmarks_are_errors_not_panics() {
    let b = bundle();
    let model = FaceModel::new(&b).unwrap();
    let map = mapping();
    let o = LandmarkFitOptions::default();
    assert!(fit_landmarks(&model, &map, &[Vec3::ZERO; 3], &o).is_err());
    let mut nan = vec![Vec3::new(100.0, 100.0, 0.0); 468];
    nan[7].x = f32::NAN;
    assert!(fit_landmarks(&model, &map, &nan, &o).is_err());
    // All landmarks on one point: no pose.
    assert!(fit_landmarks(&model, &map, &vec![Vec3::splat(5.0); 468], &o).is_err());
}

/// The camera-frame normals of `vertices` seen through `pose`, as the photo's map.
fn render_normals(
    vertices: &[Vec3],
    triangles: &[[u32; 3]],
    pose: &FitPose,
    size: (u32, u32),
) -> PhotoNormals {
    let r = render_camera_normals(vertices, triangles, pose, size).unwrap();
    PhotoNormals {
        width: r.width,
        height: r.height,
        normals: r.normals,
        mask: r.mask,
        crop: mien_photo::CropBox {
            left: 0.0,
            top: 0.0,
            side: 10.0,
        },
        timings: Default::default(),
    }
}

#[test]
fn a_photo_of_the_fitted_face_itself_bakes_to_flat_and_another_face_does_not() {
    let b = bundle();
    let model = FaceModel::new(&b).unwrap();
    let uvs: Vec<Vec2> = b.template().uvs.clone().expect("template UVs");
    let map = mapping();
    let t = truth(&model, &map, 5, 15.0);
    let photo = render_normals(&t.vertices, &model.triangles, &t.pose, (640, 520));
    let options = BakeOptions {
        size: 256,
        ..Default::default()
    };
    let mesh = BakeMesh {
        positions: &t.vertices,
        triangles: &model.triangles,
        uvs: &uvs,
    };
    let own = bake_tangent_space(mesh, &t.pose, &photo, &options).unwrap();
    let coverage = own.coverage();
    let mut angles = Vec::new();
    for y in 0..own.height {
        for x in 0..own.width {
            if own.covered[(y * own.width + x) as usize] {
                angles.push(
                    own.normal(x, y)
                        .unwrap()
                        .angle_between(Vec3::Z)
                        .to_degrees(),
                );
            }
        }
    }
    let own_median = median(angles.clone());
    println!("own face: coverage {coverage:.3}, median {own_median:.2}°");
    assert!(coverage > 0.05, "coverage {coverage}");
    assert!(own_median < 1.0, "median deviation from flat {own_median}°");

    // Baked onto the mean face instead, the map carries the difference of the shapes.
    let mean = BakeMesh {
        positions: &model.mean_face,
        ..mesh
    };
    let other = bake_tangent_space(mean, &t.pose, &photo, &options).unwrap();
    let mut other_angles = Vec::new();
    for y in 0..other.height {
        for x in 0..other.width {
            if other.covered[(y * other.width + x) as usize] {
                other_angles.push(
                    other
                        .normal(x, y)
                        .unwrap()
                        .angle_between(Vec3::Z)
                        .to_degrees(),
                );
            }
        }
    }
    let other_median = median(other_angles);
    println!("mean face: median {other_median:.2}°");
    assert!(other_median > 2.0 * own_median.max(0.5));
}
