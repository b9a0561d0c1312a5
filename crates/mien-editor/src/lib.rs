//! `mien-editor`: the editor core of mien, everything the editor does that is not
//! drawing. The document and its meshes ([`document`]), the face slots and the open
//! model ([`faces`]), edits as commands with undo/redo ([`commands`]), expression
//! transfer ([`transfer`]), interpolation ([`interpolation`]), session files
//! ([`session`]), autosave ([`autosave`]), background mesh loading ([`loader`],
//! [`mesh_io`]), rig/OBJ exports ([`export`]), the Register tool's job and view
//! ([`registration_job`], [`registration`]), per-face detail layers ([`detail_layer`]),
//! per-face normal maps ([`normal_map_layer`]) and the photo job, photo → fitted face +
//! normal map through `mien-photo` ([`photo_job`]).
//!
//! Must not depend on egui, eframe or the app (`mien-app`'s window, model worker or
//! command line): its Cargo.toml has no egui or eframe, so the compiler enforces it, and
//! it uses `mien-render` only for the orbit camera a session stores (no GPU work); tests
//! drive it without a window or a model worker. `mien-app` re-exports it
//! as `mien_app::editor`.

pub mod autosave;
pub mod commands;
pub mod detail_layer;
pub mod document;
pub mod export;
pub mod faces;
pub mod interpolation;
pub mod loader;
pub mod mesh_io;
pub mod normal_map_layer;
pub mod photo_job;
pub mod registration;
pub mod registration_job;
pub mod session;
pub mod transfer;
