//! The face-normal network through [`mien_photo::estimate_normals`] on a Yale B crop
//! (format only: the development network is untrained), and the typed error of a graph
//! whose input has the wrong shape. Skips with a note when ONNX Runtime, the MediaPipe
//! models, the bundle (`assets/models/face-normals/`) or the Yale B crops are absent.

mod support;

use std::sync::atomic::AtomicBool;

use image::ImageFormat;
use mien_photo::{NormalNet, NormalsOptions, PhotoError, estimate_normals};

fn bundle_or_skip() -> Option<std::path::PathBuf> {
    if let Err(e) = mien_model::init_onnx_runtime() {
        eprintln!("SKIPPED: {e}");
        return None;
    }
    match mien_photo::find_normal_net() {
        Ok(b) => Some(b),
        Err(e) => {
            eprintln!("SKIPPED: {e}");
            None
        }
    }
}

#[test]
fn a_yale_b_crop_gets_unit_normals_inside_its_crop_and_zero_outside() {
    let Some(bundle) = bundle_or_skip() else {
        return;
    };
    let Some(models) = support::models_or_skip() else {
        return;
    };
    let Some(face) = support::yaleb01() else {
        return;
    };
    let dir = mien_tests::scratch!("photo-normal-net");
    let path = dir.join("face.png");
    std::fs::write(
        &path,
        support::encode(
            &image::DynamicImage::ImageRgb8(face.clone()),
            ImageFormat::Png,
        ),
    )
    .expect("write");
    let mut options = NormalsOptions {
        network: Some(bundle),
        ..Default::default()
    };
    options.face.models = Some(models);
    let mut stages = Vec::new();
    let result = estimate_normals(
        &path,
        &options,
        &mut |f, s| stages.push((f, s.to_string())),
        &AtomicBool::new(false),
    )
    .expect("normals");
    let n = &result.normals;
    assert_eq!((n.width, n.height), face.dimensions());
    assert_eq!(n.normals.len(), (n.width * n.height) as usize);
    assert!(stages.last().is_some_and(|(f, _)| *f == 1.0), "{stages:?}");
    let c = n.crop;
    for j in 0..n.height as usize {
        for i in 0..n.width as usize {
            let k = j * n.width as usize + i;
            let (x, y) = (i as f32 + 0.5, j as f32 + 0.5);
            let inside = x >= c.left && x <= c.left + c.side && y >= c.top && y <= c.top + c.side;
            if n.mask[k] {
                assert!(inside, "({i}, {j}) is face outside the crop {c:?}");
                let len = glam::Vec3::from_array(n.normals[k]).length();
                assert!((len - 1.0).abs() < 1e-4, "{len}");
            } else {
                assert_eq!(n.normals[k], [0.0; 3]);
            }
        }
    }
    // The face region (docs/face-normals.md): all of the landmarks' face oval is face,
    // the eyes and the lips' parting included (where the mask head has holes).
    let oval = mien_photo::normal_net::face_oval(&result.face.landmarks.points).expect("468");
    let inside = mien_photo::normal_net::polygon_mask(&oval, n.width, n.height);
    let in_oval = inside.iter().filter(|&&b| b).count();
    assert!(in_oval > 5000, "{in_oval}");
    for (k, (&o, &m)) in inside.iter().zip(&n.mask).enumerate() {
        assert!(!o || m, "pixel {k} is in the face oval but not face");
    }
    // Upper eyelids (159, 386) and the inner lips (13, 14).
    for i in [159usize, 386, 13, 14] {
        let p = result.face.landmarks.points[i];
        let k = p.y as usize * n.width as usize + p.x as usize;
        assert!(
            n.mask[k],
            "landmark {i} at ({:.1}, {:.1}) is not face",
            p.x, p.y
        );
    }
    let t = result.timings;
    eprintln!(
        "Yale B {}x{}: {} face pixels, crop side {:.1}; ms: decode {:.1}, detect {:.1}, \
         landmarks {:.1}, crop {:.2}, network {:.1}, paste {:.2}",
        n.width,
        n.height,
        n.face_pixels(),
        c.side,
        t.decode_ms,
        t.detect_ms,
        t.landmarks_ms,
        t.crop_ms,
        t.network_ms,
        t.paste_ms
    );
}

#[test]
fn a_graph_with_the_wrong_input_shape_is_a_typed_error() {
    let Some(_) = bundle_or_skip() else {
        return;
    };
    let Some(models) = support::models_or_skip() else {
        return;
    };
    // The landmark model as a "network": input [1, 192, 192, 3], no normals or mask.
    let session =
        mien_model::open_session(&models.landmarks, &Default::default()).expect("landmark model");
    let input = session.inputs()[0].name().to_string();
    drop(session);
    let dir = mien_tests::scratch!("photo-normal-net-wrong");
    std::fs::copy(&models.landmarks, dir.join("g.onnx")).expect("copy");
    std::fs::write(
        dir.join("manifest.json"),
        format!(
            r#"{{"format": "mien-network", "kind": "face_normals", "graph": "g.onnx",
                "input": {{"name": "{input}"}}, "crop": {{"scale": 1.1, "resolution": 128}}}}"#
        ),
    )
    .expect("write");
    let e = NormalNet::open(&dir, &Default::default()).unwrap_err();
    assert!(matches!(e, PhotoError::BadNetwork { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("g.onnx") && msg.contains("[B, 3, 128, 128]"),
        "{msg}"
    );
}

/// The two ways to the landmarks of a Yale B crop: the detector's ROI (what
/// `FaceFinder::find` takes when BlazeFace finds the face) and the whole photo as the ROI
/// (the fallback, and what the Python side's `LandmarkModel.run_tight_crop` does), both
/// refined once; their crop boxes (`docs/face-normals.md`) and landmarks compared on the
/// frontal image of each validation subject. Prints the numbers (`--nocapture`).
#[test]
fn detector_and_whole_image_rois_give_nearby_crops_on_yale_b() {
    use mien_photo::normal_net::CropBox;
    use mien_photo::resample::Pyramid;
    use mien_photo::{FaceFinder, LandmarkOptions, PhotoImage, Roi, RoiSource};

    let Some(models) = support::models_or_skip() else {
        return;
    };
    if support::yaleb_dir().is_none() {
        return;
    }
    let mut options = mien_photo::Options {
        models: Some(models.clone()),
        ..Default::default()
    };
    options.landmarks = LandmarkOptions::default();
    let mut finder = FaceFinder::open(&options).expect("models");
    let mut landmarks = mien_photo::LandmarkModel::open(&models.landmarks, &options.session)
        .expect("landmark model");
    let mut detected = 0;
    for subject in [
        "yaleB02", "yaleB06", "yaleB10", "yaleB15", "yaleB19", "yaleB23",
    ] {
        let Some(rgb) = support::yaleb(subject, &format!("{subject}_P00A+000E+00.pgm")) else {
            return;
        };
        let (w, h) = rgb.dimensions();
        let photo = PhotoImage {
            rgb: rgb.clone(),
            stored_size: (w, h),
            orientation: image::metadata::Orientation::NoTransforms,
            format: "Pgm".to_string(),
            color: "L8".to_string(),
            had_alpha: false,
        };
        let found = finder.find(&photo, &options).expect("a face");
        let pyramid = Pyramid::new(&rgb);
        let whole = landmarks
            .run_refined(
                &pyramid,
                &Roi::whole_image(w, h, options.landmarks.roi_scale),
                &options.landmarks,
            )
            .expect("whole-image landmarks");
        let crop = |p: &[glam::Vec3]| CropBox::of_points(p.iter().map(|q| q.truncate()), 1.1);
        let (a, b) = (
            crop(&found.landmarks.points).unwrap(),
            crop(&whole.points).unwrap(),
        );
        let mean_px = found
            .landmarks
            .points
            .iter()
            .zip(&whole.points)
            .map(|(p, q)| (p.truncate() - q.truncate()).length())
            .sum::<f32>()
            / whole.points.len() as f32;
        detected += usize::from(found.source == RoiSource::Detector);
        eprintln!(
            "{subject}: app path {:?} ({} detections); crop app ({:.1}, {:.1}, side {:.1}) vs \
             whole image ({:.1}, {:.1}, side {:.1}); landmarks differ by {mean_px:.2} px on average",
            found.source, found.faces_detected, a.left, a.top, a.side, b.left, b.top, b.side
        );
        // Both paths find the same face: crops within a tenth of their side.
        assert!(
            (a.left - b.left).abs() < 0.1 * b.side
                && (a.top - b.top).abs() < 0.1 * b.side
                && (a.side - b.side).abs() < 0.1 * b.side,
            "{subject}: {a:?} vs {b:?}"
        );
    }
    eprintln!("{detected} of 6 frontal validation crops go through the detector in the app");
}
