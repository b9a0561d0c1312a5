//! The 468 MediaPipe face-mesh landmarks of one face (`face_landmark.onnx`, converted
//! from MediaPipe 0.10.14's `face_landmark.tflite`).
//!
//! Objective: from a face region of the photo, the 468 landmark points in photo pixels
//! and the model's face-presence score.
//!
//! **Region of interest** ([`Roi`]): a square of side `size` photo pixels centred at
//! `centre`, turned by `rotation` radians. From a detection (MediaPipe's
//! `face_detection_front_detection_to_roi.pbtxt`): centre = the box centre; rotation =
//! `atan2(dy, dx)` of the vector from the image-left eye keypoint to the image-right one
//! (photo pixels, y down: positive rotation turns the square's x axis from the photo's
//! +x towards +y, clockwise on screen), so the eyes come out level; side = the box's
//! longer side × `roi_scale` (1.5). Without a detection, [`Roi::whole_image`]: the whole
//! photo is taken as the face box (centre of the photo, no rotation, side = its longer
//! side × `roi_scale`), which is right for a tight face crop such as the Yale B crops:
//! the face then sits in the model's input as a detected face does. (A square of just
//! the photo's side puts the face too large in the input; on a Yale B crop the mouth
//! corners then land about 17 px too high, even after refinement.)
//!
//! **Crop**: the ROI is resampled into `[1, 192, 192, 3]`, RGB, HWC, values in **[0, 1]**
//! (MediaPipe's `face_landmark_cpu.pbtxt`: `output_tensor_float_range {0, 1}`),
//! bilinear on the matching pyramid level, border replicated. Tensor pixel (u, v)
//! samples the photo at `centre + R(rotation) · ((u + 0.5)/192 − 0.5, (v + 0.5)/192 − 0.5)
//! · size`.
//!
//! **Outputs**: `[1, 1, 1, 1404]` = 468 × (x, y, z) in crop pixels (x, y in [0, 192]),
//! and `[1, 1, 1, 1]` the face-presence logit; score = sigmoid(logit), a face when ≥ 0.5
//! (MediaPipe's threshold). Points map back with the same formula as the crop
//! (`(x/192 − 0.5, y/192 − 0.5)`), and `z` is scaled like x: `z · size / 192` photo
//! pixels. `z` is depth relative to the face's centre, **negative towards the camera**
//! (MediaPipe's convention; the nose tip has the most negative z), unlike mien's
//! mesh frame where +z comes out of the face.
//!
//! **Refinement** (`refine`, on by default): the model is run a second time on the ROI
//! its own landmarks give ([`Roi::from_landmarks`]: rotation from point 33 to point 263,
//! the outer eye corners; the bounding square of all points in that rotated frame ×
//! `roi_scale`) — what MediaPipe does from one video frame to the next. It makes the
//! result nearly independent of how the first ROI was found (detector or whole image).
//! The second result is kept when its score passes the threshold.

use std::path::Path;

use glam::{Vec2, Vec3};
use mien_model::SessionOptions;
use ort::session::Session;
use ort::value::TensorRef;

use crate::PhotoError;
use crate::detect::{Detection, Keypoint};
use crate::resample::{Border, Footprint, Pyramid};

/// Side of the landmark model's square input, in pixels.
pub const LANDMARK_SIZE: usize = 192;
/// Number of landmarks.
pub const NUM_LANDMARKS: usize = 468;

/// Indices of a few landmarks of the MediaPipe face mesh (canonical face model topology).
/// "Image-left" is where the point appears in an upright frontal photo (the subject's
/// right side).
pub mod index {
    /// Outer corner of the eye on the image's left.
    pub const EYE_OUTER_IMAGE_LEFT: usize = 33;
    /// Outer corner of the eye on the image's right.
    pub const EYE_OUTER_IMAGE_RIGHT: usize = 263;
    /// Nose tip.
    pub const NOSE_TIP: usize = 1;
    /// Mouth corner on the image's left.
    pub const MOUTH_CORNER_IMAGE_LEFT: usize = 61;
    /// Mouth corner on the image's right.
    pub const MOUTH_CORNER_IMAGE_RIGHT: usize = 291;
    /// Chin (lowest point of the face oval).
    pub const CHIN: usize = 152;
    /// Top of the forehead (highest point of the face oval).
    pub const FOREHEAD: usize = 10;
}

/// Options of the landmark stage.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkOptions {
    /// ROI side over the detection box's (or the landmarks') longer side (MediaPipe 1.5).
    pub roi_scale: f32,
    /// A face-presence score under this is no face (MediaPipe 0.5).
    pub min_face_score: f32,
    /// Run the model again on the ROI of its own landmarks (see the module doc).
    pub refine: bool,
}

impl Default for LandmarkOptions {
    fn default() -> Self {
        LandmarkOptions {
            roi_scale: 1.5,
            min_face_score: 0.5,
            refine: true,
        }
    }
}

/// A rotated square region of the photo (see the module doc), in photo pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roi {
    pub centre: Vec2,
    pub size: f32,
    /// Radians; positive turns the square's x axis from +x towards +y (y down).
    pub rotation: f32,
}

impl Roi {
    /// MediaPipe's ROI of a detection: eye-level rotation, longer side × `scale`.
    pub fn from_detection(d: &Detection, scale: f32) -> Roi {
        let eyes = d.keypoint(Keypoint::EyeImageRight) - d.keypoint(Keypoint::EyeImageLeft);
        Roi {
            centre: d.bbox.centre(),
            size: d.bbox.width().max(d.bbox.height()) * scale,
            rotation: normalize_angle(eyes.y.atan2(eyes.x)),
        }
    }

    /// The whole photo taken as the face box (a tight face crop): centred, no rotation,
    /// side = the photo's longer side × `scale`, as for a detection box.
    pub fn whole_image(width: u32, height: u32, scale: f32) -> Roi {
        Roi {
            centre: Vec2::new(width as f32, height as f32) * 0.5,
            size: width.max(height) as f32 * scale,
            rotation: 0.0,
        }
    }

    /// The ROI of a set of landmarks: rotation from the outer eye corners, the bounding
    /// square of all points in the rotated frame, side × `scale`.
    pub fn from_landmarks(points: &[Vec3], scale: f32) -> Roi {
        let p = |i: usize| points.get(i).map(|v| v.truncate()).unwrap_or(Vec2::ZERO);
        let eyes = p(index::EYE_OUTER_IMAGE_RIGHT) - p(index::EYE_OUTER_IMAGE_LEFT);
        let rotation = normalize_angle(eyes.y.atan2(eyes.x));
        let (c, s) = (rotation.cos(), rotation.sin());
        // Into the rotated frame: R(-θ) · p.
        let to_local = |q: Vec2| Vec2::new(c * q.x + s * q.y, -s * q.x + c * q.y);
        let mut lo = Vec2::splat(f32::INFINITY);
        let mut hi = Vec2::splat(f32::NEG_INFINITY);
        for q in points {
            let l = to_local(q.truncate());
            lo = lo.min(l);
            hi = hi.max(l);
        }
        let mid = (lo + hi) * 0.5;
        let side = (hi - lo).max_element();
        Roi {
            centre: Vec2::new(c * mid.x - s * mid.y, s * mid.x + c * mid.y),
            size: side * scale,
            rotation,
        }
    }

    /// Photo pixels of a point given in [0, 1] ROI units (0.5, 0.5 = the centre).
    pub fn to_photo(&self, unit: Vec2) -> Vec2 {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let q = (unit - Vec2::splat(0.5)) * self.size;
        self.centre + Vec2::new(c * q.x - s * q.y, s * q.x + c * q.y)
    }

    /// The affine map from an `n × n` crop's pixel coordinates to photo pixels.
    pub fn footprint(&self, n: usize) -> Footprint {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let step = self.size / n as f32;
        Footprint {
            origin: self.to_photo(Vec2::ZERO),
            axis_u: Vec2::new(c, s) * step,
            axis_v: Vec2::new(-s, c) * step,
        }
    }
}

fn normalize_angle(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    a - tau * ((a + std::f32::consts::PI) / tau).floor()
}

/// The landmarks of one face.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceLandmarks {
    /// 468 points: x, y in photo pixels (see the module doc); z in the same pixel scale,
    /// negative towards the camera.
    pub points: Vec<Vec3>,
    /// Face-presence score, sigmoid of the model's logit.
    pub score: f32,
    /// The ROI the points were computed in.
    pub roi: Roi,
}

impl FaceLandmarks {
    /// Point `i` in photo pixels (x, y).
    pub fn xy(&self, i: usize) -> Option<Vec2> {
        self.points.get(i).map(|p| p.truncate())
    }
}

/// The landmark model's ONNX Runtime session.
pub struct LandmarkModel {
    session: Session,
    input: String,
    tensor: Vec<f32>,
}

impl std::fmt::Debug for LandmarkModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LandmarkModel")
            .field("input", &self.input)
            .finish_non_exhaustive()
    }
}

impl LandmarkModel {
    /// Opens `face_landmark.onnx`.
    pub fn open(path: &Path, options: &SessionOptions) -> Result<LandmarkModel, PhotoError> {
        let session = mien_model::open_session(path, options)?;
        let input = crate::onnx::single_input(&session, path, &[1, 192, 192, 3])?;
        Ok(LandmarkModel {
            session,
            input,
            tensor: vec![0.0; LANDMARK_SIZE * LANDMARK_SIZE * 3],
        })
    }

    /// Runs the model once on `roi` (no threshold, no refinement).
    pub fn run(&mut self, pyramid: &Pyramid<'_>, roi: &Roi) -> Result<FaceLandmarks, PhotoError> {
        pyramid.sample_into(
            &mut self.tensor,
            LANDMARK_SIZE,
            &roi.footprint(LANDMARK_SIZE),
            Border::Replicate,
            (0.0, 1.0),
        );
        let input = TensorRef::from_array_view(([1usize, 192, 192, 3], &self.tensor[..]))
            .map_err(|e| PhotoError::Runtime(format!("landmark model input: {e}")))?;
        let outputs = self
            .session
            .run(ort::inputs![self.input.as_str() => input])
            .map_err(|e| PhotoError::Runtime(format!("face landmark model failed: {e}")))?;
        let mut coords: Option<Vec<f32>> = None;
        let mut logit: Option<f32> = None;
        for (_, value) in outputs.iter() {
            let (_, data) = value
                .try_extract_tensor::<f32>()
                .map_err(|e| PhotoError::Runtime(format!("face landmark output: {e}")))?;
            match data {
                [l] => logit = Some(*l),
                d if d.len() == NUM_LANDMARKS * 3 => coords = Some(d.to_vec()),
                _ => {}
            }
        }
        let (Some(coords), Some(logit)) = (coords, logit) else {
            return Err(PhotoError::Runtime(
                "the face landmark model's outputs are not [1, 1, 1, 1404] and [1, 1, 1, 1]; \
                 re-run scripts/setup.sh"
                    .to_string(),
            ));
        };
        let n = LANDMARK_SIZE as f32;
        let points = coords
            .chunks_exact(3)
            .map(|c| {
                let xy = roi.to_photo(Vec2::new(c[0], c[1]) / n);
                Vec3::new(xy.x, xy.y, c[2] / n * roi.size)
            })
            .collect();
        Ok(FaceLandmarks {
            points,
            score: 1.0 / (1.0 + (-logit.clamp(-100.0, 100.0)).exp()),
            roi: *roi,
        })
    }

    /// Runs on `roi`, then (with `refine`) once more on the ROI of the first landmarks;
    /// returns the result to use (its score may still be under the threshold).
    pub fn run_refined(
        &mut self,
        pyramid: &Pyramid<'_>,
        roi: &Roi,
        options: &LandmarkOptions,
    ) -> Result<FaceLandmarks, PhotoError> {
        let first = self.run(pyramid, roi)?;
        if !options.refine || first.score < options.min_face_score {
            return Ok(first);
        }
        let second = self.run(
            pyramid,
            &Roi::from_landmarks(&first.points, options.roi_scale),
        )?;
        Ok(if second.score >= options.min_face_score {
            second
        } else {
            first
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::BoundingBox;

    #[test]
    fn roi_of_a_level_detection() {
        let mut kp = [Vec2::ZERO; 6];
        kp[0] = Vec2::new(40.0, 50.0);
        kp[1] = Vec2::new(60.0, 50.0);
        let d = Detection {
            bbox: BoundingBox {
                min: Vec2::new(20.0, 30.0),
                max: Vec2::new(80.0, 110.0),
            },
            keypoints: kp,
            score: 0.9,
        };
        let roi = Roi::from_detection(&d, 1.5);
        assert_eq!(roi.centre, Vec2::new(50.0, 70.0));
        assert_eq!(roi.size, 120.0);
        assert_eq!(roi.rotation, 0.0);
        assert_eq!(roi.to_photo(Vec2::ZERO), Vec2::new(-10.0, 10.0));
    }

    #[test]
    fn rotated_roi_maps_crop_axes_along_the_eyes() {
        // Image-right eye lower than the image-left one: the head is turned clockwise.
        let roi = Roi {
            centre: Vec2::new(100.0, 100.0),
            size: 100.0,
            rotation: std::f32::consts::FRAC_PI_2,
        };
        // The crop's +x (towards the image-right eye) points down the photo.
        let p = roi.to_photo(Vec2::new(1.0, 0.5));
        assert!((p - Vec2::new(100.0, 150.0)).length() < 1e-4, "{p}");
        let fp = roi.footprint(192);
        let q = fp.to_photo(192.0, 96.0);
        assert!((q - p).length() < 1e-3, "{q} {p}");
    }

    #[test]
    fn roi_from_landmarks_recovers_rotation_and_box() {
        let rot = 0.3f32;
        let (c, s) = (rot.cos(), rot.sin());
        let centre = Vec2::new(200.0, 150.0);
        let mut pts = vec![Vec3::ZERO; NUM_LANDMARKS];
        let local = |x: f32, y: f32| {
            let v = centre + Vec2::new(c * x - s * y, s * x + c * y);
            Vec3::new(v.x, v.y, 0.0)
        };
        for (i, p) in pts.iter_mut().enumerate() {
            let t = i as f32 / NUM_LANDMARKS as f32 * std::f32::consts::TAU;
            *p = local(40.0 * t.cos(), 50.0 * t.sin());
        }
        pts[index::EYE_OUTER_IMAGE_LEFT] = local(-30.0, -10.0);
        pts[index::EYE_OUTER_IMAGE_RIGHT] = local(30.0, -10.0);
        let roi = Roi::from_landmarks(&pts, 1.5);
        assert!((roi.rotation - rot).abs() < 1e-5);
        assert!((roi.centre - centre).length() < 0.1, "{}", roi.centre);
        assert!((roi.size - 150.0).abs() < 0.1, "{}", roi.size);
    }

    #[test]
    fn angles_normalize_into_minus_pi_pi() {
        assert!((normalize_angle(3.0 * std::f32::consts::PI) + std::f32::consts::PI).abs() < 1e-5);
        assert!((normalize_angle(0.25) - 0.25).abs() < 1e-6);
    }
}
