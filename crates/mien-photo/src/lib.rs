//! `mien-photo`: face photos in mien (issue 26, thesis ch. 6: face normals from one image).
//!
//! Owns the way from a photo file to a located face: decoding a user's image robustly
//! with limits, EXIF orientation, grey/16-bit/alpha/CMYK handling and typed errors
//! ([`image_input`]); resampling into model tensors ([`resample`]); BlazeFace short-range
//! face detection with SSD anchors and weighted NMS ([`detect`]); the 468 MediaPipe
//! face-mesh landmarks in a rotated ROI ([`landmarks`]); the entry point [`find_face`] /
//! [`FaceFinder`] with per-stage timings ([`face_finder`]); and finding the converted
//! MediaPipe models that `scripts/setup.sh` provisions in `third_party/mediapipe/`
//! ([`models`]); the face-normal network (thesis §6.2) behind the shared crop rule
//! ([`normal_net`], `docs/face-normals.md`), its 16-bit PNG encoding
//! ([`normal_map_png`]) and the entry point photo → normal map [`estimate_normals`] /
//! [`NormalEstimator`] ([`photo_normals`]); the coarse face: the multilinear model fitted
//! to the landmarks ([`landmark_fit`]), what of it the photo sees ([`photo_depth`]), its own normal map ([`coarse_normals`]), the
//! photo's normals baked into the template's UV as a tangent-space map relative to it
//! ([`bake_tangent_space`], [`uv_normal_map`]) and the entry point photo → fitted,
//! normal-mapped face [`PhotoFaceEstimator`] ([`photo_face`]; `mien normals --uv`, the
//! editor's photo job).
//!
//! Must not depend on egui, eframe, wgpu or `mien-render`, nor on `mien-editor` or the
//! app: it runs headless (tests, CLI, worker threads). Among mien crates it depends only
//! on `mien-model`, for ONNX Runtime ([`mien_model::open_session`]) and bundles,
//! `mien-mesh`, for geometry (normals, MikkTSpace tangents, Umeyama) and the project's
//! atomic file writes, and `mien-register`, for the multilinear model's point-to-plane
//! least squares (`FaceModel`) that the landmark fit shares with scan registration.
//!
//! Units and frames: photo pixels, continuous coordinates of the upright image, x right,
//! y down, origin at the top-left corner, pixel centres at +0.5. Landmark z is in the
//! same pixel scale, negative towards the camera (MediaPipe's convention). Details and
//! the models' provenance: `docs/photo-landmarks.md`.

pub mod bake_tangent_space;
pub mod coarse_normals;
pub mod detect;
mod error;
pub mod face_finder;
pub mod image_input;
pub mod landmark_fit;
pub mod landmarks;
pub mod models;
pub mod normal_map_png;
pub mod normal_net;
mod onnx;
pub mod photo_depth;
pub mod photo_face;
pub mod photo_normals;
pub mod resample;
pub mod uv_normal_map;

pub use bake_tangent_space::{BakeMesh, BakeOptions, bake_tangent_space};
pub use coarse_normals::{CameraNormals, render_camera_normals};
pub use detect::{BoundingBox, Detection, DetectorOptions, FaceDetector, Keypoint};
pub use error::PhotoError;
pub use face_finder::{FaceFinder, FoundFace, Options, RoiSource, StageTimings, find_face};
pub use image_input::{InputOptions, PhotoImage, decode_image, load_image};
pub use landmark_fit::{FitPose, LandmarkFit, LandmarkFitOptions, LandmarkMapping, fit_landmarks};
pub use landmarks::{FaceLandmarks, LandmarkModel, LandmarkOptions, Roi};
pub use models::{ModelPaths, find_models};
pub use normal_map_png::{read_normal_png, write_mask_png, write_normal_png};
pub use normal_net::{CropBox, NetworkManifest, NormalNet, PhotoNormals, find_normal_net};
pub use photo_face::{PhotoFace, PhotoFaceEstimator, PhotoFaceOptions, PhotoFaceTimings};
pub use photo_normals::{
    NormalEstimator, NormalsOptions, NormalsTimings, PhotoNormalsResult, estimate_normals,
};
pub use uv_normal_map::UvNormalMap;
