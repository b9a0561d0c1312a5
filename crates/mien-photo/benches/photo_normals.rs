//! Time from a photo to its normal map, by stage: decode, detect + landmarks, network
//! (crop + ONNX Runtime run), paste-back; then to the baked UV map: the landmark fit of
//! `ict-mae`, the bake into a 1024² tangent-space map, and the whole photo → baked map.
//!
//! The photo is the Yale B crop `yaleB01_P00A+000E+00` (from `../shared/data`, or
//! `MIEN_YALEB_DIR`) pasted at 1.6× into a 640 × 480 grey canvas and encoded as JPEG,
//! so the detector has a face to find as in a webcam picture. Needs ONNX Runtime
//! (`ORT_DYLIB_PATH`), the MediaPipe models (`MIEN_MEDIAPIPE_DIR` or
//! `third_party/mediapipe/`) and the face-normal bundle (`assets/models/face-normals/`);
//! without any of them it prints SKIPPED and times nothing.
//!
//! Run: `cargo bench -p mien-photo --bench photo_normals`.

use std::hint::black_box;
use std::sync::atomic::AtomicBool;

use criterion::{Criterion, criterion_group, criterion_main};
use image::ImageFormat;
use mien_photo::landmark_fit::MAPPING_FILE;
use mien_photo::normal_net::paste_back;
use mien_photo::{
    FaceFinder, InputOptions, LandmarkFitOptions, LandmarkMapping, NormalEstimator, NormalNet,
    NormalsOptions, PhotoFaceEstimator, PhotoFaceOptions, decode_image, fit_landmarks,
};
use mien_register::face_model::FaceModel;

#[path = "../tests/support/mod.rs"]
mod support;

fn bench(c: &mut Criterion) {
    let Some(face) = support::yaleb01() else {
        return;
    };
    if support::models_or_skip().is_none() {
        return;
    }
    if let Err(e) = mien_model::init_onnx_runtime() {
        eprintln!("SKIPPED: {e}");
        return;
    }
    let bundle = match mien_photo::find_normal_net() {
        Ok(b) => b,
        Err(e) => {
            eprintln!("SKIPPED: {e}");
            return;
        }
    };
    let mut photo = support::canvas(640, 480, 128);
    support::paste_scaled(&mut photo, &face, 1.6, 180, 60);
    let jpeg = support::encode(&image::DynamicImage::ImageRgb8(photo), ImageFormat::Jpeg);

    let options = NormalsOptions {
        network: Some(bundle.clone()),
        ..Default::default()
    };
    let input = InputOptions::default();
    let decoded = match decode_image(&jpeg, "bench.jpg", &input) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("SKIPPED: {e}");
            return;
        }
    };
    let (mut finder, mut net, mut estimator) = match (
        FaceFinder::open(&options.face),
        NormalNet::open(&bundle, &options.face.session),
        NormalEstimator::open(&options),
    ) {
        (Ok(f), Ok(n), Ok(e)) => (f, n, e),
        (f, n, e) => {
            let why = [f.err(), n.err(), e.err()]
                .into_iter()
                .flatten()
                .map(|e| e.to_string())
                .collect::<Vec<_>>()
                .join("; ");
            eprintln!("SKIPPED: {why}");
            return;
        }
    };
    let found = match finder.find(&decoded, &options.face) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("SKIPPED: no face in the bench photo: {e}");
            return;
        }
    };
    let points = found.landmarks.points.clone();
    let Ok(first) = net.run(&decoded.rgb, &points) else {
        eprintln!("SKIPPED: the network failed");
        return;
    };
    let r = net.manifest().resolution;
    let crop = first.crop;
    let tensor_normals = vec![0.577f32; 3 * r * r];
    let tensor_mask = vec![1.0f32; r * r];

    let mut g = c.benchmark_group("photo_normals_640x480");
    g.sample_size(10);
    g.bench_function("decode", |b| {
        b.iter(|| black_box(decode_image(black_box(&jpeg), "bench.jpg", &input).ok()))
    });
    g.bench_function("detect_and_landmarks", |b| {
        b.iter(|| black_box(finder.find(&decoded, &options.face).ok()))
    });
    g.bench_function("network_crop_and_run_and_paste", |b| {
        b.iter(|| black_box(net.run(&decoded.rgb, &points).ok()))
    });
    g.bench_function("paste_back", |b| {
        b.iter(|| {
            black_box(paste_back(
                &tensor_normals,
                &tensor_mask,
                r,
                &crop,
                640,
                480,
                0.5,
            ))
        })
    });
    g.bench_function("whole_image_to_normal_map", |b| {
        b.iter(|| {
            let cancel = AtomicBool::new(false);
            black_box(
                decode_image(&jpeg, "bench.jpg", &input)
                    .and_then(|p| estimator.estimate_image(&p, &options, &mut |_, _| {}, &cancel))
                    .ok(),
            )
        })
    });
    g.finish();
    bench_fit_and_bake(c, &options, &decoded, &points, &bundle);
    if let Ok(one) =
        estimator.estimate_image(&decoded, &options, &mut |_, _| {}, &AtomicBool::new(false))
    {
        let t = one.timings;
        eprintln!(
            "one run (ms): detect {:.1}, landmarks {:.1}, crop {:.2}, network {:.1}, paste-back {:.2}; \
             {} face pixels, crop side {:.0} px",
            t.detect_ms,
            t.landmarks_ms,
            t.crop_ms,
            t.network_ms,
            t.paste_ms,
            one.normals.face_pixels(),
            one.normals.crop.side
        );
    }
}

/// The landmark fit, the bake and the whole photo → baked map.
fn bench_fit_and_bake(
    c: &mut Criterion,
    options: &NormalsOptions,
    decoded: &mien_photo::PhotoImage,
    points: &[glam::Vec3],
    network: &std::path::Path,
) {
    let face_bundle = support::ict_mae_native();
    let (Ok(model), Ok(mapping)) = (
        FaceModel::new(&face_bundle),
        LandmarkMapping::read(&network.join(MAPPING_FILE)),
    ) else {
        eprintln!("SKIPPED fit and bake: the face model or the landmark table does not open");
        return;
    };
    let face_options = PhotoFaceOptions {
        normals: options.clone(),
        ..Default::default()
    };
    let Ok(mut estimator) = PhotoFaceEstimator::open(&face_options, &face_bundle) else {
        eprintln!("SKIPPED fit and bake: the photo estimator does not open");
        return;
    };
    let cancel = AtomicBool::new(false);
    let Ok(first) = estimator.run_image(decoded.clone(), &face_options, &mut |_, _| {}, &cancel)
    else {
        eprintln!("SKIPPED fit and bake: the bench photo gives no fit");
        return;
    };
    let fit_options = LandmarkFitOptions::default();
    let mut g = c.benchmark_group("photo_face_640x480");
    g.sample_size(10);
    g.bench_function("landmark_fit", |b| {
        b.iter(|| black_box(fit_landmarks(&model, &mapping, points, &fit_options).ok()))
    });
    g.bench_function("bake_1024", |b| {
        b.iter(|| {
            black_box(
                estimator
                    .bake(&first.fit, &first.normals, &face_options.bake)
                    .ok(),
            )
        })
    });
    g.bench_function("whole_image_to_baked_map", |b| {
        b.iter(|| {
            black_box(
                estimator
                    .run_image(decoded.clone(), &face_options, &mut |_, _| {}, &cancel)
                    .ok(),
            )
        })
    });
    g.finish();
    let t = first.timings;
    eprintln!(
        "one run to the baked map (ms): normals {:.1}, fit {:.1}, bake {:.1}; landmarks {:.2} px \
         off, UV coverage {:.1}%",
        t.normals.total_ms(),
        t.fit_ms,
        t.bake_ms,
        first.fit.rms_px,
        100.0 * first.uv_map.coverage()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
