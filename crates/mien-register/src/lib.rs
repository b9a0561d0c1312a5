//! Registration of raw 3D face scans and 4D scan sequences into a multilinear model
//! bundle: the pipeline of thesis chapter 4 (Fernandez-Abrevaya 2020, §4.2).
//!
//! Owns: scan loading for registration ([`scan`]), nose-tip candidates ([`nose_tip`]),
//! face localisation without an assumed orientation ([`localize`]), the encoder initialisation on the heightmap
//! ([`encoder_init`]), correspondences and rigid alignment, the geometric refinement of
//! eq. 4.8 ([`normal_refinement`]), the DCT temporal basis ([`dct_basis`]), the projection
//! into the spatiotemporal model of §4.2.1 ([`spatiotemporal_fit`]), failure detection and
//! recovery (§4.3.4, [`failure`]), and the orchestration with progress and cancel
//! ([`pipeline`]: [`Registrar`]). Results are [`Registration`]s: per-frame meshes in
//! template topology in each scan's frame (mm), the identity code, expression codes and
//! their DCT coefficients, displacement DCT coefficients and per-frame quality.
//!
//! Must not depend on: egui, eframe, wgpu, the renderer, the editor, the app, or any
//! Python at run time. The encoder runs through `mien-model` (ONNX Runtime); everything
//! else is Rust on `mien-mesh` geometry.

pub mod correspondences;
pub mod dct_basis;
pub mod encoder_init;
pub mod error;
pub mod face_model;
pub mod failure;
pub mod localize;
pub mod normal_refinement;
pub mod nose_tip;
pub mod options;
pub mod output_folder;
pub mod pipeline;
pub mod pose_update;
pub mod progress;
pub mod registration;
pub mod result_file;
pub mod scan;
pub mod sequence_glb;
pub mod spatiotemporal_fit;

pub use error::RegisterError;
pub use options::{Method, RefinementOptions, RegisterOptions};
pub use output_folder::{
    OutputFolder, OutputFolderError, frame_file_name, read_output_folder, write_output_folder,
};
pub use pipeline::Registrar;
pub use progress::{Progress, ProgressEvent, Stage, silent};
pub use registration::{
    FrameQuality, FrameResult, FrameStatus, Registration, StageTimes, TemporalCodes,
};
pub use result_file::{LoadedRegistration, ResultFileError, read_result, write_result};
pub use scan::{FrameInput, Scan, load_scan};
pub use sequence_glb::{SequenceGlbError, SequenceGlbOptions, write_sequence_glb};
