//! A photo running on its own thread: the editor's Photo tool (issue 26). It runs
//! [`mien_photo::PhotoFaceEstimator::run`] (find the face, estimate its normals, fit the
//! face model to the landmarks, bake the normals into the template's UV) with progress and
//! cancel, encodes the baked map's 16-bit PNG (and its base64) on that thread (so sessions
//! never encode it on the UI thread) and hands back a [`PhotoDone`]: the [`PhotoFace`] to show and the
//! [`PhotoFit`] that [`crate::commands::Editor::use_photo_fit`] puts into a face slot. The
//! opened estimator (ONNX Runtime sessions, the face model) is kept between runs, so the
//! next photo does not reopen the models.
//!
//! Must not depend on egui or the GPU; the UI shows the progress and the result.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow};
use mien_photo::{PhotoError, PhotoFace, PhotoFaceEstimator, PhotoFaceOptions};

use crate::normal_map_layer::NormalMapLayer;

/// Extensions of the image files the Photo tool accepts (lower case): the formats
/// mien-photo decodes.
pub const PHOTO_EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

/// Whether `path` names an image the Photo tool accepts (by its extension).
pub fn is_photo_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| PHOTO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// What to run.
#[derive(Debug, Clone)]
pub struct PhotoRequest {
    pub photo: PathBuf,
    /// The open model's bundle: a multilinear bundle (`ict-mae`).
    pub bundle_dir: PathBuf,
    pub options: PhotoFaceOptions,
}

/// An opened estimator and the bundle it was made from.
pub struct CachedEstimator {
    pub bundle_dir: PathBuf,
    pub estimator: PhotoFaceEstimator,
}

impl std::fmt::Debug for CachedEstimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CachedEstimator")
            .field("bundle_dir", &self.bundle_dir)
            .finish_non_exhaustive()
    }
}

/// What the job reports as it goes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhotoProgress {
    /// 0..=1.
    pub fraction: f32,
    /// The stage running ("landmarks", "fit", "bake", …).
    pub stage: String,
}

/// The part of a photo's result that goes into a face slot.
#[derive(Debug, Clone, PartialEq)]
pub struct PhotoFit {
    /// The photo's file name ("portrait.jpg").
    pub name: String,
    /// Id of the model the codes belong to.
    pub model_id: String,
    /// Identity and expression codes (the model's two factors, in order).
    pub identity: Vec<f32>,
    pub expression: Vec<f32>,
    /// The baked normal map, its 16-bit PNG already encoded.
    pub layer: Arc<NormalMapLayer>,
    /// Landmark fit error, image px.
    pub rms_px: f32,
}

impl PhotoFit {
    /// The fit of a photo's result.
    pub fn of(name: &str, face: &PhotoFace) -> PhotoFit {
        PhotoFit {
            name: name.to_owned(),
            model_id: face.model_id.clone(),
            identity: face.fit.identity.clone(),
            expression: face.fit.expression.clone(),
            layer: Arc::new(NormalMapLayer::new(
                name.to_owned(),
                Arc::new(face.uv_map.clone()),
            )),
            rms_px: face.fit.rms_px as f32,
        }
    }
}

/// A finished photo.
#[derive(Debug)]
pub struct PhotoDone {
    pub path: PathBuf,
    /// Everything the estimator found (photo, landmarks, camera-frame normals, fit, map).
    pub face: Box<PhotoFace>,
    pub fit: PhotoFit,
    pub elapsed: Duration,
}

type JobResult = (anyhow::Result<PhotoDone>, Option<CachedEstimator>);

/// A photo in flight.
pub struct PhotoJob {
    pub label: String,
    pub started: Instant,
    cancel: Arc<AtomicBool>,
    progress: Arc<Mutex<PhotoProgress>>,
    rx: Receiver<JobResult>,
}

impl std::fmt::Debug for PhotoJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhotoJob")
            .field("label", &self.label)
            .finish_non_exhaustive()
    }
}

impl PhotoJob {
    /// Starts `request` on its own thread, reusing `cached` when it was opened from the
    /// same bundle; `repaint` is called on every progress report and at the end.
    pub fn spawn(
        request: PhotoRequest,
        cached: Option<CachedEstimator>,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> anyhow::Result<Self> {
        let label = crate::loader::display_name(&request.photo);
        let cancel = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(Mutex::new(PhotoProgress::default()));
        let (tx, rx) = channel();
        let (job_cancel, job_progress) = (Arc::clone(&cancel), Arc::clone(&progress));
        std::thread::Builder::new()
            .name("mien-photo".to_owned())
            .spawn(move || {
                let mut estimator = cached.filter(|c| c.bundle_dir == request.bundle_dir);
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run_photo(
                        &request,
                        &mut estimator,
                        &job_cancel,
                        &job_progress,
                        &repaint,
                    )
                }))
                .unwrap_or_else(|_| {
                    // The estimator may be in any state after a panic: open it again.
                    estimator = None;
                    Err(anyhow!("internal error while reading the photo"))
                });
                let _ = tx.send((result, estimator));
                repaint();
            })
            .context("could not start the photo thread")?;
        Ok(Self {
            label,
            started: Instant::now(),
            cancel,
            progress,
            rx,
        })
    }

    /// Asks the job to stop at its next check (between stages).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelling(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// The progress so far.
    pub fn progress(&self) -> PhotoProgress {
        self.progress.lock().map(|p| p.clone()).unwrap_or_default()
    }

    /// The result once the job has finished, with the estimator to keep for the next photo.
    pub fn poll(&self) -> Option<JobResult> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                Some((Err(anyhow!("the photo thread stopped")), None))
            }
        }
    }

    /// Blocks until the job ends (tests, headless use).
    pub fn wait(&self, timeout: Duration) -> anyhow::Result<JobResult> {
        self.rx
            .recv_timeout(timeout)
            .map_err(|_| anyhow!("the photo did not finish in {timeout:?}"))
    }
}

/// Runs `request` on the calling thread, opening the estimator into `cached` when there
/// is none.
pub fn run_photo(
    request: &PhotoRequest,
    cached: &mut Option<CachedEstimator>,
    cancel: &AtomicBool,
    progress: &Mutex<PhotoProgress>,
    repaint: &(dyn Fn() + Sync),
) -> anyhow::Result<PhotoDone> {
    let started = Instant::now();
    let name = crate::loader::display_name(&request.photo);
    let mut report = |fraction: f32, stage: &str| {
        if let Ok(mut p) = progress.lock() {
            p.fraction = fraction.clamp(0.0, 1.0);
            stage.clone_into(&mut p.stage);
        }
        repaint();
    };
    if cached.is_none() {
        report(0.0, "opening the models");
        *cached = Some(CachedEstimator {
            bundle_dir: request.bundle_dir.clone(),
            estimator: open_estimator(&request.bundle_dir, &request.options)?,
        });
    }
    let Some(c) = cached.as_mut() else {
        return Err(anyhow!("the photo models are not open"));
    };
    let face = c
        .estimator
        .run(&request.photo, &request.options, &mut report, cancel)
        .map_err(|e| match e {
            PhotoError::Cancelled => anyhow!("reading {name} was cancelled"),
            other => anyhow::Error::new(other).context(format!("could not fit a face to {name}")),
        })?;
    report(1.0, "encoding the normal map");
    let fit = PhotoFit::of(&name, &face);
    fit.layer
        .png16_base64()
        .with_context(|| format!("could not encode the normal map of {name}"))?;
    Ok(PhotoDone {
        path: request.photo.clone(),
        face: Box::new(face),
        fit,
        elapsed: started.elapsed(),
    })
}

/// Opens `dir` (native multilinear tensors, no ONNX graphs of the face model) and the
/// photo models.
pub fn open_estimator(
    dir: &Path,
    options: &PhotoFaceOptions,
) -> anyhow::Result<PhotoFaceEstimator> {
    mien_model::init_onnx_runtime()
        .context("photos need ONNX Runtime (MediaPipe, the normal network)")?;
    let bundle = mien_model::Bundle::open_with(
        dir,
        &mien_model::BundleOptions {
            onnx_runtime: false,
            load_encoder: false,
            ..mien_model::BundleOptions::default()
        },
    )
    .with_context(|| format!("could not open the model bundle {}", dir.display()))?;
    PhotoFaceEstimator::open(options, &bundle)
        .with_context(|| format!("the model bundle {} cannot fit photos", dir.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn photo_paths_by_extension() {
        for ok in ["a.png", "b.JPG", "c.jpeg"] {
            assert!(is_photo_path(Path::new(ok)), "{ok}");
        }
        // Formats mien-photo does not decode are not offered.
        for no in [
            "a.ply",
            "b.obj",
            "c",
            "d.mien.json",
            "png",
            "e.bmp",
            "f.webp",
            "g.TIFF",
        ] {
            assert!(!is_photo_path(Path::new(no)), "{no}");
        }
    }
}
