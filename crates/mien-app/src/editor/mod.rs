//! The editor core: everything the editor does that is not drawing. The document and
//! its meshes ([`document`]), the face slots and the open model ([`faces`]), edits as
//! commands with undo/redo ([`commands`]), expression transfer ([`transfer`]),
//! interpolation ([`interpolation`]), session files ([`session`]), autosave
//! ([`autosave`]), background mesh loading ([`loader`], [`mesh_io`]) and rig/OBJ exports
//! ([`export`]).
//!
//! Must not depend on egui, eframe, wgpu, [`crate::ui`], [`crate::model`] or
//! [`crate::cli`]: tests drive it without a window or a model worker
//! (`grep -rwE 'egui|eframe|wgpu|ui' src/editor` finds only this paragraph).

pub mod autosave;
pub mod commands;
pub mod document;
pub mod export;
pub mod faces;
pub mod interpolation;
pub mod loader;
pub mod mesh_io;
pub mod session;
pub mod transfer;
