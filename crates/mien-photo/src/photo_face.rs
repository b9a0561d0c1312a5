//! The entry point from a photo to a fitted, normal-mapped face: decode → find the face →
//! normals ([`crate::photo_normals`]) → fit the face model to the landmarks
//! ([`crate::landmark_fit`]) → bake the normals into the template's UV relative to the
//! fitted face ([`crate::bake_tangent_space`]), with progress, cancellation and per-stage
//! timings. The CLI (`mien normals --uv`) and the editor's photo job both call it.
//!
//! [`PhotoFaceEstimator`] holds the three ONNX Runtime sessions, the face model's tensors
//! and the template's UVs; it is `Send`, so it can be opened once and moved to a worker.
//! The face model must be a multilinear bundle (native tensors and two factors, identity
//! and expression, like `ict-mae`); the landmark table of the face-normal bundle must
//! name vertices of its template.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use glam::{Vec2, Vec3};
use mien_register::face_model::FaceModel;

use crate::PhotoError;
use crate::bake_tangent_space::{BakeMesh, BakeOptions, UvNormalMap, bake_tangent_space};
use crate::coarse_normals::{CameraNormals, render_camera_normals};
use crate::image_input::{PhotoImage, load_image};
use crate::landmark_fit::{
    LandmarkFit, LandmarkFitOptions, LandmarkMapping, MAPPING_FILE, fit_landmarks,
};
use crate::photo_normals::{
    NormalEstimator, NormalsOptions, NormalsTimings, PhotoNormalsResult, check,
};

/// Everything [`PhotoFaceEstimator::run`] can be told.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PhotoFaceOptions {
    pub normals: NormalsOptions,
    pub fit: LandmarkFitOptions,
    pub bake: BakeOptions,
}

/// Milliseconds per stage.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhotoFaceTimings {
    /// Decode, detection, landmarks, network.
    pub normals: NormalsTimings,
    /// The landmark fit.
    pub fit_ms: f64,
    /// The bake into UV.
    pub bake_ms: f64,
}

impl PhotoFaceTimings {
    pub fn total_ms(&self) -> f64 {
        self.normals.total_ms() + self.fit_ms + self.bake_ms
    }
}

/// A photo's face: its normal map, the fitted coarse face and the baked UV map.
#[derive(Debug, Clone)]
pub struct PhotoFace {
    /// The decoded, upright photo.
    pub photo: PhotoImage,
    /// Camera-frame normals and the face found (landmarks: `normals.face.landmarks`).
    pub normals: PhotoNormalsResult,
    pub fit: LandmarkFit,
    /// Tangent-space normal map in the template's UV.
    pub uv_map: UvNormalMap,
    /// Id of the face model the codes belong to.
    pub model_id: String,
    /// A note for the user (several faces; the whole-photo fallback), if any.
    pub message: Option<String>,
    pub timings: PhotoFaceTimings,
}

/// The models a photo needs, opened once for many photos.
#[derive(Debug)]
pub struct PhotoFaceEstimator {
    normals: NormalEstimator,
    model: FaceModel,
    mapping: LandmarkMapping,
    uvs: Vec<Vec2>,
    /// The triangles of the fit region (the narrow face).
    face_triangles: Vec<[u32; 3]>,
}

impl PhotoFaceEstimator {
    /// Opens the MediaPipe models, the face-normal network, its landmark table and the
    /// face model of `bundle`.
    pub fn open(
        options: &PhotoFaceOptions,
        bundle: &mien_model::Bundle,
    ) -> Result<PhotoFaceEstimator, PhotoError> {
        let template = bundle.template();
        let uvs = template.uvs.clone().ok_or_else(|| {
            PhotoError::Fit(format!(
                "the face model {:?} has no UVs on its template, so nothing can be baked",
                bundle.manifest().id
            ))
        })?;
        let model = FaceModel::new(bundle).map_err(|e| {
            PhotoError::Fit(format!(
                "a photo is fitted with a multilinear face model (like ict-mae): {e}"
            ))
        })?;
        let normals = NormalEstimator::open(&options.normals)?;
        let mapping = LandmarkMapping::read(&normals.network().manifest().dir.join(MAPPING_FILE))?;
        mapping.check_fits(model.vertex_count)?;
        let region = model.region_count as u32;
        let face_triangles = model
            .triangles
            .iter()
            .filter(|t| t.iter().all(|&v| v < region))
            .copied()
            .collect();
        Ok(PhotoFaceEstimator {
            normals,
            model,
            mapping,
            uvs,
            face_triangles,
        })
    }

    /// The face model's id.
    pub fn model_id(&self) -> &str {
        &self.model.bundle_id
    }

    /// Runs every stage on the photo at `path` (see the module documentation).
    pub fn run(
        &mut self,
        path: &Path,
        options: &PhotoFaceOptions,
        progress: &mut dyn FnMut(f32, &str),
        cancel: &AtomicBool,
    ) -> Result<PhotoFace, PhotoError> {
        check(cancel)?;
        progress(0.0, "decode");
        let t0 = Instant::now();
        let photo = load_image(path, &options.normals.face.input)?;
        let decode_ms = t0.elapsed().as_secs_f64() * 1000.0;
        let mut face = self.run_image(photo, options, progress, cancel)?;
        face.timings.normals.decode_ms = decode_ms;
        Ok(face)
    }

    /// [`PhotoFaceEstimator::run`] on a decoded photo (`decode_ms` is 0).
    pub fn run_image(
        &mut self,
        photo: PhotoImage,
        options: &PhotoFaceOptions,
        progress: &mut dyn FnMut(f32, &str),
        cancel: &AtomicBool,
    ) -> Result<PhotoFace, PhotoError> {
        let normals = self.normals.estimate_image(
            &photo,
            &options.normals,
            &mut |f, stage| {
                if stage != "done" {
                    progress(0.6 * f, stage)
                }
            },
            cancel,
        )?;
        check(cancel)?;
        progress(0.6, "fit face");
        let t0 = Instant::now();
        let fit = fit_landmarks(
            &self.model,
            &self.mapping,
            &normals.face.landmarks.points,
            &options.fit,
        )?;
        let fit_ms = t0.elapsed().as_secs_f64() * 1000.0;
        check(cancel)?;
        progress(0.8, "bake");
        let t0 = Instant::now();
        let uv_map = self.bake(&fit, &normals, &options.bake)?;
        let bake_ms = t0.elapsed().as_secs_f64() * 1000.0;
        progress(1.0, "done");
        Ok(PhotoFace {
            timings: PhotoFaceTimings {
                normals: normals.timings,
                fit_ms,
                bake_ms,
            },
            message: normals.message.clone(),
            model_id: self.model.bundle_id.clone(),
            photo,
            normals,
            fit,
            uv_map,
        })
    }

    /// Bakes a photo's normals onto a fit of this estimator's model.
    pub fn bake(
        &self,
        fit: &LandmarkFit,
        normals: &PhotoNormalsResult,
        options: &BakeOptions,
    ) -> Result<UvNormalMap, PhotoError> {
        let mesh = BakeMesh {
            positions: &fit.vertices,
            triangles: &self.model.triangles,
            uvs: &self.uvs,
        };
        bake_tangent_space(mesh, &fit.pose, &normals.normals, options)
    }

    /// The fitted face's own normals over the narrow face, seen through the fit's camera,
    /// in a photo of `size` ([`crate::coarse_normals`]).
    pub fn coarse_normals(
        &self,
        fit: &LandmarkFit,
        size: (u32, u32),
    ) -> Result<CameraNormals, PhotoError> {
        render_camera_normals(&fit.vertices, &self.face_triangles, &fit.pose, size)
    }

    /// The template's triangles (for writing the fitted face).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.model.triangles
    }

    /// The template's UVs.
    pub fn uvs(&self) -> &[Vec2] {
        &self.uvs
    }

    /// The prior-mean face of the model, model frame, mm.
    pub fn mean_face(&self) -> &[Vec3] {
        &self.model.mean_face
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimator_and_its_result_can_go_to_a_worker_thread() {
        fn send<T: Send>() {}
        send::<PhotoFaceEstimator>();
        send::<PhotoFace>();
        send::<PhotoFaceOptions>();
    }
}
