//! The face models on real faces (Yale B crops, read from the shared data folder) and on
//! images without one. Skips with a note when the converted models or the data are
//! absent (`scripts/test.sh` sets `MIEN_REQUIRE_MEDIAPIPE=1`: in CI the models must be
//! there).

mod support;

use std::sync::Mutex;

use glam::Vec2;
use image::RgbImage;
use mien_photo::landmarks::index;
use mien_photo::{
    FaceFinder, FoundFace, Options, PhotoError, PhotoImage, RoiSource, decode_image, find_face,
};
use support::{canvas, encode, models_or_skip, paste_scaled, yaleb, yaleb01};

/// One finder for the whole file (opening the sessions costs more than a run).
static FINDER: Mutex<Option<FaceFinder>> = Mutex::new(None);

fn find(img: &RgbImage) -> Option<Result<FoundFace, PhotoError>> {
    find_with(img, |_| {})
}

fn find_with(
    img: &RgbImage,
    tweak: impl FnOnce(&mut Options),
) -> Option<Result<FoundFace, PhotoError>> {
    let models = models_or_skip()?;
    let mut options = Options {
        models: Some(models),
        ..Options::default()
    };
    tweak(&mut options);
    let mut guard = FINDER.lock().unwrap_or_else(|e| e.into_inner());
    if guard.is_none() {
        *guard = Some(FaceFinder::open(&options).expect("open the MediaPipe models"));
    }
    let finder = guard.as_mut()?;
    let photo = PhotoImage {
        rgb: img.clone(),
        stored_size: img.dimensions(),
        orientation: image::metadata::Orientation::NoTransforms,
        format: "test".to_string(),
        color: "Rgb8".to_string(),
        had_alpha: false,
    };
    Some(finder.find(&photo, &options))
}

fn xy(f: &FoundFace, i: usize) -> Vec2 {
    f.landmarks.xy(i).expect("468 landmarks")
}

/// Eyes left/right of the nose, above it; nose above the mouth; mouth corners ordered;
/// forehead above chin; all points inside the face box grown by half.
fn assert_plausible(f: &FoundFace, what: &str) {
    assert_eq!(f.landmarks.points.len(), 468, "{what}");
    let (el, er) = (
        xy(f, index::EYE_OUTER_IMAGE_LEFT),
        xy(f, index::EYE_OUTER_IMAGE_RIGHT),
    );
    let nose = xy(f, index::NOSE_TIP);
    let (ml, mr) = (
        xy(f, index::MOUTH_CORNER_IMAGE_LEFT),
        xy(f, index::MOUTH_CORNER_IMAGE_RIGHT),
    );
    let (top, chin) = (xy(f, index::FOREHEAD), xy(f, index::CHIN));
    let msg = format!(
        "{what}: eyes {el} {er}, nose {nose}, mouth {ml} {mr}, forehead {top}, chin {chin}"
    );
    assert!(el.x < nose.x && nose.x < er.x, "{msg}");
    assert!(ml.x < mr.x, "{msg}");
    assert!(el.y < nose.y && er.y < nose.y, "{msg}");
    assert!(nose.y < ml.y && nose.y < mr.y, "{msg}");
    assert!(top.y < el.y && chin.y > ml.y, "{msg}");
    // The nose tip is the landmark closest to the camera, or nearly.
    let zmin = f
        .landmarks
        .points
        .iter()
        .map(|p| p.z)
        .fold(f32::INFINITY, f32::min);
    let znose = f.landmarks.points[index::NOSE_TIP].z;
    assert!(
        znose < 0.0 && znose - zmin < 0.1 * (er.x - el.x),
        "{msg}; z nose {znose}, min {zmin}"
    );
    let b = f.face_box;
    let grow = Vec2::new(b.width(), b.height()) * 0.5;
    for (i, p) in f.landmarks.points.iter().enumerate() {
        let q = p.truncate();
        assert!(
            q.cmpge(b.min - grow).all() && q.cmple(b.max + grow).all(),
            "{what}: landmark {i} at {q} far outside the face box {b:?}"
        );
    }
}

fn report(f: &FoundFace, what: &str) {
    println!(
        "{what}: source {:?}, {} detected, score {:.3}, box {:.1?}..{:.1?}, roi {:?}, timings {:?}, message {:?}",
        f.source,
        f.faces_detected,
        f.landmarks.score,
        f.face_box.min,
        f.face_box.max,
        f.landmarks.roi,
        f.timings,
        f.message
    );
    for i in [
        index::EYE_OUTER_IMAGE_LEFT,
        index::EYE_OUTER_IMAGE_RIGHT,
        index::NOSE_TIP,
        index::MOUTH_CORNER_IMAGE_LEFT,
        index::MOUTH_CORNER_IMAGE_RIGHT,
        index::CHIN,
        index::FOREHEAD,
    ] {
        println!("  {i:3}: {:.1?}", f.landmarks.points[i]);
    }
}

#[test]
fn tight_yale_crop_finds_the_face() {
    let Some(img) = yaleb01() else { return };
    let Some(found) = find(&img) else { return };
    let f = found.expect("a face in the Yale B crop");
    report(&f, "tight crop");
    support::save_overlay(&img, &f, "tight_crop");
    assert!(f.landmarks.score > 0.9, "{}", f.landmarks.score);
    // The face fills the crop: its landmarks come from the whole photo, whether the
    // detector saw it or not.
    assert_eq!(f.source, RoiSource::WholeImage);
    {
        assert!(
            f.message
                .as_deref()
                .is_some_and(|m| m.contains("whole photo"))
        );
    }
    assert_plausible(&f, "tight crop");
}

/// Mean and largest distance between two landmark sets (x, y), over all 468 points and
/// over the seven named ones.
fn distances(a: &[Vec2], b: &[Vec2]) -> (f32, f32, f32) {
    let d: Vec<f32> = a.iter().zip(b).map(|(p, q)| p.distance(*q)).collect();
    let mean = d.iter().sum::<f32>() / d.len() as f32;
    let named = [
        index::EYE_OUTER_IMAGE_LEFT,
        index::EYE_OUTER_IMAGE_RIGHT,
        index::NOSE_TIP,
        index::MOUTH_CORNER_IMAGE_LEFT,
        index::MOUTH_CORNER_IMAGE_RIGHT,
    ];
    let named_max = named.iter().map(|&i| d[i]).fold(0.0, f32::max);
    let max = d.iter().copied().fold(0.0, f32::max);
    (mean, named_max, max)
}

fn points(f: &FoundFace) -> Vec<Vec2> {
    f.landmarks.points.iter().map(|p| p.truncate()).collect()
}

#[test]
fn whole_image_fallback_agrees_with_the_detector() {
    let Some(img) = yaleb01() else { return };
    let Some(detected) = find(&img) else { return };
    let detected = detected.expect("face");
    // A score threshold no detection can pass: the detector finds nothing, the whole
    // crop is taken as the ROI.
    let fallback = find_with(&img, |o| o.detector.min_score = 1.1)
        .expect("models")
        .expect("face from the whole-image ROI");
    report(&fallback, "whole-image fallback");
    support::save_overlay(&img, &fallback, "tight_crop_fallback");
    assert_eq!(fallback.source, RoiSource::WholeImage);
    assert_eq!(fallback.faces_detected, 0);
    assert!(fallback.detection.is_none());
    assert!(
        fallback
            .message
            .as_deref()
            .is_some_and(|m| m.contains("no face"))
    );
    assert_plausible(&fallback, "whole-image fallback");
    let (mean, named, max) = distances(&points(&detected), &points(&fallback));
    println!(
        "detector vs whole image: mean {mean:.2} px, named max {named:.2} px, max {max:.2} px"
    );
    assert!(mean < 2.0 && named < 3.0, "mean {mean}, named {named}");
}

#[test]
fn the_crop_pasted_small_lands_on_the_same_face_points() {
    let Some(img) = yaleb01() else { return };
    let Some(tight) = find(&img) else { return };
    let tight = tight.expect("face in the tight crop");
    let (scale, ox, oy) = (0.75f32, 250i64, 130i64);
    let mut big = canvas(640, 480, 128);
    paste_scaled(&mut big, &img, scale, ox, oy);
    let f = find(&big).expect("models").expect("face in the canvas");
    report(&f, "pasted 0.75x");
    support::save_overlay(&big, &f, "pasted_small");
    assert_eq!(
        f.source,
        RoiSource::Detector,
        "the detector must find the pasted face"
    );
    assert_eq!(f.faces_detected, 1);
    assert!(f.message.is_none());
    assert_plausible(&f, "pasted small");
    // The detection box lies on the pasted face.
    let c = f.face_box.centre();
    let (w, h) = (img.width() as f32 * scale, img.height() as f32 * scale);
    assert!(
        c.x > ox as f32 && c.x < ox as f32 + w && c.y > oy as f32 && c.y < oy as f32 + h,
        "{c}"
    );
    // Mapped back into the crop's pixels, the landmarks match those of the crop itself.
    let back: Vec<Vec2> = points(&f)
        .iter()
        .map(|p| (*p - Vec2::new(ox as f32, oy as f32)) / scale)
        .collect();
    let (mean, named, max) = distances(&back, &points(&tight));
    println!(
        "pasted vs tight (crop pixels): mean {mean:.2} px, named max {named:.2} px, max {max:.2} px"
    );
    assert!(
        mean < 4.0 && named < 4.0,
        "mean {mean}, named {named}, max {max}"
    );
}

#[test]
fn of_two_faces_the_largest_is_used() {
    let Some(img) = yaleb01() else { return };
    let Some(other) = yaleb("yaleB02", "yaleB02_P00A+000E+00.pgm") else {
        return;
    };
    let mut big = canvas(800, 480, 120);
    // BlazeFace is only moderately sure of these tight crops pasted on grey (scores
    // 0.45 to 0.8; faces under ~150 px in an 800 px wide photo are missed), so the
    // smaller face is subject 02 at its own size and the larger one subject 01 × 1.2.
    paste_scaled(&mut big, &other, 1.0, 560, 150); // the small face, on the right
    paste_scaled(&mut big, &img, 1.2, 80, 100); // the large one, on the left
    let Some(found) = find(&big) else { return };
    let f = found.expect("faces");
    report(&f, "two faces");
    support::save_overlay(&big, &f, "two_faces");
    assert_eq!(f.source, RoiSource::Detector);
    assert_eq!(f.faces_detected, 2, "{:?}", f.message);
    let msg = f.message.clone().unwrap_or_default();
    assert!(msg.contains("2 faces") && msg.contains("largest"), "{msg}");
    let c = f.face_box.centre();
    assert!(
        c.x > 80.0 && c.x < 282.0 && c.y > 100.0 && c.y < 331.0,
        "used the box at {c}"
    );
    assert_plausible(&f, "two faces");
    let nose = xy(&f, index::NOSE_TIP);
    assert!(nose.x < 400.0, "nose at {nose}");
}

#[test]
fn flat_grey_and_noise_have_no_face() {
    let grey = canvas(256, 256, 128);
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let noise = RgbImage::from_fn(256, 256, |_, _| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let v = (state >> 56) as u8;
        image::Rgb([v, (state >> 48) as u8, (state >> 40) as u8])
    });
    for (img, what) in [(grey, "flat grey"), (noise, "noise")] {
        let Some(found) = find(&img) else { return };
        match found {
            Err(PhotoError::NoFace { detail }) => {
                println!("{what}: {detail}");
                assert!(detail.contains("face score"), "{detail}");
            }
            Err(e) => panic!("{what}: expected NoFace, got {e}"),
            Ok(f) => panic!("{what}: found a face with score {}", f.landmarks.score),
        }
    }
}

#[test]
fn every_subject_frontal_crop_gets_plausible_landmarks() {
    let Some(dir) = support::yaleb_dir() else {
        return;
    };
    let mut subjects: Vec<String> = std::fs::read_dir(&dir)
        .expect("read the Yale B folder")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with("yaleB"))
        .collect();
    subjects.sort();
    let mut done = 0;
    let mut detected = 0;
    for s in &subjects {
        let Some(img) = yaleb(s, &format!("{s}_P00A+000E+00.pgm")) else {
            continue;
        };
        let Some(found) = find(&img) else { return };
        let f = found.unwrap_or_else(|e| panic!("{s}: {e}"));
        assert!(f.landmarks.score > 0.9, "{s}: score {}", f.landmarks.score);
        assert_plausible(&f, s);
        done += 1;
        detected += usize::from(f.source == RoiSource::Detector);
    }
    println!(
        "{done} subjects, detector found {detected}, whole-image fallback {}",
        done - detected
    );
    assert!(
        done >= 20,
        "only {done} subjects read from {}",
        dir.display()
    );
}

#[test]
fn find_face_reads_a_jpeg_file_and_times_each_stage() {
    let Some(img) = yaleb01() else { return };
    let Some(models) = models_or_skip() else {
        return;
    };
    let mut big = canvas(480, 360, 100);
    paste_scaled(&mut big, &img, 1.0, 150, 80);
    let dir = mien_tests::scratch!("jpeg");
    let path = dir.join("face.jpg");
    std::fs::write(
        &path,
        encode(
            &image::DynamicImage::ImageRgb8(big),
            image::ImageFormat::Jpeg,
        ),
    )
    .expect("write jpeg");
    let options = Options {
        models: Some(models),
        ..Options::default()
    };
    let f = find_face(&path, &options).expect("face in the JPEG");
    report(&f, "jpeg file");
    assert_eq!(f.image_size, (480, 360));
    assert_plausible(&f, "jpeg file");
    let t = f.timings;
    assert!(
        t.decode_ms > 0.0 && t.detect_ms > 0.0 && t.landmarks_ms > 0.0,
        "{t:?}"
    );
    // The same bytes decoded in memory give the same image.
    let bytes = std::fs::read(&path).expect("read back");
    let photo = decode_image(&bytes, "face.jpg", &options.input).expect("decode");
    assert_eq!((photo.width(), photo.height()), (480, 360));
}

#[test]
fn missing_models_are_a_typed_error() {
    let options = Options {
        models: Some(mien_photo::ModelPaths {
            detector: "/nonexistent/face_detection_short_range.onnx".into(),
            landmarks: "/nonexistent/face_landmark.onnx".into(),
        }),
        ..Options::default()
    };
    match FaceFinder::open(&options) {
        Err(PhotoError::Runtime(m)) => assert!(m.contains("face_detection_short_range"), "{m}"),
        Err(e) => panic!("unexpected {e:?}"),
        Ok(_) => panic!("opened models that do not exist"),
    }
    let err = mien_photo::ModelPaths::in_dir(std::path::Path::new("/nonexistent")).unwrap_err();
    assert!(matches!(err, PhotoError::ModelMissing { .. }), "{err:?}");
}

#[test]
fn a_tilted_face_gets_a_rotated_roi_and_the_same_landmarks() {
    let Some(img) = yaleb01() else { return };
    let mut upright = canvas(480, 480, 128);
    paste_scaled(&mut upright, &img, 1.0, 156, 144);
    let Some(level) = find(&upright) else { return };
    let level = level.expect("upright face");
    let angle = 20f32.to_radians();
    let tilted = support::rotated(&upright, angle, 128);
    let f = find(&tilted).expect("models").expect("tilted face");
    report(&f, "tilted 20°");
    support::save_overlay(&tilted, &f, "tilted");
    assert_eq!(f.source, RoiSource::Detector);
    let got = f.landmarks.roi.rotation.to_degrees();
    assert!((got - 20.0).abs() < 3.0, "ROI rotation {got}°");
    // Turn the upright landmarks by the same angle: they must match.
    let centre = Vec2::splat(240.0);
    let expected: Vec<Vec2> = points(&level)
        .iter()
        .map(|p| support::turn(*p, centre, angle))
        .collect();
    let (mean, named, max) = distances(&points(&f), &expected);
    println!(
        "tilted vs turned upright: mean {mean:.2} px, named max {named:.2} px, max {max:.2} px"
    );
    assert!(
        mean < 3.0 && named < 4.0,
        "mean {mean}, named {named}, max {max}"
    );
}

#[test]
fn a_tiny_decoded_photo_is_refused_by_the_finder() {
    let Some(found) = find(&canvas(20, 300, 128)) else {
        return;
    };
    match found {
        Err(PhotoError::TooSmall {
            width, height, min, ..
        }) => {
            assert_eq!((width, height, min), (20, 300, 32))
        }
        other => panic!("expected TooSmall, got {other:?}"),
    }
}
