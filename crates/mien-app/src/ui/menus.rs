//! The menu bar (File, Edit, View, Help).
//!
//! Changes the editor only through commands.

use super::{CameraAction, MienApp};
use crate::editor::commands::Command;
use crate::editor::document::Slot;
use crate::editor::export::ExportKind;
use crate::ui::dialogs::DialogPurpose;

impl MienApp {
    pub(super) fn menu_bar(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui
                    .add(egui::Button::new("Open mesh or session…").shortcut_text("Ctrl+O"))
                    .clicked()
                {
                    self.open_dialog(DialogPurpose::Open(Slot::Primary));
                }
                if ui.button("Open overlay…").clicked() {
                    self.open_dialog(DialogPurpose::Open(Slot::Overlay));
                }
                if ui
                    .add_enabled(
                        self.editor.document.overlay.is_some(),
                        egui::Button::new("Close overlay"),
                    )
                    .clicked()
                {
                    self.command(
                        &ctx,
                        Command::ReplaceMesh {
                            slot: Slot::Overlay,
                            entry: None,
                        },
                    );
                }
                if ui
                    .button("Open image…")
                    .on_hover_text("A face photo: fit the model to it and bake its normal map")
                    .clicked()
                {
                    self.open_dialog(DialogPurpose::OpenImage);
                }
                ui.separator();
                if ui.button("Open model bundle folder…").clicked() {
                    self.open_dialog(DialogPurpose::OpenBundle);
                }
                ui.separator();
                let has_model = self.editor.model.is_some();
                if ui
                    .add_enabled(
                        has_model,
                        egui::Button::new("Save session").shortcut_text("Ctrl+S"),
                    )
                    .on_disabled_hover_text("No model is open")
                    .clicked()
                {
                    self.save_session(&ctx);
                }
                if ui
                    .add_enabled(
                        has_model,
                        egui::Button::new("Save session as…").shortcut_text("Ctrl+Shift+S"),
                    )
                    .clicked()
                {
                    self.save_session_as();
                }
                ui.separator();
                let can_export = has_model && self.export.is_none();
                if ui
                    .add_enabled(
                        can_export,
                        egui::Button::new("Export GLB (blendshape rig)…"),
                    )
                    .on_hover_text(
                        "The active face with one morph target per preset (emotions, visemes, \
                         ARKit units)",
                    )
                    .clicked()
                {
                    self.open_dialog(DialogPurpose::Export(ExportKind::Glb));
                }
                if ui
                    .add_enabled(can_export, egui::Button::new("Export OBJ…"))
                    .on_hover_text("The base face of the rig as OBJ")
                    .clicked()
                {
                    self.open_dialog(DialogPurpose::Export(ExportKind::Obj));
                }
                ui.separator();
                if ui
                    .add(egui::Button::new("Quit").shortcut_text("Ctrl+Q"))
                    .clicked()
                {
                    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("Edit", |ui| {
                let undo_text = match self.editor.undo_label() {
                    Some(l) => format!("Undo: {l}"),
                    None => "Undo".to_owned(),
                };
                if ui
                    .add_enabled(
                        self.editor.can_undo(),
                        egui::Button::new(undo_text).shortcut_text("Ctrl+Z"),
                    )
                    .clicked()
                {
                    self.undo(&ctx);
                }
                let redo_text = match self.editor.redo_label() {
                    Some(l) => format!("Redo: {l}"),
                    None => "Redo".to_owned(),
                };
                if ui
                    .add_enabled(
                        self.editor.can_redo(),
                        egui::Button::new(redo_text).shortcut_text("Ctrl+Shift+Z"),
                    )
                    .clicked()
                {
                    self.redo(&ctx);
                }
            });
            ui.menu_button("View", |ui| {
                let has_viewport = self.views.viewport.is_some();
                for action in CameraAction::ALL {
                    let button = egui::Button::new(action.menu_label()).shortcut_text(action.key());
                    if ui.add_enabled(has_viewport, button).clicked() {
                        self.camera_action(action);
                    }
                }
                ui.separator();
                let mut wire = self.editor.view.wireframe;
                if ui.checkbox(&mut wire, "Wireframe  (W)").changed() {
                    self.command(&ctx, Command::SetWireframe(wire));
                }
                let mut normal_map = self.editor.view.normal_map;
                if ui.checkbox(&mut normal_map, "Normal map  (N)").changed() {
                    self.command(
                        &ctx,
                        Command::SetNormalMapView {
                            enabled: normal_map,
                            strength: self.editor.view.normal_map_strength,
                            merge: None,
                        },
                    );
                }
                let has_overlay = self.editor.document.overlay.is_some();
                let mut overlay = self.editor.view.show_overlay && has_overlay;
                if ui
                    .add_enabled(
                        has_overlay,
                        egui::Checkbox::new(&mut overlay, "Overlay  (O)"),
                    )
                    .changed()
                {
                    self.command(&ctx, Command::SetShowOverlay(overlay));
                }
            });
        });
    }
}
