//! The entry point: photo → face box → 468 landmarks, with what happened on the way.
//!
//! Objective: one face of a photo, its landmarks in photo pixels, and enough context
//! for the UI (how many faces, which was used, how long each stage took).
//!
//! Steps: decode ([`crate::image_input`]); build the resampling pyramid; detect all
//! faces ([`crate::detect`]); take the largest detection (by box area) and its ROI;
//! landmarks with refinement ([`crate::landmarks`]). If the landmark model's face score
//! stays under `min_face_score` the next detection is tried.
//!
//! The whole photo is the ROI instead ([`RoiSource::WholeImage`]) when
//! - no detection is confirmed (none found, or the landmark model rejects them all): a
//!   tight face crop, like the Yale B crops, is often too close for the short-range
//!   detector; the face score must then reach [`WholeImageOptions::min_score`], lower
//!   than `min_face_score` because harsh side light lowers it on real faces (a note says
//!   so below `min_face_score`); or
//! - the landmarks found on the whole photo reach `min_face_score` and span
//!   [`WholeImageOptions::tight_span`] of it or more (a tight crop): there the
//!   detector's box is often partial or on a wrong face, and the whole-photo landmarks
//!   match the ground truth better (`docs/face-normals.md`, "Which landmarks").
//!
//! With neither, the result is [`PhotoError::NoFace`].
//!
//! All coordinates are continuous pixels of the upright photo (EXIF orientation
//! applied): x right, y down, pixel centres at +0.5.

use std::path::Path;
use std::time::Instant;

use mien_model::SessionOptions;

use crate::PhotoError;
use crate::detect::{BoundingBox, Detection, DetectorOptions, FaceDetector};
use crate::image_input::{InputOptions, PhotoImage, load_image};
use crate::landmarks::{FaceLandmarks, LandmarkModel, LandmarkOptions, Roi};
use crate::models::{ModelPaths, find_models};
use crate::resample::Pyramid;

/// Everything [`find_face`] can be told.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Options {
    pub input: InputOptions,
    pub detector: DetectorOptions,
    pub landmarks: LandmarkOptions,
    /// ONNX Runtime session options (mien-model's; one intra-op thread by default).
    pub session: SessionOptions,
    /// Where the two model files are; `None` searches ([`crate::models::find_models`]).
    pub models: Option<ModelPaths>,
    /// When the whole photo is the landmarks' ROI.
    pub whole_image: WholeImageOptions,
}

/// When [`FaceFinder::find`] takes the whole photo as the face (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct WholeImageOptions {
    /// Face score the whole-photo landmarks need when no detection is confirmed.
    pub min_score: f32,
    /// Share of the photo's width or height the whole-photo landmarks must span for the
    /// photo to count as a tight crop.
    pub tight_span: f32,
}

impl Default for WholeImageOptions {
    fn default() -> Self {
        Self {
            // Far below the detector-confirmed 0.5: harsh light lowers real faces' scores
            // (docs/face-normals.md, "Which landmarks").
            min_score: 0.05,
            tight_span: 0.6,
        }
    }
}

/// Where the landmark ROI came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoiSource {
    /// A face detection (the largest that the landmark model confirmed).
    Detector,
    /// The whole photo was taken as the face: a tight crop, or no confirmed detection.
    WholeImage,
}

/// Milliseconds per stage.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimings {
    /// Reading and decoding the file (0 when the caller decoded it).
    pub decode_ms: f64,
    /// Pyramid, letterbox, detector, decoding and NMS.
    pub detect_ms: f64,
    /// Crops and landmark model runs (with refinement, two runs per tried face).
    pub landmarks_ms: f64,
}

/// The face found in a photo.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundFace {
    /// The 468 landmarks, their face score and ROI.
    pub landmarks: FaceLandmarks,
    /// The detection box, or with [`RoiSource::WholeImage`] the landmarks' bounding box,
    /// in photo pixels.
    pub face_box: BoundingBox,
    /// The detection used, if any.
    pub detection: Option<Detection>,
    pub source: RoiSource,
    /// How many faces the detector found.
    pub faces_detected: usize,
    /// A note for the user: several faces (which one was used), or the whole-image
    /// fallback.
    pub message: Option<String>,
    /// Size of the upright photo, in pixels.
    pub image_size: (u32, u32),
    pub timings: StageTimings,
}

/// The two models, opened once and reused for many photos.
#[derive(Debug)]
pub struct FaceFinder {
    detector: FaceDetector,
    landmarks: LandmarkModel,
}

impl FaceFinder {
    /// Opens both models (found as `options.models` says).
    pub fn open(options: &Options) -> Result<FaceFinder, PhotoError> {
        let paths = match &options.models {
            Some(p) => p.clone(),
            None => find_models()?,
        };
        Ok(FaceFinder {
            detector: FaceDetector::open(&paths.detector, &options.session)?,
            landmarks: LandmarkModel::open(&paths.landmarks, &options.session)?,
        })
    }

    /// The face of a decoded photo (see the module documentation).
    pub fn find(&mut self, photo: &PhotoImage, options: &Options) -> Result<FoundFace, PhotoError> {
        let image = &photo.rgb;
        let image_size = (image.width(), image.height());
        let min = options.input.min_side;
        if image_size.0 < min || image_size.1 < min {
            return Err(PhotoError::TooSmall {
                what: "the photo".to_string(),
                width: image_size.0,
                height: image_size.1,
                min,
            });
        }
        let t0 = Instant::now();
        let pyramid = Pyramid::new(image);
        let detections = self.detector.detect(image, &pyramid, &options.detector)?;
        let detect_ms = ms(t0);
        let t1 = Instant::now();
        let lm = &options.landmarks;
        let mut tried: Vec<f32> = Vec::new();
        let mut confirmed = None;
        for (i, d) in detections.iter().enumerate() {
            let found =
                self.landmarks
                    .run_refined(&pyramid, &Roi::from_detection(d, lm.roi_scale), lm)?;
            if found.score >= lm.min_face_score {
                confirmed = Some((i, found));
                break;
            }
            tried.push(found.score);
        }
        let timings = |t1: Instant| StageTimings {
            decode_ms: 0.0,
            detect_ms,
            landmarks_ms: ms(t1),
        };
        let whole_roi = Roi::whole_image(image_size.0, image_size.1, lm.roi_scale);
        let wo = &options.whole_image;
        if let Some((i, found)) = confirmed {
            let d = &detections[i];
            // A tight crop: the whole photo's landmarks are confident and fill it. (A photo
            // with a small face gives no confident whole-photo face.)
            let whole = self.landmarks.run_refined(&pyramid, &whole_roi, lm)?;
            let span = span_of(&bounding_box(&whole), image_size);
            if whole.score >= lm.min_face_score && span >= wo.tight_span {
                let face_box = bounding_box(&whole);
                return Ok(FoundFace {
                    landmarks: whole,
                    face_box,
                    detection: Some(d.clone()),
                    source: RoiSource::WholeImage,
                    faces_detected: detections.len(),
                    message: Some(format!(
                        "the face fills {:.0} % of the photo, so its landmarks were found on \
                         the whole photo (a tight crop)",
                        100.0 * span.min(1.0)
                    )),
                    image_size,
                    timings: timings(t1),
                });
            }
            return Ok(FoundFace {
                landmarks: found,
                face_box: d.bbox,
                detection: Some(d.clone()),
                source: RoiSource::Detector,
                faces_detected: detections.len(),
                message: several_message(&detections, i),
                image_size,
                timings: timings(t1),
            });
        }
        let found = self.landmarks.run_refined(&pyramid, &whole_roi, lm)?;
        if found.score < wo.min_score {
            let detector = if detections.is_empty() {
                "the face detector found none".to_string()
            } else {
                format!(
                    "the detector found {} face(s), but the landmark model did not confirm \
                     any (face scores {}; {} needed)",
                    detections.len(),
                    scores(&tried),
                    lm.min_face_score
                )
            };
            return Err(PhotoError::NoFace {
                detail: format!(
                    "{detector}, and the landmark model's face score on the whole photo is \
                     {:.3} ({} needed). Use a photo with one face, seen from the front, \
                     filling a good part of the picture",
                    found.score, wo.min_score
                ),
            });
        }
        let mut message = if detections.is_empty() {
            "the face detector found no face; the whole photo was taken as the face (fine for \
             a tight face crop)"
                .to_string()
        } else {
            format!(
                "the landmark model did not confirm the detector's {} box(es); the whole photo \
                 was taken as the face (fine for a tight face crop)",
                detections.len()
            )
        };
        if found.score < lm.min_face_score {
            message.push_str(&format!(
                "; the landmark model is unsure it is a face (score {:.2}): check the landmarks",
                found.score
            ));
        }
        let face_box = bounding_box(&found);
        Ok(FoundFace {
            landmarks: found,
            face_box,
            detection: None,
            source: RoiSource::WholeImage,
            faces_detected: detections.len(),
            message: Some(message),
            image_size,
            timings: timings(t1),
        })
    }
}

/// The larger share of the photo's width or height the box spans.
fn span_of(b: &BoundingBox, (w, h): (u32, u32)) -> f32 {
    (b.width() / w.max(1) as f32).max(b.height() / h.max(1) as f32)
}

/// Reads the photo at `path` and finds its face: [`load_image`], [`FaceFinder::open`],
/// [`FaceFinder::find`]. To process many photos, open a [`FaceFinder`] once instead.
pub fn find_face(path: &Path, options: &Options) -> Result<FoundFace, PhotoError> {
    let t0 = Instant::now();
    let photo = load_image(path, &options.input)?;
    let decode_ms = ms(t0);
    let mut finder = FaceFinder::open(options)?;
    let mut found = finder.find(&photo, options)?;
    found.timings.decode_ms = decode_ms;
    Ok(found)
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

fn scores(s: &[f32]) -> String {
    s.iter()
        .map(|v| format!("{v:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn several_message(detections: &[Detection], used: usize) -> Option<String> {
    if detections.len() < 2 {
        return None;
    }
    let d = &detections[used];
    let which = if used == 0 {
        "the largest".to_string()
    } else {
        format!(
            "the largest confirmed by the landmark model (number {})",
            used + 1
        )
    };
    Some(format!(
        "{} faces found; using {which}: {:.0} × {:.0} px at ({:.0}, {:.0})",
        detections.len(),
        d.bbox.width(),
        d.bbox.height(),
        d.bbox.min.x,
        d.bbox.min.y
    ))
}

fn bounding_box(l: &FaceLandmarks) -> BoundingBox {
    let mut min = glam::Vec2::splat(f32::INFINITY);
    let mut max = glam::Vec2::splat(f32::NEG_INFINITY);
    for p in &l.points {
        min = min.min(p.truncate());
        max = max.max(p.truncate());
    }
    BoundingBox { min, max }
}
