//! The Faces panel: how the face slots are shown (side by side, overlaid, active only),
//! the per-vertex difference heatmap, expression/viseme transfer between the slots
//! (replace or add, thesis §5.4.7) and interpolation/extrapolation between two captured
//! codes (Fig. 5.8).
//!
//! Reads the editor and returns commands; must not mutate it.

use egui::RichText;
use mien_model::Codes;

use super::{PanelOutput, hint, warn_color};
use crate::editor::commands::{Command, Editor};
use crate::editor::faces::{FaceLayout, ModelState, face_label};
use crate::editor::interpolation::{Endpoint, Endpoints, T_RANGE};
use crate::editor::transfer::{
    AddReference, TransferMode, TransferOptions, default_transfer_factors,
};
use crate::model::host::Difference;

/// Widget state of the Faces panel.
#[derive(Debug, Clone, PartialEq)]
pub struct FacesPanelState {
    pub from: usize,
    pub to: usize,
    /// Transfer options; `factors` is filled with the model's defaults on first use.
    pub transfer: TransferOptions,
    /// Id of the model the factor choice was made for.
    pub transfer_model: Option<String>,
    pub a: Endpoint,
    pub b: Endpoint,
    pub t: f32,
    /// End points captured from `a` and `b`.
    pub captured: Option<Endpoints>,
    /// The face and code the last interpolation step wrote (while the face still has
    /// it, moving `t` again continues from the same end points).
    pub last_written: Option<(usize, Codes)>,
}

impl Default for FacesPanelState {
    fn default() -> Self {
        Self {
            from: 0,
            to: 1,
            transfer: TransferOptions::default(),
            transfer_model: None,
            a: Endpoint::Face(0),
            b: Endpoint::Face(1),
            t: 0.5,
            captured: None,
            last_written: None,
        }
    }
}

impl FacesPanelState {
    /// The codes an end point stands for now.
    pub fn resolve(&self, endpoint: &Endpoint, model: &ModelState) -> Option<Codes> {
        match endpoint {
            Endpoint::Face(i) => model.face(*i).map(|f| f.codes.clone()),
            Endpoint::Stored(i) => model
                .stored
                .get(*i)
                .map(|s| s.codes.clone())
                .filter(|c| c.space() == model.codes_space()),
            Endpoint::PriorMean => Some(model.codes_space().prior_mean()),
        }
    }

    fn endpoint_label(endpoint: &Endpoint, model: &ModelState) -> String {
        match endpoint {
            Endpoint::Face(i) => format!("face {}", face_label(*i)),
            Endpoint::Stored(i) => model
                .stored
                .get(*i)
                .map_or_else(|| "stored code".to_owned(), |s| s.name.clone()),
            Endpoint::PriorMean => "prior mean".to_owned(),
        }
    }

    /// Whether the captured end points no longer stand for what `a` and `b` name: a
    /// face was edited since (other than by the interpolation itself).
    pub fn stale(&self, model: &ModelState) -> bool {
        let Some(captured) = &self.captured else {
            return true;
        };
        let continuing = self
            .last_written
            .as_ref()
            .is_some_and(|(face, codes)| *face == model.active && codes == model.active_codes());
        [(&self.a, &captured.a), (&self.b, &captured.b)]
            .into_iter()
            .any(|(endpoint, codes)| match endpoint {
                // The face being written: its captured value is the start of the drag, so
                // it may differ while it still holds what the interpolation wrote.
                Endpoint::Face(i) if *i == model.active => {
                    !continuing && model.active_codes() != codes
                }
                other => self.resolve(other, model).as_ref() != Some(codes),
            })
    }

    /// Captures the end points from the current codes.
    pub fn capture(&mut self, model: &ModelState) -> bool {
        self.last_written = None;
        self.captured = match (self.resolve(&self.a, model), self.resolve(&self.b, model)) {
            (Some(a), Some(b)) => Some(Endpoints { a, b }),
            _ => None,
        };
        self.captured.is_some()
    }
}

/// Draws the panel. `difference` is the current A/B difference, if computed.
pub fn faces_panel(
    ui: &mut egui::Ui,
    editor: &Editor,
    difference: Option<&Difference>,
    state: &mut FacesPanelState,
    out: &mut PanelOutput,
) {
    let Some(model) = &editor.model else {
        hint(ui, "Open a model to compare and edit faces.");
        return;
    };
    // A new model: other factors, stale captures.
    if state.transfer_model.as_deref() != Some(model.info.id.as_str()) {
        state.transfer.factors = default_transfer_factors(model.active_codes());
        state.transfer_model = Some(model.info.id.clone());
        state.captured = None;
    }

    // Layout and heatmap.
    ui.horizontal(|ui| {
        ui.label("Show");
        let mut layout = editor.view.layout;
        egui::ComboBox::from_id_salt("face_layout")
            .selected_text(layout.label())
            .width(130.0)
            .show_ui(ui, |ui| {
                for l in FaceLayout::ALL {
                    ui.selectable_value(&mut layout, l, l.label());
                }
            });
        if layout != editor.view.layout {
            out.commands.push(Command::SetLayout(layout));
        }
    });
    let mut heat = editor.view.show_difference;
    if ui
        .checkbox(&mut heat, "Difference heatmap (mm)")
        .on_hover_text("Colour the faces by the distance between A and B at each vertex")
        .changed()
    {
        out.commands.push(Command::SetShowDifference(heat));
    }
    if let Some(d) = difference {
        hint(
            ui,
            format!(
                "A ↔ B: max {:.2} mm, mean {:.2} mm over {} vertices",
                d.max_mm,
                d.mean_mm,
                d.values.len()
            ),
        );
    }
    detail_layers(ui, model, out);
    ui.add_space(4.0);
    transfer_ui(ui, model, state, out);
    ui.add_space(4.0);
    interpolation_ui(ui, model, state, out);
}

/// The faces' detail layers (a registered scan's refinement) with a Remove button each.
fn detail_layers(
    ui: &mut egui::Ui,
    model: &crate::editor::faces::ModelState,
    out: &mut PanelOutput,
) {
    for (face, f) in model.faces.iter().enumerate() {
        let Some(d) = &f.detail else { continue };
        ui.horizontal(|ui| {
            ui.label(
                RichText::new(format!(
                    "Face {} detail: {} (±{:.1} mm)",
                    face_label(face),
                    d.name,
                    d.max_abs_mm()
                ))
                .small(),
            )
            .on_hover_text(
                "Scan detail along the normals, kept through every expression edit and \
                 exported with the rig",
            );
            if ui
                .small_button("Remove")
                .on_hover_text("Remove the detail layer (undoable)")
                .clicked()
            {
                out.commands
                    .push(Command::SetFaceDetail { face, detail: None });
            }
        });
    }
}

fn face_combo(ui: &mut egui::Ui, id: &str, value: &mut usize, count: usize) {
    egui::ComboBox::from_id_salt(id)
        .selected_text(face_label(*value))
        .width(40.0)
        .show_ui(ui, |ui| {
            for i in 0..count {
                ui.selectable_value(value, i, face_label(i));
            }
        });
}

fn transfer_ui(
    ui: &mut egui::Ui,
    model: &ModelState,
    state: &mut FacesPanelState,
    out: &mut PanelOutput,
) {
    ui.label(RichText::new("Transfer").strong());
    let count = model.faces.len();
    ui.horizontal(|ui| {
        ui.label("from");
        face_combo(ui, "transfer_from", &mut state.from, count);
        ui.label("to");
        face_combo(ui, "transfer_to", &mut state.to, count);
        if ui
            .small_button("⇄")
            .on_hover_text("Swap source and target")
            .clicked()
        {
            std::mem::swap(&mut state.from, &mut state.to);
        }
    });
    let target = model.face(state.to);
    ui.horizontal_wrapped(|ui| {
        for f in model.codes_space().factors() {
            let mut on = state.transfer.factors.contains(&f.name);
            let locked = target.is_some_and(|t| t.is_locked(&f.name));
            let text = if locked {
                format!("{} (locked)", f.name)
            } else {
                f.name.clone()
            };
            if ui.checkbox(&mut on, text).changed() {
                if on {
                    state.transfer.factors.push(f.name.clone());
                } else {
                    state.transfer.factors.retain(|n| n != &f.name);
                }
            }
        }
    });
    ui.horizontal(|ui| {
        for mode in [TransferMode::Replace, TransferMode::Add] {
            ui.radio_value(&mut state.transfer.mode, mode, mode.label())
                .on_hover_text(match mode {
                    TransferMode::Replace => "target = source",
                    TransferMode::Add => "target + w · (source − reference)",
                });
        }
    });
    if state.transfer.mode == TransferMode::Add {
        ui.add(
            egui::Slider::new(&mut state.transfer.weight, 0.0..=2.0)
                .text("weight w")
                .fixed_decimals(2),
        );
        let has_neutral = model.info.presets.iter().any(|p| p.name == "neutral");
        ui.horizontal(|ui| {
            ui.label("reference");
            ui.radio_value(
                &mut state.transfer.reference,
                AddReference::PriorMean,
                "prior mean",
            );
            ui.add_enabled_ui(has_neutral, |ui| {
                ui.radio_value(
                    &mut state.transfer.reference,
                    AddReference::NeutralPreset,
                    "neutral preset",
                )
                .on_disabled_hover_text("The model has no preset named \"neutral\"");
            });
        });
    }
    let ready = state.from != state.to && !state.transfer.factors.is_empty();
    let label = format!(
        "Transfer {} → {}",
        face_label(state.from),
        face_label(state.to)
    );
    if ui
        .add_enabled(ready, egui::Button::new(label))
        .on_disabled_hover_text("Choose two different faces and at least one factor")
        .clicked()
    {
        // Keep the manifest's factor order.
        let mut options = state.transfer.clone();
        options.factors = model
            .codes_space()
            .factors()
            .iter()
            .map(|f| f.name.clone())
            .filter(|n| state.transfer.factors.contains(n))
            .collect();
        out.commands.push(Command::Transfer {
            from: state.from,
            to: state.to,
            options,
        });
    }
    if let Some(t) = target {
        let locked: Vec<&str> = state
            .transfer
            .factors
            .iter()
            .filter(|f| t.is_locked(f))
            .map(String::as_str)
            .collect();
        if !locked.is_empty() {
            ui.label(
                RichText::new(format!(
                    "{} locked in face {}: left as it is",
                    locked.join(", "),
                    face_label(state.to)
                ))
                .small()
                .color(warn_color()),
            );
        }
    }
}

fn interpolation_ui(
    ui: &mut egui::Ui,
    model: &ModelState,
    state: &mut FacesPanelState,
    out: &mut PanelOutput,
) {
    ui.label(RichText::new("Interpolate").strong())
        .on_hover_text("code(t) = (1 − t)·a + t·b; t outside [0, 1] extrapolates");
    let mut choices: Vec<Endpoint> = (0..model.faces.len()).map(Endpoint::Face).collect();
    choices.extend((0..model.stored.len()).map(Endpoint::Stored));
    choices.push(Endpoint::PriorMean);
    let mut changed = false;
    ui.horizontal(|ui| {
        for (id, which) in [("interp_a", 0), ("interp_b", 1)] {
            ui.label(if which == 0 { "a" } else { "b" });
            let current = if which == 0 {
                state.a.clone()
            } else {
                state.b.clone()
            };
            let mut chosen = current.clone();
            egui::ComboBox::from_id_salt(id)
                .selected_text(FacesPanelState::endpoint_label(&current, model))
                .width(80.0)
                .show_ui(ui, |ui| {
                    for c in &choices {
                        ui.selectable_value(
                            &mut chosen,
                            c.clone(),
                            FacesPanelState::endpoint_label(c, model),
                        );
                    }
                });
            if chosen != current {
                changed = true;
                if which == 0 {
                    state.a = chosen;
                } else {
                    state.b = chosen;
                }
            }
        }
    });
    ui.horizontal(|ui| {
        if ui
            .button("Capture")
            .on_hover_text("Take the end points from the current codes")
            .clicked()
        {
            changed = true;
        }
        if ui
            .button("Store code")
            .on_hover_text(format!(
                "Keep the code of face {} as an end point",
                face_label(model.active)
            ))
            .clicked()
        {
            let n = model.stored.len() + 1;
            out.commands.push(Command::StoreCode {
                name: format!("stored {n} ({})", face_label(model.active)),
                codes: model.active_codes().clone(),
            });
        }
    });
    if changed {
        state.capture(model);
    }
    let mut t = state.t;
    let response = ui.add(
        egui::Slider::new(&mut t, T_RANGE)
            .clamping(egui::SliderClamping::Edits)
            .text(format!("t → face {}", face_label(model.active)))
            .fixed_decimals(2),
    );
    if response.drag_stopped() {
        out.end_merge = true;
    }
    let moved = response.changed() && t != state.t;
    state.t = t;
    if moved && state.stale(model) {
        // The faces changed since the end points were taken: take them again.
        state.capture(model);
    }
    if moved && let Some(endpoints) = &state.captured {
        match crate::editor::interpolation::interpolate_unlocked(
            endpoints,
            model.active_codes(),
            &model.active_face().locked,
            t,
        ) {
            Ok(result) => state.last_written = Some((model.active, result)),
            Err(e) => out.errors.push(e),
        }
        out.commands.push(Command::Interpolate {
            face: model.active,
            endpoints: Box::new(endpoints.clone()),
            t,
            merge: Some(format!("{}/interpolate", model.active)),
        });
    }
    let note = if !(0.0..=1.0).contains(&state.t) {
        "extrapolating (t outside [0, 1])"
    } else {
        "t = 0 gives a, t = 1 gives b"
    };
    hint(ui, note);
}
