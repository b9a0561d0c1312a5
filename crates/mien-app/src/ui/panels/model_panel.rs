//! The Model panel: bundle picker (the bundles of `assets/models/` or any bundle
//! folder), the face slot being edited, per factor a collapsible group with a slider for
//! every dimension (numbered, and named above the slider when the manifest gives the
//! factor `component_names`; ±3σ of the prior, reset per slider), reset / randomize / lock per
//! factor, and the presets grouped as the manifest groups them (emotion, viseme, arkit,
//! identity, …) with an intensity. Generic over the manifest's factor list.
//!
//! Reads the editor and returns commands; must not mutate it.

use egui::{Color32, RichText};

use super::{PanelOutput, PanelRequest, hint, warn_color};
use crate::editor::commands::{Command, Editor};
use crate::editor::faces::{ModelState, face_label};
use crate::model::bundles::BundleListing;

/// Widget state of the Model panel (not part of the document).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelPanelState {
    /// Preset intensity (0 = prior mean, 1 = the preset).
    pub intensity: f32,
    /// The preset applied last (the intensity slider re-applies it).
    pub last_preset: Option<String>,
    /// Seed of the next "Randomize".
    pub seed: u64,
}

impl Default for ModelPanelState {
    fn default() -> Self {
        Self {
            intensity: 1.0,
            last_preset: None,
            seed: 1,
        }
    }
}

/// Everything the Model panel shows besides the editor.
#[derive(Debug, Clone, Copy)]
pub struct ModelPanelInput<'a> {
    pub editor: &'a Editor,
    /// The bundles found in the models folder.
    pub bundles: &'a [BundleListing],
    /// Folder of a bundle being opened.
    pub opening: Option<&'a std::path::Path>,
    /// Why the model could not be opened.
    pub error: Option<&'a str>,
    /// Slider range in prior standard deviations.
    pub sigma: f32,
}

/// Order in which preset groups are listed (others follow in manifest order).
const GROUP_ORDER: [&str; 4] = ["emotion", "viseme", "arkit", "identity"];

fn group_title(group: &str) -> String {
    match group {
        "emotion" => "Emotions".to_owned(),
        "viseme" => "Visemes".to_owned(),
        "arkit" => "ARKit units".to_owned(),
        "identity" => "Identity presets".to_owned(),
        other => {
            let mut c = other.chars();
            match c.next() {
                Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
                None => "Other".to_owned(),
            }
        }
    }
}

/// Draws the panel.
pub fn model_panel(
    ui: &mut egui::Ui,
    input: &ModelPanelInput<'_>,
    state: &mut ModelPanelState,
    out: &mut PanelOutput,
) {
    bundle_picker(ui, input, out);
    let Some(model) = &input.editor.model else {
        if input.opening.is_none() {
            match input.error {
                Some(e) => {
                    ui.label(
                        RichText::new(format!("No model: {e}"))
                            .small()
                            .color(Color32::from_rgb(230, 150, 110)),
                    );
                }
                None => hint(ui, "No model open."),
            }
        }
        return;
    };
    if !input.editor.primary_is_model() {
        hint(
            ui,
            "The viewport shows a mesh file; edits apply to the model faces.",
        );
    }
    face_selector(ui, model, out);
    whole_face_buttons(ui, model, state, out);
    ui.add_space(4.0);
    factor_groups(ui, model, input.sigma, state, out);
    ui.add_space(4.0);
    presets(ui, model, state, out);
}

fn bundle_picker(ui: &mut egui::Ui, input: &ModelPanelInput<'_>, out: &mut PanelOutput) {
    let current = input.editor.model.as_ref().map(|m| &m.info);
    let selected_text = match current {
        Some(info) => info.id.clone(),
        None => "none".to_owned(),
    };
    ui.horizontal(|ui| {
        ui.label("Bundle");
        egui::ComboBox::from_id_salt("bundle_picker")
            .selected_text(selected_text)
            .width(150.0)
            .show_ui(ui, |ui| {
                if input.bundles.is_empty() {
                    ui.weak("no bundles found in assets/models");
                }
                for b in input.bundles {
                    let is_current = current.is_some_and(|i| i.dir == b.dir);
                    let response = ui.add_enabled(
                        b.problem.is_none(),
                        egui::Button::selectable(is_current, b.label()),
                    );
                    let factors: Vec<String> =
                        b.factors.iter().map(|(n, d)| format!("{n} {d}")).collect();
                    let response = response
                        .on_hover_text(format!(
                            "{}\nkind: {}\nfactors: {}",
                            b.dir.display(),
                            b.kind,
                            factors.join(", ")
                        ))
                        .on_disabled_hover_text(b.problem.clone().unwrap_or_default());
                    if response.clicked() && !is_current {
                        out.requests.push(PanelRequest::OpenBundle(b.dir.clone()));
                    }
                }
            });
        if ui
            .button("Folder…")
            .on_hover_text("Open a model bundle folder (with a manifest.json)")
            .clicked()
        {
            out.requests.push(PanelRequest::PickBundleFolder);
        }
    });
    if let Some(dir) = input.opening {
        ui.horizontal(|ui| {
            ui.add(egui::Spinner::new().size(14.0));
            ui.label(format!(
                "Opening {}…",
                dir.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| dir.display().to_string())
            ));
        });
    }
    if let Some(info) = current {
        egui::Grid::new("model_info")
            .num_columns(2)
            .spacing([12.0, 2.0])
            .show(ui, |ui| {
                ui.label(RichText::new("Model").weak());
                ui.add(egui::Label::new(info.display_name.as_str()).truncate())
                    .on_hover_text(info.dir.display().to_string());
                ui.end_row();
                ui.label(RichText::new("Decoder").weak());
                // Wrapped, never cut off: "ONNX Runtime (multilinear_autoencoder)".
                ui.add(egui::Label::new(format!("{} ({})", info.backend, info.kind)).wrap());
                ui.end_row();
            });
    }
}

fn face_selector(ui: &mut egui::Ui, model: &ModelState, out: &mut PanelOutput) {
    ui.horizontal(|ui| {
        ui.label("Editing face");
        for i in 0..model.faces.len() {
            if ui
                .selectable_label(model.active == i, RichText::new(face_label(i)).strong())
                .on_hover_text(format!("Edit face {} (or click its view)", face_label(i)))
                .clicked()
            {
                out.commands.push(Command::SetActiveFace(i));
            }
        }
    });
}

/// Reset / randomize every unlocked factor of the active face.
fn whole_face_buttons(
    ui: &mut egui::Ui,
    model: &ModelState,
    state: &mut ModelPanelState,
    out: &mut PanelOutput,
) {
    let face_index = model.active;
    let face = model.active_face();
    ui.horizontal(|ui| {
        if ui
            .button("Reset face")
            .on_hover_text("Every unlocked factor back to the prior mean")
            .clicked()
        {
            let mut c = face.codes.clone();
            let mean = model.codes_space().prior_mean();
            let result = model
                .codes_space()
                .factors()
                .iter()
                .filter(|f| !face.is_locked(&f.name))
                .try_for_each(|f| c.replace_factor(&f.name, &mean));
            match result {
                Ok(()) => out.commands.push(Command::SetFaceCodes {
                    face: face_index,
                    codes: c,
                    label: format!("reset face {}", face_label(face_index)),
                    merge: None,
                }),
                Err(e) => out.errors.push(e.into()),
            }
        }
        if ui
            .button("Randomize face")
            .on_hover_text("Sample every unlocked factor from the prior (within 3 σ)")
            .clicked()
        {
            out.commands.push(Command::Randomize {
                face: face_index,
                factor: None,
                seed: state.seed,
            });
            state.seed = state.seed.wrapping_add(1);
        }
    });
}

fn factor_groups(
    ui: &mut egui::Ui,
    model: &ModelState,
    sigma: f32,
    state: &mut ModelPanelState,
    out: &mut PanelOutput,
) {
    let face_index = model.active;
    let face = model.active_face();
    let codes = &face.codes;
    for (fi, factor) in model.info.space.factors().iter().enumerate() {
        let name = factor.name.as_str();
        let locked = face.is_locked(name);
        let title = format!(
            "{name} ({}){}",
            factor.dim(),
            if locked { "  [locked]" } else { "" }
        );
        egui::CollapsingHeader::new(RichText::new(title).strong())
            .id_salt(("model_factor", &model.info.id, fi))
            // Long factors start closed, except those with named components (ARKit
            // weights): they are the ones edited slider by slider.
            .default_open(
                factor.dim() <= 30
                    || model
                        .info
                        .component_names
                        .get(fi)
                        .is_some_and(Option::is_some),
            )
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    let mut lock = locked;
                    if ui
                        .checkbox(&mut lock, "Lock")
                        .on_hover_text(
                            "Locked factors are untouched by randomize, presets, transfer and \
                             interpolation",
                        )
                        .changed()
                    {
                        out.commands.push(Command::SetLock {
                            face: face_index,
                            factor: name.to_owned(),
                            locked: lock,
                        });
                    }
                    if ui
                        .add_enabled(!locked, egui::Button::new("Reset"))
                        .on_hover_text("Back to the prior mean")
                        .clicked()
                    {
                        let mut c = codes.clone();
                        match c.set_factor(name, &factor.mean) {
                            Ok(()) => out.commands.push(Command::SetFaceCodes {
                                face: face_index,
                                codes: c,
                                label: format!("reset {name} of face {}", face_label(face_index)),
                                merge: None,
                            }),
                            Err(e) => out.errors.push(e.into()),
                        }
                    }
                    if ui
                        .add_enabled(!locked, egui::Button::new("Randomize"))
                        .on_hover_text("A sample of the prior (within 3 σ)")
                        .clicked()
                    {
                        out.commands.push(Command::Randomize {
                            face: face_index,
                            factor: Some(name.to_owned()),
                            seed: state.seed,
                        });
                        state.seed = state.seed.wrapping_add(1);
                    }
                });
                let values = &codes.values()[fi];
                let mut rows = |ui: &mut egui::Ui| {
                    ui.add_enabled_ui(!locked, |ui| {
                        for (k, (&value, (&m, &s))) in values
                            .iter()
                            .zip(factor.mean.iter().zip(&factor.std))
                            .enumerate()
                        {
                            let component = Component {
                                factor: name,
                                index: k,
                                name: model.info.component_name(fi, k),
                            };
                            slider_row(
                                ui,
                                &component,
                                value,
                                (m, s),
                                sigma,
                                face_index,
                                codes,
                                out,
                            );
                        }
                    });
                };
                if factor.dim() > 12 {
                    egui::ScrollArea::vertical()
                        .id_salt(("factor_sliders", &model.info.id, fi))
                        .max_height(260.0)
                        .scroll_bar_visibility(
                            egui::scroll_area::ScrollBarVisibility::AlwaysVisible,
                        )
                        .show(ui, rows);
                    hint(ui, format!("{} sliders: scroll the list", factor.dim()));
                } else {
                    rows(ui);
                }
            });
    }
}

/// One component of a factor, as a slider row names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Component<'a> {
    /// The factor's name.
    pub factor: &'a str,
    /// The component's index in the factor.
    pub index: usize,
    /// The manifest's `component_names` entry, if the factor has them.
    pub name: Option<&'a str>,
}

impl Component<'_> {
    /// What labels the slider: the component's name, or its index.
    pub fn label(&self) -> String {
        match self.name {
            Some(n) => n.to_owned(),
            None => self.index.to_string(),
        }
    }

    /// How tooltips and undo entries call it: "expression 3 (jawOpen)", "identity 3".
    pub fn title(&self) -> String {
        match self.name {
            Some(n) => format!("{} {} ({n})", self.factor, self.index),
            None => format!("{} {}", self.factor, self.index),
        }
    }
}

/// One slider (in σ units of the prior) with its reset button.
#[allow(clippy::too_many_arguments)]
fn slider_row(
    ui: &mut egui::Ui,
    component: &Component<'_>,
    value: f32,
    (mean, std): (f32, f32),
    sigma: f32,
    face: usize,
    codes: &mien_model::Codes,
    out: &mut PanelOutput,
) {
    let (name, k) = (component.factor, component.index);
    let title = component.title();
    const INDEX_WIDTH: f32 = 22.0;
    if component.name.is_some() {
        // A named component gets its name on a line of its own above the slider, so
        // that names of any length leave the slider its full width.
        ui.horizontal(|ui| {
            ui.add_space(INDEX_WIDTH + ui.spacing().item_spacing.x);
            ui.add(egui::Label::new(RichText::new(component.label()).small()).truncate())
                .on_hover_text(&title);
        });
    }
    ui.horizontal(|ui| {
        ui.add_sized(
            [INDEX_WIDTH, ui.spacing().interact_size.y],
            egui::Label::new(RichText::new(format!("{k}")).monospace().weak()),
        )
        .on_hover_text(&title);
        let z_before = (value - mean) / std;
        let mut z = z_before;
        let display = SliderDisplay::new(z, sigma);
        // Index label, value box and reset button take about 120 points; the slider gets
        // the rest, so the row never widens the panel.
        ui.spacing_mut().slider_width = (ui.available_width() - 130.0).max(40.0);
        // Values outside ±σ (presets, random samples) widen the slider's range so the
        // thumb shows where they are, and the value turns the warning colour; they stay
        // as they are until the user moves the slider.
        let response = ui
            .scope(|ui| {
                if display.beyond {
                    ui.visuals_mut().override_text_color = Some(warn_color());
                }
                ui.add(
                    egui::Slider::new(&mut z, display.range.clone())
                        .clamping(egui::SliderClamping::Edits)
                        .suffix(" σ")
                        .fixed_decimals(2),
                )
            })
            .inner;
        if k == 0 {
            let r = response.rect;
            out.first_sliders.push(crate::ui::panels::SliderPlace {
                face,
                factor: name.to_owned(),
                rect: [r.left(), r.top(), r.right(), r.bottom()],
            });
        }
        let response = response.on_hover_text(match display.note(sigma) {
            Some(note) => format!("{title}: {value:.4} ({note})"),
            None => format!("{title}: {value:.4}"),
        });
        if response.changed() && z != z_before {
            let mut c = codes.clone();
            match c.set_component(name, k, mean + z * std) {
                Ok(()) => out.commands.push(Command::SetFaceCodes {
                    face,
                    codes: c,
                    label: format!("{title} of face {}", face_label(face)),
                    merge: Some(format!("{face}/{name}/{k}")),
                }),
                Err(e) => out.errors.push(e.into()),
            }
        }
        if response.drag_stopped() {
            out.end_merge = true;
        }
        let at_mean = value == mean;
        if ui
            .add_enabled(!at_mean, egui::Button::new("↺").small())
            .on_hover_text("Reset this component to the prior mean")
            .clicked()
        {
            let mut c = codes.clone();
            match c.set_component(name, k, mean) {
                Ok(()) => out.commands.push(Command::SetFaceCodes {
                    face,
                    codes: c,
                    label: format!("reset {title} of face {}", face_label(face)),
                    merge: None,
                }),
                Err(e) => out.errors.push(e.into()),
            }
        }
    });
    if let Some(note) = SliderDisplay::new((value - mean) / std, sigma).note(sigma) {
        ui.label(
            RichText::new(format!("    ↑ {note}"))
                .small()
                .color(warn_color()),
        );
    }
}

/// How a code slider shows a value `z` (in prior standard deviations) given its
/// nominal range ±`sigma`: a value beyond the range widens the range to the next whole
/// σ that holds it (so the thumb is where the value is, never pinned at the end) and is
/// flagged, so the panel can say so.
#[derive(Debug, Clone, PartialEq)]
pub struct SliderDisplay {
    /// The range the slider spans.
    pub range: std::ops::RangeInclusive<f32>,
    /// The value lies beyond ±`sigma`.
    pub beyond: bool,
    /// The value, in σ.
    pub z: f32,
}

impl SliderDisplay {
    pub fn new(z: f32, sigma: f32) -> Self {
        let sigma = sigma.abs();
        let beyond = z.is_finite() && z.abs() > sigma;
        let half = if beyond { z.abs().ceil() } else { sigma };
        Self {
            range: -half..=half,
            beyond,
            z,
        }
    }

    /// "−12.42σ: beyond ±3σ of the prior" for a value beyond the range, else `None`.
    pub fn note(&self, sigma: f32) -> Option<String> {
        self.beyond.then(|| {
            let z = format!("{:.2}", self.z).replace('-', "−");
            format!("{z}σ: beyond ±{sigma}σ of the prior")
        })
    }
}

fn presets(
    ui: &mut egui::Ui,
    model: &ModelState,
    state: &mut ModelPanelState,
    out: &mut PanelOutput,
) {
    let presets = &model.info.presets;
    if presets.is_empty() {
        return;
    }
    let face_index = model.active;
    let face = model.active_face();
    let mut groups: Vec<&str> = Vec::new();
    for g in GROUP_ORDER {
        if presets.iter().any(|p| p.group == g) {
            groups.push(g);
        }
    }
    for p in presets {
        if !groups.contains(&p.group.as_str()) {
            groups.push(p.group.as_str());
        }
    }
    ui.label(RichText::new("Presets").strong());
    let mut intensity = state.intensity;
    let response = ui.add(
        egui::Slider::new(&mut intensity, 0.0..=1.5)
            .clamping(egui::SliderClamping::Edits)
            .text("intensity")
            .fixed_decimals(2),
    );
    if response.drag_stopped() {
        out.end_merge = true;
    }
    let intensity_changed = response.changed() && intensity != state.intensity;
    state.intensity = intensity;
    if intensity_changed
        && let Some(name) = &state.last_preset
        && let Some(p) = presets.iter().find(|p| &p.name == name)
        && !face.is_locked(&p.factor)
    {
        out.commands.push(Command::ApplyPreset {
            face: face_index,
            preset: name.clone(),
            intensity,
            merge: Some(format!("{face_index}/preset intensity")),
        });
    }
    for group in groups {
        let members: Vec<&mien_model::Preset> =
            presets.iter().filter(|p| p.group == group).collect();
        egui::CollapsingHeader::new(format!("{} ({})", group_title(group), members.len()))
            .id_salt(("preset_group", &model.info.id, group))
            .default_open(group == "emotion")
            .show(ui, |ui| {
                ui.horizontal_wrapped(|ui| {
                    ui.spacing_mut().item_spacing = egui::vec2(4.0, 4.0);
                    for p in members {
                        let locked = face.is_locked(&p.factor);
                        let selected = state.last_preset.as_deref() == Some(p.name.as_str());
                        let response = ui
                            .add_enabled(
                                !locked,
                                egui::Button::selectable(selected, p.name.as_str()),
                            )
                            .on_hover_text(if p.description.is_empty() {
                                format!("factor {}", p.factor)
                            } else {
                                format!("{} (factor {})", p.description, p.factor)
                            })
                            .on_disabled_hover_text(format!(
                                "{} is locked in face {}",
                                p.factor,
                                face_label(face_index)
                            ));
                        if response.clicked() {
                            state.last_preset = Some(p.name.clone());
                            out.commands.push(Command::ApplyPreset {
                                face: face_index,
                                preset: p.name.clone(),
                                intensity: state.intensity,
                                merge: None,
                            });
                        }
                    }
                });
            });
    }
    if face
        .locked
        .iter()
        .any(|f| presets.iter().any(|p| &p.factor == f))
    {
        ui.label(
            RichText::new("Presets of locked factors are disabled.")
                .small()
                .color(warn_color()),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::{Component, SliderDisplay};

    #[test]
    fn sliders_are_labelled_with_the_component_names_when_there_are_any() {
        let named = Component {
            factor: "expression",
            index: 17,
            name: Some("jawOpen"),
        };
        assert_eq!(named.label(), "jawOpen");
        assert_eq!(named.title(), "expression 17 (jawOpen)");
        let numbered = Component {
            name: None,
            ..named
        };
        assert_eq!(numbered.label(), "17");
        assert_eq!(numbered.title(), "expression 17");
    }

    #[test]
    fn a_value_inside_the_range_keeps_the_range() {
        let d = SliderDisplay::new(1.5, 3.0);
        assert_eq!(d.range, -3.0..=3.0);
        assert!(!d.beyond);
        assert_eq!(d.note(3.0), None);
        assert!(
            !SliderDisplay::new(-3.0, 3.0).beyond,
            "the end itself is in range"
        );
    }

    #[test]
    fn a_value_beyond_the_range_widens_it_and_is_flagged() {
        // The happiness preset's expression 0 of ict-mae.
        let d = SliderDisplay::new(-12.42, 3.0);
        assert!(d.beyond);
        assert_eq!(d.range, -13.0..=13.0);
        assert!(
            d.range.contains(&-12.42),
            "the thumb is at the value, not pinned"
        );
        assert_eq!(
            d.note(3.0).as_deref(),
            Some("−12.42σ: beyond ±3σ of the prior")
        );
        let up = SliderDisplay::new(3.2, 3.0);
        assert_eq!(up.range, -4.0..=4.0);
        assert!(up.beyond);
    }

    #[test]
    fn a_non_finite_value_is_not_called_beyond() {
        assert!(!SliderDisplay::new(f32::NAN, 3.0).beyond);
        assert_eq!(SliderDisplay::new(f32::NAN, 3.0).range, -3.0..=3.0);
    }
}
