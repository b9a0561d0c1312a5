//! The Register section of the side panel: what will be registered (the scan in the
//! viewport, or an opened folder of frames) and how, the running job's progress with
//! per-frame status and Cancel, the result's summary, the view toggles (registration
//! over the scan, scan-distance heatmap, scan, wireframe), the timeline of a sequence,
//! *Use as face A/B* and the exports.
//!
//! Reads the editor; returns commands and requests in a [`PanelOutput`].

use std::path::PathBuf;
use std::time::Instant;

use egui::{Color32, RichText};
use mien_register::{FrameStatus, Method};

use crate::editor::commands::{Command, Editor};
use crate::editor::faces::face_label;
use crate::editor::registration::median_scan_distance_mm;
use crate::editor::registration_job::JobProgress;
use crate::ui::panels::{PanelOutput, PanelRequest, hint, warn_color};

/// State of the section between frames.
#[derive(Debug, Clone)]
pub struct RegisterPanelState {
    pub method: Method,
    /// "Use as face" also takes the frame's expression (else only the identity).
    pub with_expression: bool,
    /// Playback rate of the timeline, frames per second.
    pub fps: f32,
    /// While playing: when playback started and from which frame.
    pub playing: Option<(Instant, usize)>,
}

impl Default for RegisterPanelState {
    fn default() -> Self {
        Self {
            method: Method::Full,
            with_expression: true,
            fps: 30.0,
            playing: None,
        }
    }
}

/// A running registration as the panel shows it.
pub struct JobView<'a> {
    pub label: &'a str,
    pub progress: JobProgress,
    pub cancelling: bool,
    pub elapsed_s: f32,
}

/// What the section reads.
pub struct RegisterPanelInput<'a> {
    pub editor: &'a Editor,
    /// What Register would register (one scan or a sequence's frames).
    pub source: Option<Vec<PathBuf>>,
    pub job: Option<JobView<'a>>,
    /// Another background task of the tool is running (reading, exporting).
    pub busy: bool,
}

/// What each method does, for its tooltip.
fn method_help(m: Method) -> &'static str {
    match m {
        Method::Full => "One identity for the sequence, DCT-smoothed expressions, final refinement",
        Method::Static => "Every frame on its own (no temporal model)",
        Method::EncoderOnly => "The encoder's codes and rigid ICP only (fast, coarse)",
        Method::NoFinalRefinement => "Full, without the final normal-direction refinement",
    }
}

pub fn register_panel(
    ui: &mut egui::Ui,
    input: &RegisterPanelInput<'_>,
    state: &mut RegisterPanelState,
    out: &mut PanelOutput,
) {
    source_row(ui, input, state, out);
    if let Some(job) = &input.job {
        job_progress(ui, job, out);
    }
    let Some(reg) = &input.editor.registration else {
        hint(
            ui,
            "Open a raw scan (PLY, OBJ, glTF) or a folder of frames, then Register: \
             the model is fitted over it (thesis ch. 4).",
        );
        return;
    };
    ui.add_space(4.0);
    summary(ui, input.editor);
    view_toggles(ui, input.editor, out);
    if reg.frames.len() > 1 {
        timeline(ui, input.editor, state, out);
    }
    use_as_face(ui, input.editor, state, out);
    ui.horizontal(|ui| {
        if ui
            .add_enabled(!input.busy, egui::Button::new("Export sequence GLB…"))
            .on_hover_text(
                "The registered frames as morph targets with a weight animation and the \
                 head motion (opens in Blender and game engines)",
            )
            .clicked()
        {
            out.requests.push(PanelRequest::ExportSequenceGlb);
        }
        if ui
            .button("Close")
            .on_hover_text("Close the registration (undoable)")
            .clicked()
        {
            out.commands.push(Command::SetRegistration(None));
        }
    });
    if let Some(folder) = &reg.folder {
        hint(ui, format!("Saved in {}", folder.display()));
    }
}

fn source_row(
    ui: &mut egui::Ui,
    input: &RegisterPanelInput<'_>,
    state: &mut RegisterPanelState,
    out: &mut PanelOutput,
) {
    let running = input.job.is_some();
    match &input.source {
        Some(scans) if scans.len() > 1 => {
            let dir = scans[0]
                .parent()
                .map(crate::editor::loader::display_name)
                .unwrap_or_default();
            ui.label(format!("Sequence {dir}: {} frames", scans.len()));
        }
        Some(scans) => {
            ui.label(format!(
                "Scan {}",
                scans
                    .first()
                    .map(|p| crate::editor::loader::display_name(p))
                    .unwrap_or_default()
            ));
        }
        None => hint(ui, "No scan file in the viewport."),
    }
    ui.horizontal(|ui| {
        let can = !running && input.source.is_some();
        if ui
            .add_enabled(can, egui::Button::new(RichText::new("Register").strong()))
            .on_hover_text("Fit the model over the scan (or every frame of the sequence)")
            .on_disabled_hover_text(if running {
                "A registration is running"
            } else {
                "Open a scan file or a folder of frames first"
            })
            .clicked()
            && let Some(scans) = &input.source
        {
            out.requests
                .push(PanelRequest::StartRegistration(scans.clone()));
        }
        if ui
            .add_enabled(!running, egui::Button::new("Folder…"))
            .on_hover_text(
                "Open a folder of scan frames (a sequence, in file-name order) or a \
                 registration's output folder",
            )
            .clicked()
        {
            out.requests.push(PanelRequest::PickScanFolder);
        }
        egui::ComboBox::from_id_salt("register_method")
            .selected_text(state.method.name())
            .width(80.0)
            .show_ui(ui, |ui| {
                for m in Method::ALL {
                    ui.selectable_value(&mut state.method, m, m.name())
                        .on_hover_text(method_help(m));
                }
            })
            .response
            .on_hover_text("Registration method");
    });
}

fn job_progress(ui: &mut egui::Ui, job: &JobView<'_>, out: &mut PanelOutput) {
    let p = &job.progress;
    ui.add(
        egui::ProgressBar::new(p.fraction)
            .show_percentage()
            .text(format!("{} · {:.0} s", job.label, job.elapsed_s)),
    );
    if !p.message.is_empty() {
        hint(ui, p.message.clone());
    }
    let done = p.frames.iter().filter(|m| !m.is_empty()).count();
    let failed: Vec<&String> = p.frames.iter().filter(|m| m.contains("failed")).collect();
    if p.frames.len() > 1 {
        hint(
            ui,
            format!(
                "{done}/{} frames reported, {} failed so far",
                p.frames.len(),
                failed.len()
            ),
        );
    }
    for m in failed.iter().take(3) {
        ui.label(RichText::new(*m).small().color(warn_color()));
    }
    if ui
        .add_enabled(!job.cancelling, egui::Button::new("Cancel"))
        .on_hover_text("Stop the registration; nothing changes in the open work")
        .clicked()
    {
        out.requests.push(PanelRequest::CancelRegistration);
    }
}

fn summary(ui: &mut egui::Ui, editor: &Editor) {
    let Some(reg) = &editor.registration else {
        return;
    };
    let t = editor
        .registration_frame
        .min(reg.frames.len().saturating_sub(1));
    let Some(frame) = reg.result(t) else {
        return;
    };
    let total: f64 = reg.source.frames.iter().map(|f| f.seconds).sum();
    egui::Grid::new("registration_summary")
        .num_columns(2)
        .spacing([10.0, 2.0])
        .show(ui, |ui| {
            ui.label("Model");
            ui.label(format!("{} ({})", reg.bundle_id, reg.method.name()));
            ui.end_row();
            ui.label("Frames");
            ui.label(format!(
                "{} ({} interpolated)",
                reg.frames.len(),
                reg.interpolated_count()
            ));
            ui.end_row();
            ui.label("Scan distance");
            ui.label(match reg.median_scan_distance_mm() {
                Some(d) => format!("median {d:.2} mm"),
                None => "–".to_owned(),
            });
            ui.end_row();
            ui.label("Time per frame");
            ui.label(format!("{:.2} s", total / reg.frames.len().max(1) as f64));
            ui.end_row();
            ui.label("This frame");
            let status = match frame.quality.status {
                FrameStatus::Ok => RichText::new(format!(
                    "{} · {}",
                    frame.name,
                    median_scan_distance_mm(frame)
                        .map_or("–".to_owned(), |d| format!("{d:.2} mm"))
                )),
                FrameStatus::Interpolated => {
                    RichText::new(format!("{} · interpolated", frame.name)).color(warn_color())
                }
            };
            ui.label(status)
                .on_hover_text(frame.quality.failure.clone().unwrap_or_default());
            ui.end_row();
        });
}

fn view_toggles(ui: &mut egui::Ui, editor: &Editor, out: &mut PanelOutput) {
    let view = &editor.view;
    ui.horizontal_wrapped(|ui| {
        let mut shown = view.show_registration;
        if ui
            .checkbox(&mut shown, "Over the scan")
            .on_hover_text("Draw the registration over its scan in the viewport")
            .changed()
        {
            out.commands.push(Command::SetShowRegistration(shown));
            if shown && editor.primary_is_model() {
                // Back from the model faces: show the registration's scan again.
                if let Some(scan) = editor
                    .registration
                    .as_ref()
                    .and_then(|r| r.frames.first())
                    .and_then(|f| f.scan.clone())
                {
                    out.commands.push(Command::ReplaceMesh {
                        slot: crate::editor::document::Slot::Primary,
                        entry: Some(scan),
                    });
                }
            }
        }
        let mut heat = view.registration_heatmap;
        if ui
            .checkbox(&mut heat, "Heatmap")
            .on_hover_text("Colour the registration by its distance to the scan (mm)")
            .changed()
        {
            out.commands.push(Command::SetRegistrationHeatmap(heat));
        }
        let mut scan = view.show_overlay;
        if ui
            .checkbox(&mut scan, "Scan")
            .on_hover_text("Show the scan translucently over the registration (O)")
            .changed()
        {
            out.commands.push(Command::SetShowOverlay(scan));
        }
        let mut wire = view.wireframe;
        if ui
            .checkbox(&mut wire, "Wireframe")
            .on_hover_text("The registration's template topology (W)")
            .changed()
        {
            out.commands.push(Command::SetWireframe(wire));
        }
    });
}

fn timeline(
    ui: &mut egui::Ui,
    editor: &Editor,
    state: &mut RegisterPanelState,
    out: &mut PanelOutput,
) {
    let Some(reg) = &editor.registration else {
        return;
    };
    let last = reg.frames.len() - 1;
    let mut t = editor.registration_frame.min(last);
    ui.horizontal(|ui| {
        let playing = state.playing.is_some();
        if ui
            .button(if playing { "⏸" } else { "▶" })
            .on_hover_text(if playing { "Pause" } else { "Play" })
            .clicked()
        {
            state.playing = if playing {
                None
            } else {
                Some((Instant::now(), t))
            };
        }
        let slider = ui.add(
            egui::Slider::new(&mut t, 0..=last)
                .custom_formatter(|v, _| format!("{}", v as usize + 1))
                .text(format!("/ {}", last + 1)),
        );
        if slider.changed() {
            state.playing = None;
            out.commands.push(Command::SetRegistrationFrame(t));
        }
    });
    ui.horizontal(|ui| {
        ui.label("fps");
        ui.add(
            egui::DragValue::new(&mut state.fps)
                .range(1.0..=120.0)
                .speed(0.5),
        );
        // Interpolated frames, so they can be found on the timeline.
        let bad: Vec<String> = reg
            .source
            .frames
            .iter()
            .enumerate()
            .filter(|(_, f)| f.quality.status == FrameStatus::Interpolated)
            .map(|(i, _)| (i + 1).to_string())
            .collect();
        if !bad.is_empty() {
            ui.label(
                RichText::new(format!("interpolated: {}", bad.join(", ")))
                    .small()
                    .color(warn_color()),
            );
        }
    });
}

fn use_as_face(
    ui: &mut egui::Ui,
    editor: &Editor,
    state: &mut RegisterPanelState,
    out: &mut PanelOutput,
) {
    let Some(model) = &editor.model else {
        hint(ui, "Open the ict-mae model to edit the scanned face.");
        return;
    };
    let reg_model = editor.registration.as_ref().map(|r| r.bundle_id.clone());
    let fits = reg_model.as_deref() == Some(model.info.id.as_str());
    ui.horizontal(|ui| {
        for face in 0..model.faces.len() {
            let response = ui
                .add_enabled(
                    fits,
                    egui::Button::new(format!("Use as face {}", face_label(face))),
                )
                .on_hover_text(
                    "Put the registered identity (and expression) of this frame into the face \
                     slot; the scan's detail follows every later edit",
                )
                .on_disabled_hover_text(format!(
                    "The registration is in model {}; open it in the Model section",
                    reg_model.as_deref().unwrap_or("?")
                ));
            if response.clicked() {
                match editor.use_registration(face, state.with_expression) {
                    Ok(command) => {
                        out.commands.push(command);
                        out.commands.push(Command::SetActiveFace(face));
                    }
                    Err(e) => out.errors.push(e),
                }
            }
        }
    });
    ui.checkbox(&mut state.with_expression, "with the frame's expression")
        .on_hover_text("Off: only the identity; the face keeps its expression");
    if let Some(d) = model.faces.iter().find_map(|f| f.detail.as_ref()) {
        ui.label(
            RichText::new(format!(
                "Detail layer: {} (up to {:.2} mm)",
                d.name,
                d.max_abs_mm()
            ))
            .small()
            .color(Color32::from_gray(170)),
        );
    }
}
