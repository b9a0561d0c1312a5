//! Face detection with MediaPipe's BlazeFace short-range model
//! (`face_detection_short_range.onnx`, converted from MediaPipe 0.10.14's TFLite file).
//!
//! Objective: every face in the photo as a box, six keypoints and a score.
//!
//! Pipeline (MediaPipe's `face_detection_short_range.pbtxt` and `face_detection.pbtxt`):
//!
//! 1. Letterbox: the whole photo is scaled by `s = 128 / max(W, H)` (aspect kept) into
//!    the middle of a 128 × 128 tensor; the bars are black (`BORDER_ZERO`). Input
//!    `[1, 128, 128, 3]`, RGB, HWC, values in **[-1, 1]** (`output_tensor_float_range`).
//! 2. The model outputs `regressors [1, 896, 16]` and `classificators [1, 896, 1]`
//!    (score logits), one row per SSD anchor ([`ssd_anchors`]).
//! 3. Decoding (`TensorsToDetectionsCalculator`, x/y/w/h scale 128, anchors of fixed size
//!    1): per anchor `a` with centre `(ax, ay)` in [0, 1] tensor units, row `r`:
//!    box centre `(ax + r0/128, ay + r1/128)`, size `(r2/128, r3/128)`; keypoint `k` at
//!    `(ax + r[4+2k]/128, ay + r[5+2k]/128)`. Score `sigmoid(clamp(logit, ±100))`; rows
//!    under `min_score` (0.5) are dropped.
//! 4. Weighted non-max suppression (IoU > 0.3): highest score first, every remaining
//!    detection overlapping it is merged into a score-weighted mean of boxes and
//!    keypoints; the merged detection keeps the top score.
//! 5. Tensor coordinates are mapped back through the letterbox to photo pixels.
//!
//! Keypoints, in the model's order ([`Keypoint`]): the eye that appears on the image's
//! left (the subject's right eye), the other eye, nose tip, mouth centre, and the ear
//! tragions, image-left one first.
//!
//! Output coordinates: continuous photo pixels (x right, y down, pixel centres at +0.5),
//! boxes axis-aligned. Detections are sorted by box area, largest first.

use std::path::Path;

use glam::Vec2;
use image::RgbImage;
use mien_model::SessionOptions;
use ort::session::Session;
use ort::value::TensorRef;

use crate::PhotoError;
use crate::resample::{Border, Footprint, Pyramid};

/// Side of the detector's square input, in pixels.
pub const DETECTOR_SIZE: usize = 128;
/// Number of SSD anchors of the short-range model.
pub const NUM_ANCHORS: usize = 896;
/// Values per anchor in `regressors`: box (4) + 6 keypoints × 2.
const NUM_COORDS: usize = 16;

/// The six BlazeFace keypoints, in output order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keypoint {
    /// The eye on the image's left (the subject's right eye in a frontal photo).
    EyeImageLeft = 0,
    /// The eye on the image's right.
    EyeImageRight = 1,
    NoseTip = 2,
    MouthCentre = 3,
    /// The ear tragion on the image's left.
    EarImageLeft = 4,
    /// The ear tragion on the image's right.
    EarImageRight = 5,
}

/// Options of [`FaceDetector::detect`].
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorOptions {
    /// Detections with a lower score are dropped (MediaPipe: 0.5).
    pub min_score: f32,
    /// Logits are clamped to ± this before the sigmoid (MediaPipe: 100).
    pub score_clip: f32,
    /// Detections overlapping a better one by more than this IoU are merged (0.3).
    pub nms_iou: f32,
    /// Merge overlapping detections into their score-weighted mean (MediaPipe's
    /// `WEIGHTED`); `false` keeps only the best of each cluster.
    pub weighted_nms: bool,
}

impl Default for DetectorOptions {
    fn default() -> Self {
        DetectorOptions {
            min_score: 0.5,
            score_clip: 100.0,
            nms_iou: 0.3,
            weighted_nms: true,
        }
    }
}

/// An axis-aligned box, in photo pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingBox {
    pub min: Vec2,
    pub max: Vec2,
}

impl BoundingBox {
    pub fn width(&self) -> f32 {
        (self.max.x - self.min.x).max(0.0)
    }
    pub fn height(&self) -> f32 {
        (self.max.y - self.min.y).max(0.0)
    }
    pub fn area(&self) -> f32 {
        self.width() * self.height()
    }
    pub fn centre(&self) -> Vec2 {
        (self.min + self.max) * 0.5
    }
    /// Intersection over union with `other` (0 when either is empty).
    pub fn iou(&self, other: &BoundingBox) -> f32 {
        let lo = self.min.max(other.min);
        let hi = self.max.min(other.max);
        let inter = (hi - lo).max(Vec2::ZERO);
        let inter = inter.x * inter.y;
        let union = self.area() + other.area() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }
}

/// One detected face.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// The face box, in photo pixels.
    pub bbox: BoundingBox,
    /// The six keypoints ([`Keypoint`] order), in photo pixels.
    pub keypoints: [Vec2; 6],
    /// Sigmoid of the logit, in [0, 1].
    pub score: f32,
}

impl Detection {
    /// The keypoint `k`.
    pub fn keypoint(&self, k: Keypoint) -> Vec2 {
        self.keypoints[k as usize]
    }

    fn map(&self, f: impl Fn(Vec2) -> Vec2) -> Detection {
        Detection {
            bbox: BoundingBox {
                min: f(self.bbox.min),
                max: f(self.bbox.max),
            },
            keypoints: self.keypoints.map(&f),
            score: self.score,
        }
    }
}

/// The SSD anchor centres of the short-range model, in [0, 1] tensor units, in output
/// order (896).
///
/// MediaPipe's `SsdAnchorsCalculator` with the short-range options: 4 layers, strides
/// 8, 16, 16, 16, one aspect ratio (1.0) plus one interpolated anchor per layer, anchor
/// offset 0.5, fixed anchor size (width = height = 1, so only centres matter). Layers
/// of equal stride share one feature map: stride 8 gives a 16 × 16 map with 2 anchors per
/// cell (512), stride 16 an 8 × 8 map with 3 × 2 = 6 anchors per cell (384). Within a
/// map: rows, then columns, then the cell's anchors.
pub fn ssd_anchors() -> Vec<Vec2> {
    const STRIDES: [usize; 4] = [8, 16, 16, 16];
    const ANCHORS_PER_LAYER: usize = 2; // aspect ratio 1.0 + the interpolated one
    let mut out = Vec::with_capacity(NUM_ANCHORS);
    let mut layer = 0;
    while layer < STRIDES.len() {
        let stride = STRIDES[layer];
        let mut per_cell = 0;
        while layer < STRIDES.len() && STRIDES[layer] == stride {
            per_cell += ANCHORS_PER_LAYER;
            layer += 1;
        }
        let side = DETECTOR_SIZE.div_ceil(stride);
        for y in 0..side {
            for x in 0..side {
                let centre = Vec2::new(
                    (x as f32 + 0.5) / side as f32,
                    (y as f32 + 0.5) / side as f32,
                );
                out.extend(std::iter::repeat_n(centre, per_cell));
            }
        }
    }
    out
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Decodes raw outputs into detections in [0, 1] tensor units, unsorted, before NMS.
///
/// `regressors` is `[896 × 16]`, `logits` `[896]` (step 3 of the module doc).
pub fn decode(
    regressors: &[f32],
    logits: &[f32],
    anchors: &[Vec2],
    options: &DetectorOptions,
) -> Vec<Detection> {
    let scale = DETECTOR_SIZE as f32;
    let mut out = Vec::new();
    for (i, (anchor, &logit)) in anchors.iter().zip(logits).enumerate() {
        let score = sigmoid(logit.clamp(-options.score_clip, options.score_clip));
        if score < options.min_score || !score.is_finite() {
            continue;
        }
        let Some(r) = regressors.get(i * NUM_COORDS..(i + 1) * NUM_COORDS) else {
            break;
        };
        let centre = *anchor + Vec2::new(r[0], r[1]) / scale;
        let half = Vec2::new(r[2], r[3]) / scale * 0.5;
        let mut keypoints = [Vec2::ZERO; 6];
        for (k, kp) in keypoints.iter_mut().enumerate() {
            *kp = *anchor + Vec2::new(r[4 + 2 * k], r[5 + 2 * k]) / scale;
        }
        out.push(Detection {
            bbox: BoundingBox {
                min: centre - half,
                max: centre + half,
            },
            keypoints,
            score,
        });
    }
    out
}

/// Non-max suppression (step 4 of the module doc); output sorted by score, best first.
pub fn non_max_suppression(
    mut detections: Vec<Detection>,
    options: &DetectorOptions,
) -> Vec<Detection> {
    detections.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out = Vec::new();
    while !detections.is_empty() {
        let top = detections.remove(0);
        let (cluster, rest): (Vec<Detection>, Vec<Detection>) = detections
            .into_iter()
            .partition(|d| top.bbox.iou(&d.bbox) > options.nms_iou);
        detections = rest;
        if !options.weighted_nms || cluster.is_empty() {
            out.push(top);
            continue;
        }
        let mut total = top.score;
        let mut min = top.bbox.min * top.score;
        let mut max = top.bbox.max * top.score;
        let mut kps = top.keypoints.map(|k| k * top.score);
        for d in &cluster {
            total += d.score;
            min += d.bbox.min * d.score;
            max += d.bbox.max * d.score;
            for (acc, k) in kps.iter_mut().zip(d.keypoints) {
                *acc += k * d.score;
            }
        }
        out.push(Detection {
            bbox: BoundingBox {
                min: min / total,
                max: max / total,
            },
            keypoints: kps.map(|k| k / total),
            score: top.score,
        });
    }
    out
}

/// How the photo sits in the 128 × 128 tensor: `tensor = photo · scale + offset`, in
/// tensor pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    pub scale: f32,
    pub offset: Vec2,
}

impl Letterbox {
    /// The aspect-keeping fit of a `width × height` photo, centred.
    pub fn fit(width: u32, height: u32) -> Letterbox {
        let n = DETECTOR_SIZE as f32;
        let scale = n / width.max(height).max(1) as f32;
        let offset = (Vec2::splat(n) - Vec2::new(width as f32, height as f32) * scale) * 0.5;
        Letterbox { scale, offset }
    }

    /// Photo pixels of a point in [0, 1] tensor units.
    pub fn to_photo(&self, unit: Vec2) -> Vec2 {
        (unit * DETECTOR_SIZE as f32 - self.offset) / self.scale
    }

    fn footprint(&self) -> Footprint {
        Footprint {
            origin: -self.offset / self.scale,
            axis_u: Vec2::X / self.scale,
            axis_v: Vec2::Y / self.scale,
        }
    }
}

/// The detector's ONNX Runtime session and its anchors.
pub struct FaceDetector {
    session: Session,
    input: String,
    anchors: Vec<Vec2>,
    tensor: Vec<f32>,
}

impl std::fmt::Debug for FaceDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaceDetector")
            .field("input", &self.input)
            .finish_non_exhaustive()
    }
}

impl FaceDetector {
    /// Opens `face_detection_short_range.onnx`.
    pub fn open(path: &Path, options: &SessionOptions) -> Result<FaceDetector, PhotoError> {
        let session = mien_model::open_session(path, options)?;
        let input = crate::onnx::single_input(&session, path, &[1, 128, 128, 3])?;
        Ok(FaceDetector {
            session,
            input,
            anchors: ssd_anchors(),
            tensor: vec![0.0; DETECTOR_SIZE * DETECTOR_SIZE * 3],
        })
    }

    /// All faces in `image`, in photo pixels, largest box first.
    pub fn detect(
        &mut self,
        image: &RgbImage,
        pyramid: &Pyramid<'_>,
        options: &DetectorOptions,
    ) -> Result<Vec<Detection>, PhotoError> {
        let letterbox = Letterbox::fit(image.width(), image.height());
        pyramid.sample_into(
            &mut self.tensor,
            DETECTOR_SIZE,
            &letterbox.footprint(),
            Border::Constant(-1.0),
            (-1.0, 1.0),
        );
        let input = TensorRef::from_array_view(([1usize, 128, 128, 3], &self.tensor[..]))
            .map_err(|e| PhotoError::Runtime(format!("detector input: {e}")))?;
        let outputs = self
            .session
            .run(ort::inputs![self.input.as_str() => input])
            .map_err(|e| PhotoError::Runtime(format!("face detector failed: {e}")))?;
        let mut regressors: Option<Vec<f32>> = None;
        let mut logits: Option<Vec<f32>> = None;
        for (_, value) in outputs.iter() {
            let (_, data) = value
                .try_extract_tensor::<f32>()
                .map_err(|e| PhotoError::Runtime(format!("face detector output: {e}")))?;
            match data.len() {
                n if n == NUM_ANCHORS * NUM_COORDS => regressors = Some(data.to_vec()),
                n if n == NUM_ANCHORS => logits = Some(data.to_vec()),
                _ => {}
            }
        }
        let (Some(regressors), Some(logits)) = (regressors, logits) else {
            return Err(PhotoError::Runtime(
                "the face detector's outputs are not [1, 896, 16] and [1, 896, 1]; \
                 re-run scripts/setup.sh"
                    .to_string(),
            ));
        };
        let raw = decode(&regressors, &logits, &self.anchors, options);
        let mut faces: Vec<Detection> = non_max_suppression(raw, options)
            .into_iter()
            .map(|d| d.map(|p| letterbox.to_photo(p)))
            .collect();
        faces.sort_by(|a, b| b.bbox.area().total_cmp(&a.bbox.area()));
        Ok(faces)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchors_are_896_in_two_maps() {
        let a = ssd_anchors();
        assert_eq!(a.len(), NUM_ANCHORS);
        // First map: 16 × 16 cells, 2 anchors each; cell (0, 0) centre at 0.5 / 16.
        assert_eq!(a[0], Vec2::splat(0.5 / 16.0));
        assert_eq!(a[1], a[0]);
        assert_eq!(a[2], Vec2::new(1.5 / 16.0, 0.5 / 16.0));
        assert_eq!(a[511], Vec2::splat(15.5 / 16.0));
        // Second map: 8 × 8 cells, 6 anchors each.
        assert_eq!(a[512], Vec2::splat(0.5 / 8.0));
        assert_eq!(a[517], a[512]);
        assert_eq!(a[518], Vec2::new(1.5 / 8.0, 0.5 / 8.0));
        assert_eq!(a[895], Vec2::splat(7.5 / 8.0));
    }

    #[test]
    fn decode_places_box_and_keypoints_at_the_anchor() {
        let anchors = ssd_anchors();
        let mut reg = vec![0.0f32; NUM_ANCHORS * NUM_COORDS];
        let mut logits = vec![-50.0f32; NUM_ANCHORS];
        let i = 600;
        logits[i] = 3.0;
        reg[i * 16..i * 16 + 4].copy_from_slice(&[12.8, -6.4, 64.0, 32.0]);
        reg[i * 16 + 4] = 1.28;
        let d = decode(&reg, &logits, &anchors, &DetectorOptions::default());
        assert_eq!(d.len(), 1);
        let c = anchors[i] + Vec2::new(0.1, -0.05);
        assert!((d[0].bbox.centre() - c).length() < 1e-6);
        assert!((d[0].bbox.width() - 0.5).abs() < 1e-6);
        assert!((d[0].bbox.height() - 0.25).abs() < 1e-6);
        assert!((d[0].keypoints[0] - (anchors[i] + Vec2::new(0.01, 0.0))).length() < 1e-6);
        assert!((d[0].score - sigmoid(3.0)).abs() < 1e-6);
    }

    #[test]
    fn weighted_nms_merges_overlaps_and_keeps_apart_faces() {
        let det = |x: f32, s: f32| Detection {
            bbox: BoundingBox {
                min: Vec2::new(x, 0.0),
                max: Vec2::new(x + 1.0, 1.0),
            },
            keypoints: [Vec2::new(x, 0.0); 6],
            score: s,
        };
        let out = non_max_suppression(
            vec![det(0.0, 0.9), det(0.1, 0.6), det(5.0, 0.7)],
            &DetectorOptions::default(),
        );
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].score, 0.9);
        let merged = (0.0 * 0.9 + 0.1 * 0.6) / 1.5;
        assert!((out[0].bbox.min.x - merged).abs() < 1e-6);
        assert_eq!(out[1].bbox.min.x, 5.0);
    }

    #[test]
    fn letterbox_round_trip() {
        let lb = Letterbox::fit(400, 200);
        assert_eq!(lb.scale, 128.0 / 400.0);
        assert_eq!(lb.offset, Vec2::new(0.0, 32.0));
        // The photo's bottom-right corner lands at tensor (128, 96).
        let p = lb.to_photo(Vec2::new(1.0, 0.75));
        assert!((p - Vec2::new(400.0, 200.0)).length() < 1e-3);
        let fp = lb.footprint();
        assert!((fp.to_photo(128.0, 96.0) - Vec2::new(400.0, 200.0)).length() < 1e-3);
    }
}
