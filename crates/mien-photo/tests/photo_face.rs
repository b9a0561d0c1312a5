//! The whole way from a photo to a fitted, normal-mapped face
//! ([`mien_photo::PhotoFaceEstimator`]) on real Yale B crops (thesis §6.3, Figure 6.5):
//! the fit sits on the landmarks, looks frontal for a frontal subject, and the baked map
//! covers the face with detail that departs from flat but not wildly. Skips with a note
//! when ONNX Runtime, the MediaPipe models or the Yale B crops are absent.

mod support;

use std::sync::atomic::AtomicBool;

use image::ImageFormat;
use mien_model::{Bundle, BundleOptions};
use mien_photo::{PhotoError, PhotoFaceEstimator, PhotoFaceOptions};

fn bundle() -> Bundle {
    support::ict_mae_native()
}

fn options_or_skip() -> Option<PhotoFaceOptions> {
    if let Err(e) = mien_model::init_onnx_runtime() {
        eprintln!("SKIPPED: {e}");
        return None;
    }
    let models = support::models_or_skip()?;
    let mut options = PhotoFaceOptions::default();
    options.normals.face.models = Some(models);
    options.bake.size = 512;
    Some(options)
}

#[test]
fn yale_b_crops_fit_frontal_faces_and_bake_their_detail() {
    let Some(options) = options_or_skip() else {
        return;
    };
    let mut estimator = PhotoFaceEstimator::open(&options, &bundle()).expect("estimator opens");
    let dir = mien_tests::scratch!("photo-face");
    for subject in ["yaleB02", "yaleB06"] {
        let Some(face) = support::yaleb(subject, &format!("{subject}_P00A+000E+00.pgm")) else {
            return;
        };
        let path = dir.join(format!("{subject}.png"));
        std::fs::write(
            &path,
            support::encode(&image::DynamicImage::ImageRgb8(face), ImageFormat::Png),
        )
        .expect("write");
        let mut stages = Vec::new();
        let result = estimator
            .run(
                &path,
                &options,
                &mut |f, s| stages.push((f, s.to_string())),
                &AtomicBool::new(false),
            )
            .expect("photo face");
        let fit = &result.fit;
        let [yaw, pitch, roll] = fit.pose.euler_deg();
        let map = &result.uv_map;
        let mut angles = Vec::new();
        for y in 0..map.height {
            for x in 0..map.width {
                if map.covered[(y * map.width + x) as usize] {
                    angles.push(
                        map.normal(x, y)
                            .unwrap()
                            .angle_between(glam::Vec3::Z)
                            .to_degrees(),
                    );
                }
            }
        }
        angles.sort_by(f32::total_cmp);
        let median = angles.get(angles.len() / 2).copied().unwrap_or(f32::NAN);
        let t = &result.timings;
        println!(
            "{subject}: rms {:.2} px ({:.2} mm), scale {:.2} px/mm, yaw {yaw:.1}° pitch {pitch:.1}° \
             roll {roll:.1}°, coverage {:.3}, median detail {median:.1}°; fit {:.0} ms, bake {:.0} ms",
            fit.rms_px,
            fit.rms_mm,
            fit.pose.scale,
            map.coverage(),
            t.fit_ms,
            t.bake_ms
        );
        assert_eq!(fit.identity.len(), 100);
        assert!(fit.rms_mm < 3.0, "landmarks {} mm off", fit.rms_mm);
        assert!(
            yaw.abs() < 15.0 && roll.abs() < 10.0,
            "pose {yaw} {pitch} {roll}"
        );
        assert!(map.coverage() > 0.1, "coverage {}", map.coverage());
        assert!(median > 1.0 && median < 30.0, "median detail {median}°");
        let fractions: Vec<f32> = stages.iter().map(|s| s.0).collect();
        assert!(fractions.windows(2).all(|w| w[0] <= w[1]), "{stages:?}");
        assert_eq!(fractions.last(), Some(&1.0));
    }
}

#[test]
fn a_face_model_without_native_tensors_is_a_clear_error() {
    let Some(options) = options_or_skip() else {
        return;
    };
    let gan = Bundle::open_with(
        mien_tests::repo_root().join("assets/models/ict-gan"),
        &BundleOptions {
            onnx_runtime: false,
            ..Default::default()
        },
    );
    let Ok(gan) = gan else {
        eprintln!("SKIPPED: ict-gan does not open without ONNX Runtime");
        return;
    };
    let e = PhotoFaceEstimator::open(&options, &gan).unwrap_err();
    assert!(matches!(e, PhotoError::Fit(_)), "{e}");
    assert!(e.to_string().contains("multilinear"), "{e}");
}
