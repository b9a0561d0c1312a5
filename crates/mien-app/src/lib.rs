//! `mien-app`: the mien desktop editor (eframe/egui), binary `mien`.
//!
//! Three layers, each depending only on the ones before it:
//!
//! - [`editor`]: the editor core, the `mien-editor` crate (no egui, eframe or wgpu in
//!   its dependencies): the document, face slots and their codes, edit commands with
//!   undo/redo, expression transfer, interpolation, session files, autosave,
//!   background mesh loading and exports;
//! - [`model`]: the learned model as the editor uses it, free of egui: finding bundles,
//!   the model worker thread, and the host that keeps the decoded faces;
//! - [`ui`]: the eframe application: window, menus, side panel, central views, panels,
//!   the 3D viewport widget (which embeds `mien-render` through an egui-wgpu native
//!   texture), dialogs and the status bar.
//!
//! [`cli`] parses the command line and runs the headless subcommands; [`runtime`] holds
//! the start-up steps. Geometry lives in `mien-mesh`, GPU drawing in `mien-render`, the
//! models in `mien-model`, rigs in `mien-rig`.

pub mod cli;
pub use mien_editor as editor;
pub mod model;
pub mod runtime;
pub mod ui;
