//! The viewport toolbar (Frame, Front, Side, Wireframe, Overlay): a row of its own
//! above the views, so that it hides nothing of them (the axis gizmos, the divider of
//! the side-by-side layout, the face labels).
//!
//! Changes the editor only through commands.

use super::{CameraAction, MienApp};
use crate::editor::commands::Command;

/// Height of the toolbar row, in points (the views start below it).
pub const TOOLBAR_HEIGHT: f32 = 30.0;

impl MienApp {
    /// The toolbar row above the views.
    pub(super) fn viewport_toolbar(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        ui.horizontal_centered(|ui| {
            ui.spacing_mut().item_spacing.x = 4.0;
            for action in CameraAction::ALL {
                let hover = format!("{} ({})", action.menu_label(), action.key());
                if ui
                    .button(action.button_label())
                    .on_hover_text(hover)
                    .clicked()
                {
                    self.camera_action(action);
                }
            }
            ui.separator();
            let wire = self.editor.view.wireframe;
            if ui
                .selectable_label(wire, "Wireframe")
                .on_hover_text("Toggle wireframe (W)")
                .clicked()
            {
                self.command(&ctx, Command::SetWireframe(!wire));
            }
            let overlay = self.editor.view.show_overlay;
            let has_overlay = self.editor.document.overlay.is_some();
            if ui
                .add_enabled(
                    has_overlay,
                    egui::Button::selectable(overlay && has_overlay, "Overlay"),
                )
                .on_hover_text("Toggle overlay (O)")
                .on_disabled_hover_text("No overlay mesh loaded")
                .clicked()
            {
                self.command(&ctx, Command::SetShowOverlay(!overlay));
            }
        });
    }
}
