//! Side-panel sections. Each panel reads the editor (never mutates it) and returns what
//! the user asked for as a [`PanelOutput`]: [`Command`]s for the editor and
//! [`PanelRequest`]s for the app (dialogs, opening a bundle). UI code never calls the
//! model directly.

pub mod faces_panel;
pub mod model_panel;
pub mod photo_panel;
pub mod register_panel;

use std::path::PathBuf;

use egui::{Color32, CornerRadius, RichText, Stroke};

use crate::editor::commands::Command;

/// Something a panel asks the app to do (besides editing).
#[derive(Debug, Clone, PartialEq)]
pub enum PanelRequest {
    /// Open the bundle in this folder (replacing the current model once it is ready).
    OpenBundle(PathBuf),
    /// Show a folder dialog to pick a bundle.
    PickBundleFolder,
    /// Register these scans (one, or a sequence's frames) in the background.
    StartRegistration(Vec<PathBuf>),
    /// Stop the running registration.
    CancelRegistration,
    /// Show a folder dialog for a folder of scan frames or a registration.
    PickScanFolder,
    /// Show a save dialog for the registered sequence's GLB.
    ExportSequenceGlb,
    /// Show a dialog to pick a face photo for the Photo tool.
    PickImage,
    /// Stop the running photo.
    CancelPhoto,
    /// Put the last photo's fit (codes + normal map) into this face slot (undoable).
    ApplyPhoto(usize),
}

/// What a panel produced this frame.
#[derive(Debug, Default)]
pub struct PanelOutput {
    pub commands: Vec<Command>,
    pub requests: Vec<PanelRequest>,
    /// A slider drag ended: the next change is a new undo step.
    pub end_merge: bool,
    pub errors: Vec<anyhow::Error>,
    /// Where the first slider (component 0) of each shown factor was laid out, for the
    /// window benchmark's frame log ([`crate::ui::frame_log`]).
    pub first_sliders: Vec<SliderPlace>,
}

/// The screen rectangle (points) of a factor's component-0 slider.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SliderPlace {
    pub face: usize,
    pub factor: String,
    /// `[left, top, right, bottom]` in points.
    pub rect: [f32; 4],
}

/// A titled, collapsible side-panel section.
pub fn section(ui: &mut egui::Ui, title: &str, add: impl FnOnce(&mut egui::Ui)) {
    egui::CollapsingHeader::new(RichText::new(title).strong().size(14.0))
        .default_open(true)
        .show(ui, |ui| {
            ui.add_space(2.0);
            add(ui);
            ui.add_space(4.0);
        });
    ui.separator();
}

/// The accent colour of the theme.
pub fn accent() -> Color32 {
    Color32::from_rgb(86, 156, 214)
}

/// Colour of warnings and hints.
pub fn warn_color() -> Color32 {
    Color32::from_rgb(230, 180, 90)
}

/// A dark rounded frame for badges over the viewport.
pub fn badge_frame() -> egui::Frame {
    egui::Frame::new()
        .fill(Color32::from_rgba_unmultiplied(20, 22, 26, 220))
        .stroke(Stroke::new(1.0, Color32::from_gray(70)))
        .corner_radius(CornerRadius::same(6))
        .inner_margin(egui::Margin::symmetric(10, 6))
}

/// A small weak label.
pub fn hint(ui: &mut egui::Ui, text: impl Into<String>) {
    ui.label(RichText::new(text.into()).small().weak());
}
