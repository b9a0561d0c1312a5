//! The side panel: its sections in order (File, Model, Faces, Register, Photo, View, Mesh
//! info), the File
//! section (open, save, the typed-path field, units), the View section and the mesh
//! information grid. The Model and Faces sections are drawn by [`crate::ui::panels`].
//!
//! Reads the editor, changes it only through commands.

use std::path::PathBuf;

use egui::{Color32, Key, RichText, Vec2};

use super::{CameraAction, MienApp};
use crate::editor::commands::{Command, MAX_NORMAL_MAP_STRENGTH};
use crate::editor::document::{MeshEntry, Slot, UnitSetting};
use crate::editor::export::ExportKind;
use crate::ui::dialogs::DialogPurpose;
use crate::ui::panels::{PanelOutput, section};
use crate::ui::status::{format_count, format_duration, format_size_mm};

impl MienApp {
    pub(super) fn side_panel(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::ScrollArea::vertical().show(ui, |ui| {
            ui.add_space(4.0);
            section(ui, "File", |ui| self.file_section(ui, &ctx));
            section(ui, "Model", |ui| {
                let mut out = PanelOutput::default();
                let input = crate::ui::panels::model_panel::ModelPanelInput {
                    editor: &self.editor,
                    bundles: &self.files.bundles,
                    opening: self.host.opening(),
                    error: self.panels.model_error.as_deref(),
                    sigma: self.host.options().slider_sigma,
                };
                crate::ui::panels::model_panel::model_panel(
                    ui,
                    &input,
                    &mut self.panels.model_panel,
                    &mut out,
                );
                self.panel_output(&ctx, out);
            });
            if self.editor.model.is_some() {
                section(ui, "Faces", |ui| {
                    let mut out = PanelOutput::default();
                    crate::ui::panels::faces_panel::faces_panel(
                        ui,
                        &self.editor,
                        self.host.current_difference(),
                        &mut self.panels.faces_panel,
                        &mut out,
                    );
                    self.panel_output(&ctx, out);
                });
            }
            section(ui, "Register", |ui| {
                let mut out = PanelOutput::default();
                let progress = self.register.job.as_ref().map(|j| {
                    crate::ui::panels::register_panel::JobView {
                        label: &j.label,
                        progress: j.progress(),
                        cancelling: j.is_cancelling(),
                        elapsed_s: j.started.elapsed().as_secs_f32(),
                    }
                });
                let input = crate::ui::panels::register_panel::RegisterPanelInput {
                    editor: &self.editor,
                    source: self.registration_source(),
                    job: progress,
                    busy: self.registration_busy(),
                };
                crate::ui::panels::register_panel::register_panel(
                    ui,
                    &input,
                    &mut self.register.panel,
                    &mut out,
                );
                self.panel_output(&ctx, out);
            });
            section(ui, "Photo", |ui| {
                let mut out = PanelOutput::default();
                let job =
                    self.photo
                        .job
                        .as_ref()
                        .map(|j| crate::ui::panels::photo_panel::PhotoJobView {
                            label: &j.label,
                            progress: j.progress(),
                            cancelling: j.is_cancelling(),
                        });
                let input = crate::ui::panels::photo_panel::PhotoPanelInput {
                    editor: &self.editor,
                    job,
                    last: self.photo.last.as_ref(),
                };
                crate::ui::panels::photo_panel::photo_panel(
                    ui,
                    &input,
                    &mut self.photo.textures,
                    &mut out,
                );
                self.panel_output(&ctx, out);
            });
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
        let dialog_open = self.files.dialog.is_some();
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
        if self.files.dialog_unavailable {
            let what = match self.files.path_purpose {
                DialogPurpose::Open(_) => "to open",
                DialogPurpose::OpenBundle => "of a bundle folder",
                DialogPurpose::SaveSession => "to save the session to",
                DialogPurpose::Export(_) | DialogPurpose::ExportSequenceGlb => "to export to",
                DialogPurpose::OpenScanFolder => "of a folder of scan frames",
                DialogPurpose::OpenImage => "of a face photo",
            };
            ui.horizontal(|ui| {
                ui.label(
                    RichText::new(format!(
                        "No file dialog is available here — type a path {what}:"
                    ))
                    .small()
                    .color(Color32::from_rgb(230, 180, 90)),
                );
                if !matches!(self.files.path_purpose, DialogPurpose::Open(Slot::Primary))
                    && ui
                        .small_button("×")
                        .on_hover_text("Back to opening files")
                        .clicked()
                {
                    self.files.path_purpose = DialogPurpose::Open(Slot::Primary);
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
                let can_open = !self.files.path_text.trim().is_empty();
                let purpose = if self.files.dialog_unavailable {
                    self.files.path_purpose
                } else {
                    DialogPurpose::Open(Slot::Primary)
                };
                let (button, hint) = match purpose {
                    DialogPurpose::Open(_) => ("Open", "/path/to/mesh.ply or .mien.json"),
                    DialogPurpose::OpenBundle => ("Open", "/path/to/assets/models/<id>"),
                    DialogPurpose::SaveSession => ("Save", "/path/to/face.mien.json"),
                    DialogPurpose::Export(ExportKind::Glb) => ("Export", "/path/to/face.glb"),
                    DialogPurpose::Export(ExportKind::Obj) => ("Export", "/path/to/face.obj"),
                    DialogPurpose::OpenScanFolder => ("Open", "/path/to/scan/frames/"),
                    DialogPurpose::OpenImage => ("Open", "/path/to/photo.jpg"),
                    DialogPurpose::ExportSequenceGlb => ("Export", "/path/to/registration.glb"),
                };
                let clicked = ui
                    .add_enabled(can_open, egui::Button::new(button))
                    .on_hover_text(format!("{button} the typed path"))
                    .clicked();
                let field = egui::TextEdit::singleline(&mut self.files.path_text)
                    .hint_text(hint)
                    .desired_width(ui.available_width());
                let response = ui.add(field);
                if self.files.path_field_focus {
                    response.request_focus();
                    self.files.path_field_focus = false;
                }
                let enter = response.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
                if (enter || clicked) && can_open {
                    let path = typed_path(&self.files.path_text);
                    if !matches!(purpose, DialogPurpose::Open(_)) {
                        // Done with the stand-in for the missing dialog.
                        self.files.dialog_unavailable = false;
                        self.files.path_purpose = DialogPurpose::Open(Slot::Primary);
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
            let enabled = self.views.viewport.is_some();
            for action in CameraAction::ALL {
                // "Frame all", "Front", "Side".
                let label = match action {
                    CameraAction::FrameAll => action.menu_label(),
                    _ => action.button_label(),
                };
                if ui
                    .add_enabled(enabled, egui::Button::new(label))
                    .on_hover_text(action.key())
                    .clicked()
                {
                    self.camera_action(action);
                }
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
        self.normal_map_row(ui, ctx);
        ui.add_space(2.0);
        ui.label(
            RichText::new("Left drag: orbit · Right/middle or Shift+left: pan · Wheel: zoom")
                .small()
                .weak(),
        );
    }
}

impl MienApp {
    /// "Normal map" on/off and its strength (0–2; one undo step per drag).
    fn normal_map_row(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        let has_map = self
            .editor
            .model
            .as_ref()
            .is_some_and(|m| m.faces.iter().any(|f| f.normal_map.is_some()));
        let view = &self.editor.view;
        let (mut on, mut strength) = (view.normal_map, view.normal_map_strength);
        let mut end_merge = false;
        let command = ui
            .horizontal(|ui| {
                let toggled = ui
                    .checkbox(&mut on, "Normal map")
                    .on_hover_text("N — draw the faces' normal maps (a photo's detail)")
                    .changed();
                let slider = ui
                    .add_enabled(
                        on,
                        egui::Slider::new(&mut strength, 0.0..=MAX_NORMAL_MAP_STRENGTH)
                            .fixed_decimals(2),
                    )
                    .on_hover_text("Strength: 0 flat, 1 as baked (also the exported GLB's)");
                end_merge = slider.drag_stopped();
                (toggled || slider.changed()).then(|| Command::SetNormalMapView {
                    enabled: on,
                    strength,
                    merge: slider.dragged().then(|| "normal map strength".to_owned()),
                })
            })
            .inner;
        if !has_map {
            ui.label(
                RichText::new("No face has a normal map yet: drop a face photo")
                    .small()
                    .weak(),
            );
        }
        if let Some(command) = command {
            self.command(ctx, command);
        }
        if end_merge {
            self.editor.end_merge();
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
