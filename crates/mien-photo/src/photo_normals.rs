//! The entry point from a photo file to its normal map: decode → find the face → the
//! face-normal network, with progress, cancellation and per-stage timings.
//!
//! Objective: for the CLI (`mien normals`) and the editor (later, on a worker thread),
//! one call that gives the normal map of the photo's face ([`PhotoNormals`]: unit
//! normals in the camera frame, x right, y up, z toward the viewer, the photo's size,
//! EXIF orientation applied) or a typed [`PhotoError`] naming the file.
//!
//! Stages: [`load_image`] (robust decoding, [`crate::image_input`]); [`FaceFinder::find`]
//! (detector and 468 landmarks; the largest confirmed face when there are several, with
//! a message saying so; the whole photo when the detector finds none, as for a tight
//! crop); [`NormalNet::run`] (the crop rule, the network, the paste-back,
//! [`crate::normal_net`]). `cancel` is checked between stages; a set flag gives
//! [`PhotoError::Cancelled`]. `progress(fraction, stage)` is called at each stage's start
//! and at the end with 1.0. [`NormalEstimator`] holds the three ONNX Runtime sessions
//! and is `Send`, so it can be opened once and moved to a worker thread.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::PhotoError;
use crate::face_finder::{FaceFinder, FoundFace, Options};
use crate::image_input::{PhotoImage, load_image};
use crate::normal_net::{NormalNet, PhotoNormals, find_normal_net};

/// Everything [`estimate_normals`] can be told.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NormalsOptions {
    /// Decoding limits, detector, landmarks, ONNX Runtime sessions, MediaPipe models.
    pub face: Options,
    /// The face-normal bundle folder; `None` searches ([`find_normal_net`]).
    pub network: Option<PathBuf>,
}

/// Milliseconds per stage.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NormalsTimings {
    /// Reading and decoding the file.
    pub decode_ms: f64,
    /// Face detection.
    pub detect_ms: f64,
    /// Landmark model runs.
    pub landmarks_ms: f64,
    /// Crop into the network's input.
    pub crop_ms: f64,
    /// The network run.
    pub network_ms: f64,
    /// Mapping the output back onto the photo.
    pub paste_ms: f64,
}

impl NormalsTimings {
    /// Sum of the stages.
    pub fn total_ms(&self) -> f64 {
        self.decode_ms
            + self.detect_ms
            + self.landmarks_ms
            + self.crop_ms
            + self.network_ms
            + self.paste_ms
    }
}

/// The normal map of a photo and how it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct PhotoNormalsResult {
    pub normals: PhotoNormals,
    /// The face the landmarks were found on (how many faces, which was used).
    pub face: FoundFace,
    /// A note for the user (several faces; the whole-photo fallback), if any.
    pub message: Option<String>,
    pub timings: NormalsTimings,
}

/// The face finder and the normal network, opened once for many photos.
#[derive(Debug)]
pub struct NormalEstimator {
    finder: FaceFinder,
    net: NormalNet,
}

impl NormalEstimator {
    /// Opens the MediaPipe models and the face-normal network (found as `options` says).
    pub fn open(options: &NormalsOptions) -> Result<NormalEstimator, PhotoError> {
        let dir = match &options.network {
            Some(d) => d.clone(),
            None => find_normal_net()?,
        };
        let net = NormalNet::open(&dir, &options.face.session)?;
        let finder = FaceFinder::open(&options.face)?;
        Ok(NormalEstimator { finder, net })
    }

    /// The network (its manifest).
    pub fn network(&self) -> &NormalNet {
        &self.net
    }

    /// The normal map of the photo at `path` (see the module documentation).
    pub fn estimate(
        &mut self,
        path: &Path,
        options: &NormalsOptions,
        progress: &mut dyn FnMut(f32, &str),
        cancel: &AtomicBool,
    ) -> Result<PhotoNormalsResult, PhotoError> {
        check(cancel)?;
        progress(0.0, "decode");
        let t0 = Instant::now();
        let photo = load_image(path, &options.face.input)?;
        let decode_ms = t0.elapsed().as_secs_f64() * 1000.0;
        let mut result = self.estimate_image(&photo, options, progress, cancel)?;
        result.timings.decode_ms = decode_ms;
        Ok(result)
    }

    /// The normal map of a decoded photo (`decode_ms` is 0).
    pub fn estimate_image(
        &mut self,
        photo: &PhotoImage,
        options: &NormalsOptions,
        progress: &mut dyn FnMut(f32, &str),
        cancel: &AtomicBool,
    ) -> Result<PhotoNormalsResult, PhotoError> {
        check(cancel)?;
        progress(0.15, "find face");
        let face = self.finder.find(photo, &options.face)?;
        check(cancel)?;
        progress(0.6, "normals");
        let normals = self.net.run(&photo.rgb, &face.landmarks.points)?;
        progress(1.0, "done");
        let timings = NormalsTimings {
            decode_ms: 0.0,
            detect_ms: face.timings.detect_ms,
            landmarks_ms: face.timings.landmarks_ms,
            crop_ms: normals.timings.crop_ms,
            network_ms: normals.timings.network_ms,
            paste_ms: normals.timings.paste_ms,
        };
        Ok(PhotoNormalsResult {
            message: face.message.clone(),
            normals,
            face,
            timings,
        })
    }
}

/// [`PhotoError::Cancelled`] once `cancel` is set.
pub(crate) fn check(cancel: &AtomicBool) -> Result<(), PhotoError> {
    if cancel.load(Ordering::Relaxed) {
        Err(PhotoError::Cancelled)
    } else {
        Ok(())
    }
}

/// Reads the photo at `path` and estimates its face's normal map: [`NormalEstimator::open`]
/// then [`NormalEstimator::estimate`]. To process many photos, open a
/// [`NormalEstimator`] once instead.
pub fn estimate_normals(
    path: &Path,
    options: &NormalsOptions,
    progress: &mut dyn FnMut(f32, &str),
    cancel: &AtomicBool,
) -> Result<PhotoNormalsResult, PhotoError> {
    if cancel.load(Ordering::Relaxed) {
        return Err(PhotoError::Cancelled);
    }
    let mut estimator = NormalEstimator::open(options)?;
    estimator.estimate(path, options, progress, cancel)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimator_and_its_result_can_go_to_a_worker_thread() {
        fn send<T: Send>() {}
        send::<NormalEstimator>();
        send::<PhotoNormalsResult>();
        send::<NormalsOptions>();
    }

    #[test]
    fn a_set_cancel_flag_stops_before_anything_is_opened() {
        let cancel = AtomicBool::new(true);
        let e = estimate_normals(
            Path::new("/nonexistent.png"),
            &NormalsOptions::default(),
            &mut |_, _| {},
            &cancel,
        )
        .unwrap_err();
        assert!(matches!(e, PhotoError::Cancelled));
    }
}
