//! `mien-model`: the runtime of learned face models in mien.
//!
//! Owns model bundles (docs/bundle-format.md): parsing and validating `manifest.json`
//! ([`Manifest`]), opening a bundle folder ([`Bundle::open`]), finding and loading the
//! ONNX Runtime shared library ([`init_onnx_runtime`]), the ONNX decoder (codes → vertices
//! in mm, [`Decoder`]) and encoder (heightmap → codes, [`Encoder`]), the native multilinear
//! decoder that evaluates without ONNX Runtime and cross-checks it
//! ([`NativeMultilinear`]), and the operations the editor performs on latent codes
//! ([`Codes`]: replace, add, interpolate, randomize, presets, clamp), and the code file
//! that saves them (docs/code-file.md, [`CodeFile`]).
//!
//! Must not depend on egui, eframe, wgpu, the renderer or the app: it runs headless (tests,
//! command-line tools, worker threads) and depends only on `mien-mesh` among mien crates.
//!
//! Units: vertex positions in millimetres, xyz interleaved (`[3 n]`) in template vertex
//! order; codes are dimensionless; heightmaps are row-major `R × R` floats in [0, 1].

mod bundle;
pub mod code_file;
mod codes;
mod decoder;
mod encoder;
mod error;
mod graph;
mod lenient_json;
pub mod manifest;
mod native_multilinear;
pub mod runtime;
mod template;
mod validate;

pub use bundle::{Bundle, BundleOptions};
pub use code_file::{CodeFile, CodeFileError, CodeFileErrorKind, load_codes, save_codes};
pub use codes::{CodeSpace, Codes, FactorPrior, MAX_CODE_SIGMA, Preset, RandomOptions};
pub use decoder::Decoder;
pub use encoder::Encoder;
pub use error::ModelError;
pub use manifest::Manifest;
pub use native_multilinear::{BasisValues, NativeMultilinear, NativeOptions, NativeParts};
pub use runtime::{OptimizationLevel, SessionOptions, init_onnx_runtime, open_session};
