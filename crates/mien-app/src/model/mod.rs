//! The learned face model as the app uses it, free of egui: where the bundles are
//! ([`bundles`]), the worker thread that decodes codes into positions ([`worker`]), and
//! the app side of that worker ([`host`]: opening and switching bundles, decoded faces,
//! the difference heatmap).
//!
//! Must not depend on egui, eframe or [`crate::ui`].

pub mod bundles;
pub mod host;
pub mod worker;

pub use crate::editor::faces::ModelInfo;
pub use bundles::{DEFAULT_BUNDLE, MODEL_DIR_VAR, find_default_bundle};
pub use worker::{ModelEvent, ModelOptions, ModelWorker};
