//! Menus and the simple side-panel sections of the app: the menu bar, the File and View
//! sections, the floating viewport toolbar, error toasts, the restore-autosave bar and
//! the mesh information grid.

use std::path::PathBuf;

use egui::{Color32, CornerRadius, Key, RichText, Stroke, Vec2};

use super::{CameraAction, MienApp};
use crate::commands::Command;
use crate::dialogs::DialogPurpose;
use crate::document::{MeshEntry, Slot, UnitSetting};
use crate::export::ExportKind;
use crate::panels::{PanelOutput, badge_frame, section};
use crate::status::{format_count, format_duration, format_size_mm};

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
                let has_viewport = self.viewport.is_some();
                if ui
                    .add_enabled(
                        has_viewport,
                        egui::Button::new("Frame all").shortcut_text("F"),
                    )
                    .clicked()
                {
                    self.camera_action(CameraAction::FrameAll);
                }
                if ui
                    .add_enabled(
                        has_viewport,
                        egui::Button::new("Front view").shortcut_text("1"),
                    )
                    .clicked()
                {
                    self.camera_action(CameraAction::Front);
                }
                if ui
                    .add_enabled(
                        has_viewport,
                        egui::Button::new("Side view").shortcut_text("3"),
                    )
                    .clicked()
                {
                    self.camera_action(CameraAction::Side);
                }
                ui.separator();
                let mut wire = self.editor.view.wireframe;
                if ui.checkbox(&mut wire, "Wireframe  (W)").changed() {
                    self.command(&ctx, Command::SetWireframe(wire));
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

    pub(super) fn side_panel(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::ScrollArea::vertical().show(ui, |ui| {
            ui.add_space(4.0);
            section(ui, "File", |ui| self.file_section(ui, &ctx));
            section(ui, "Model", |ui| {
                let mut out = PanelOutput::default();
                let input = crate::panels::model_panel::ModelPanelInput {
                    editor: &self.editor,
                    bundles: &self.bundles,
                    opening: self.host.opening(),
                    error: self.model_error.as_deref(),
                    sigma: self.host.options().slider_sigma,
                };
                crate::panels::model_panel::model_panel(
                    ui,
                    &input,
                    &mut self.model_panel,
                    &mut out,
                );
                self.panel_output(&ctx, out);
            });
            if self.editor.model.is_some() {
                section(ui, "Faces", |ui| {
                    let mut out = PanelOutput::default();
                    crate::panels::faces_panel::faces_panel(
                        ui,
                        &self.editor,
                        self.host.current_difference(),
                        &mut self.faces_panel,
                        &mut out,
                    );
                    self.panel_output(&ctx, out);
                });
            }
            section(ui, "View", |ui| self.view_section(ui, &ctx));
            section(ui, "Mesh info", |ui| {
                match self.editor.document.primary.clone() {
                    Some(entry) => mesh_info(ui, &entry, "mesh_info_primary"),
                    None => {
                        ui.weak("No mesh loaded.");
                    }
                }
                if let Some(overlay) = self.editor.document.overlay.clone() {
                    ui.add_space(6.0);
                    ui.label(RichText::new("Overlay").strong());
                    mesh_info(ui, &overlay, "mesh_info_overlay");
                }
            });
        });
    }

    pub(super) fn file_section(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        let dialog_open = self.dialog.is_some();
        ui.horizontal(|ui| {
            if ui
                .add_enabled(!dialog_open, egui::Button::new("Open…"))
                .on_hover_text(
                    "Open an OBJ, PLY, GLB or glTF file or a .mien.json session (Ctrl+O); \
                     or drop one on the window",
                )
                .clicked()
            {
                self.open_dialog(DialogPurpose::Open(Slot::Primary));
            }
            if ui
                .add_enabled(!dialog_open, egui::Button::new("Overlay…"))
                .on_hover_text("Open a second mesh drawn translucently on top")
                .clicked()
            {
                self.open_dialog(DialogPurpose::Open(Slot::Overlay));
            }
            if ui
                .add_enabled(
                    !dialog_open && self.editor.model.is_some(),
                    egui::Button::new("Save…"),
                )
                .on_hover_text("Save the session (Ctrl+S)")
                .clicked()
            {
                self.save_session(ctx);
            }
            if dialog_open {
                ui.add(egui::Spinner::new().size(14.0));
            }
        });
        if self.dialog_unavailable {
            let what = match self.path_purpose {
                DialogPurpose::Open(_) => "to open",
                DialogPurpose::OpenBundle => "of a bundle folder",
                DialogPurpose::SaveSession => "to save the session to",
                DialogPurpose::Export(_) => "to export to",
            };
            ui.horizontal(|ui| {
                ui.label(
                    RichText::new(format!(
                        "No file dialog is available here — type a path {what}:"
                    ))
                    .small()
                    .color(Color32::from_rgb(230, 180, 90)),
                );
                if !matches!(self.path_purpose, DialogPurpose::Open(Slot::Primary))
                    && ui
                        .small_button("×")
                        .on_hover_text("Back to opening files")
                        .clicked()
                {
                    self.path_purpose = DialogPurpose::Open(Slot::Primary);
                }
            });
        }
        // Button on the right, the field takes exactly the rest (a field sized from
        // `available_width` before the button would grow the panel every frame).
        let row = Vec2::new(ui.available_width(), ui.spacing().interact_size.y);
        ui.allocate_ui_with_layout(
            row,
            egui::Layout::right_to_left(egui::Align::Center),
            |ui| {
                let can_open = !self.path_text.trim().is_empty();
                let purpose = if self.dialog_unavailable {
                    self.path_purpose
                } else {
                    DialogPurpose::Open(Slot::Primary)
                };
                let (button, hint) = match purpose {
                    DialogPurpose::Open(_) => ("Open", "/path/to/mesh.ply or .mien.json"),
                    DialogPurpose::OpenBundle => ("Open", "/path/to/assets/models/<id>"),
                    DialogPurpose::SaveSession => ("Save", "/path/to/face.mien.json"),
                    DialogPurpose::Export(ExportKind::Glb) => ("Export", "/path/to/face.glb"),
                    DialogPurpose::Export(ExportKind::Obj) => ("Export", "/path/to/face.obj"),
                };
                let clicked = ui
                    .add_enabled(can_open, egui::Button::new(button))
                    .on_hover_text(format!("{button} the typed path"))
                    .clicked();
                let field = egui::TextEdit::singleline(&mut self.path_text)
                    .hint_text(hint)
                    .desired_width(ui.available_width());
                let response = ui.add(field);
                if self.path_field_focus {
                    response.request_focus();
                    self.path_field_focus = false;
                }
                let enter = response.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
                if (enter || clicked) && can_open {
                    let path = typed_path(&self.path_text);
                    if !matches!(purpose, DialogPurpose::Open(_)) {
                        // Done with the stand-in for the missing dialog.
                        self.dialog_unavailable = false;
                        self.path_purpose = DialogPurpose::Open(Slot::Primary);
                    }
                    self.use_path(ctx, purpose, path);
                }
            },
        );

        ui.add_space(6.0);
        egui::Grid::new("units_grid")
            .num_columns(2)
            .spacing([8.0, 4.0])
            .show(ui, |ui| {
                ui.label("Units");
                let mut chosen = self.editor.units;
                egui::ComboBox::from_id_salt("units_combo")
                    .selected_text(chosen.label())
                    .width(80.0)
                    .show_ui(ui, |ui| {
                        for setting in UnitSetting::ALL {
                            ui.selectable_value(&mut chosen, setting, setting.label());
                        }
                    })
                    .response
                    .on_hover_text(
                        "Length unit of the file. Auto detects it from the size of the mesh; \
                         everything inside mien is millimetres.",
                    );
                if chosen != self.editor.units {
                    self.command(ctx, Command::SetUnits(chosen));
                }
                ui.end_row();
                if let Some(entry) = &self.editor.document.primary {
                    ui.label("");
                    ui.label(RichText::new(entry.units.describe()).small().weak());
                    ui.end_row();
                }
            });

        if let Some(label) = self.busy_label() {
            ui.add_space(4.0);
            ui.horizontal(|ui| {
                ui.add(egui::Spinner::new().size(14.0));
                ui.label(label);
            });
        }
    }

    fn view_section(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        ui.horizontal(|ui| {
            let enabled = self.viewport.is_some();
            if ui
                .add_enabled(enabled, egui::Button::new("Frame all"))
                .on_hover_text("F")
                .clicked()
            {
                self.camera_action(CameraAction::FrameAll);
            }
            if ui
                .add_enabled(enabled, egui::Button::new("Front"))
                .on_hover_text("1")
                .clicked()
            {
                self.camera_action(CameraAction::Front);
            }
            if ui
                .add_enabled(enabled, egui::Button::new("Side"))
                .on_hover_text("3")
                .clicked()
            {
                self.camera_action(CameraAction::Side);
            }
        });
        let mut wire = self.editor.view.wireframe;
        if ui
            .checkbox(&mut wire, "Wireframe")
            .on_hover_text("W")
            .changed()
        {
            self.command(ctx, Command::SetWireframe(wire));
        }
        let has_overlay = self.editor.document.overlay.is_some();
        let mut overlay = self.editor.view.show_overlay && has_overlay;
        if ui
            .add_enabled(has_overlay, egui::Checkbox::new(&mut overlay, "Overlay"))
            .on_hover_text("O — show the overlay mesh (File › Open overlay…)")
            .on_disabled_hover_text("No overlay mesh: use Overlay… or drop two files")
            .changed()
        {
            self.command(ctx, Command::SetShowOverlay(overlay));
        }
        ui.add_space(2.0);
        ui.label(
            RichText::new("Left drag: orbit · Right/middle or Shift+left: pan · Wheel: zoom")
                .small()
                .weak(),
        );
    }

    pub(super) fn viewport_toolbar(&mut self, ctx: &egui::Context, rect: egui::Rect) {
        egui::Area::new(egui::Id::unique("viewport_toolbar"))
            .order(egui::Order::Middle)
            .fixed_pos(rect.center_bottom() - Vec2::new(0.0, 12.0))
            .pivot(egui::Align2::CENTER_BOTTOM)
            .show(ctx, |ui| {
                badge_frame().show(ui, |ui| {
                    ui.horizontal(|ui| {
                        ui.spacing_mut().item_spacing.x = 4.0;
                        if ui.button("Frame").on_hover_text("Frame all (F)").clicked() {
                            self.camera_action(CameraAction::FrameAll);
                        }
                        if ui.button("Front").on_hover_text("Front view (1)").clicked() {
                            self.camera_action(CameraAction::Front);
                        }
                        if ui.button("Side").on_hover_text("Side view (3)").clicked() {
                            self.camera_action(CameraAction::Side);
                        }
                        ui.separator();
                        let wire = self.editor.view.wireframe;
                        if ui
                            .selectable_label(wire, "Wireframe")
                            .on_hover_text("Toggle wireframe (W)")
                            .clicked()
                        {
                            self.command(ctx, Command::SetWireframe(!wire));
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
                            self.command(ctx, Command::SetShowOverlay(!overlay));
                        }
                    });
                });
            });
    }

    pub(super) fn error_toasts(&mut self, ctx: &egui::Context, rect: egui::Rect) {
        if self.editor.errors.is_empty() {
            return;
        }
        let mut dismiss = Vec::new();
        egui::Area::new(egui::Id::unique("error_toasts"))
            .order(egui::Order::Foreground)
            .fixed_pos(rect.right_top() + Vec2::new(-12.0, 56.0))
            .pivot(egui::Align2::RIGHT_TOP)
            .show(ctx, |ui| {
                ui.set_max_width(460.0_f32.min(rect.width() - 24.0).max(200.0));
                for report in &self.editor.errors {
                    egui::Frame::new()
                        .fill(Color32::from_rgb(58, 24, 26))
                        .stroke(Stroke::new(1.0, Color32::from_rgb(170, 60, 60)))
                        .corner_radius(CornerRadius::same(6))
                        .inner_margin(egui::Margin::same(10))
                        .show(ui, |ui| {
                            ui.horizontal(|ui| {
                                ui.label(
                                    RichText::new("Error")
                                        .strong()
                                        .color(Color32::from_rgb(255, 140, 130)),
                                );
                                ui.with_layout(
                                    egui::Layout::right_to_left(egui::Align::Center),
                                    |ui| {
                                        if ui.small_button("×").on_hover_text("Dismiss").clicked()
                                        {
                                            dismiss.push(report.id);
                                        }
                                        if ui
                                            .small_button("Copy")
                                            .on_hover_text("Copy the message")
                                            .clicked()
                                        {
                                            ui.ctx().copy_text(report.message());
                                        }
                                    },
                                );
                            });
                            ui.label(RichText::new(&report.title).color(Color32::WHITE));
                            for cause in report.chain.iter().skip(1) {
                                ui.label(
                                    RichText::new(format!("↳ {cause}"))
                                        .small()
                                        .color(Color32::from_gray(210)),
                                );
                            }
                        });
                    ui.add_space(6.0);
                }
            });
        for id in dismiss {
            self.editor.dismiss_error(id);
        }
    }

    // ---------------------------------------------------------------------------------
    // Screenshot mode

    /// Offers the autosave of a run that did not exit cleanly.
    pub(super) fn restore_bar(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let Some(recovered) = self.recovered.clone() else {
            return;
        };
        let age = recovered
            .session
            .saved_at
            .and_then(|t| {
                let now = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .ok()?
                    .as_secs();
                Some(now.saturating_sub(t))
            })
            .map(|s| match s {
                0..=119 => format!("{s} s ago"),
                120..=7199 => format!("{} min ago", s / 60),
                _ => format!("{} h ago", s / 3600),
            })
            .unwrap_or_else(|| "earlier".to_owned());
        ui.horizontal(|ui| {
            ui.label(
                RichText::new(format!(
                    "mien did not exit cleanly: unsaved work on model {} (autosaved {age}) can be restored.",
                    recovered.session.model
                ))
                .color(Color32::from_rgb(230, 220, 170)),
            );
            if ui.button("Restore").clicked() {
                let label = "restore the autosaved session".to_owned();
                if self.apply_session_file(&ctx, recovered.session.clone(), &label) {
                    self.discard_recovered();
                }
            }
            if ui
                .button("Discard")
                .on_hover_text(format!("Delete {}", recovered.path.display()))
                .clicked()
            {
                self.discard_recovered();
            }
        });
    }

    fn discard_recovered(&mut self) {
        if let Some(r) = self.recovered.take()
            && let Err(e) = std::fs::remove_file(&r.path)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            self.editor.report_error(&anyhow::anyhow!(
                "could not delete {}: {e}",
                r.path.display()
            ));
        }
    }
}

fn mesh_info(ui: &mut egui::Ui, entry: &MeshEntry, id: &str) {
    egui::Grid::new(id)
        .num_columns(2)
        .spacing([12.0, 3.0])
        .striped(true)
        .show(ui, |ui| {
            // Values truncate (full text on hover) so long ones never widen the panel.
            let row = |ui: &mut egui::Ui, k: &str, v: String| {
                ui.label(RichText::new(k).weak());
                ui.add(egui::Label::new(v.as_str()).truncate())
                    .on_hover_text(v);
                ui.end_row();
            };
            row(ui, "Name", entry.name.clone());
            let source = match entry.path() {
                Some(p) => p.display().to_string(),
                None => "built-in".to_owned(),
            };
            row(ui, "Source", source);
            row(ui, "Vertices", format_count(entry.mesh.vertex_count()));
            row(ui, "Triangles", format_count(entry.mesh.triangle_count()));
            if let Some(b) = entry.bounds {
                row(ui, "Size", format_size_mm(b.size()));
            }
            row(ui, "Units", entry.units.describe());
            let mut attrs = Vec::new();
            if entry.mesh.normals.is_some() {
                attrs.push("normals");
            }
            if entry.mesh.uvs.is_some() {
                attrs.push("UVs");
            }
            if entry.mesh.tangents.is_some() {
                attrs.push("tangents");
            }
            if entry.mesh.colors.is_some() {
                attrs.push("colours");
            }
            row(
                ui,
                "Attributes",
                if attrs.is_empty() {
                    "positions only".to_owned()
                } else {
                    attrs.join(", ")
                },
            );
            if entry.path().is_some() {
                row(ui, "Load time", format_duration(entry.load_time));
            }
        });
    for w in &entry.warnings {
        ui.label(
            RichText::new(format!("Warning: {w}"))
                .small()
                .color(Color32::from_rgb(230, 180, 90)),
        );
    }
}

/// Opens what the user typed in the path field.
pub(super) fn typed_path(text: &str) -> PathBuf {
    PathBuf::from(text.trim())
}
