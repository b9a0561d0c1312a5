//! `mien-app`: the mien desktop editor (eframe/egui), binary `mien`.
//!
//! Owns the window, the panels and menus, the 3D viewport widget (which embeds
//! `mien-render` through an egui-wgpu native texture), edit commands with undo/redo,
//! background loading of mesh files, the status bar and the command-line flags.
//! Geometry lives in `mien-mesh`, GPU drawing in `mien-render`; this crate only wires
//! them to the UI.
//!
//! Modules: [`app`] (eframe application, frame loop, `--screenshot` mode; menus, the
//! central views and file handling in its sub-modules), [`panels`] (the Model and Faces
//! side-panel sections), [`viewport`] (3D widget), [`document`] (loaded meshes and their
//! units), [`commands`] (the `Command` enum, undo/redo), [`faces`] (face slots, locks,
//! layouts), [`transfer`] (expression transfer, replace/add), [`interpolation`]
//! (`(1 − t) a + t b`), [`model`] (default bundle, model worker), [`model_host`] (app
//! side of the worker: bundle switching, decoded faces, difference heatmap),
//! [`bundles`] (bundles of `assets/models/`), [`session`] (`*.mien.json` session files),
//! [`autosave`] (autosave and restore), [`export`] (GLB rig / OBJ export via
//! `mien-rig`), [`dialogs`] (file dialogs), [`loader`] (mesh worker threads),
//! [`mesh_io`] (bridge to `mien-mesh`), [`status`] (status bar), [`cli`] (argument
//! parsing), [`runtime`] (start-up hooks).

pub mod app;
pub mod autosave;
pub mod bundles;
pub mod cli;
pub mod commands;
pub mod dialogs;
pub mod document;
pub mod export;
pub mod faces;
pub mod frame_log;
pub mod interpolation;
pub mod loader;
pub mod mesh_io;
pub mod model;
pub mod model_host;
pub mod panels;
pub mod preview;
pub mod runtime;
pub mod session;
pub mod status;
pub mod transfer;
pub mod viewport;
