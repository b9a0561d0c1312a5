//! Edits as commands: every change to the document or the view settings goes through
//! [`Editor::apply`], which records the inverse so it can be undone and redone.
//!
//! The editor is free of GPU and UI types; work that takes time (reading files) is
//! returned as an [`Effect`] for the app to run in the background, and its result comes
//! back through [`Editor::finish_load`]. What each command does is in `apply`, one
//! function per command; this module holds the commands, the history and the errors.
//!
//! Must not depend on egui or the GPU.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

mod apply;

use mien_model::Codes;

use crate::detail_layer::DetailLayer;
use crate::document::{Document, MeshEntry, Slot, UnitSetting};
pub use crate::faces::ModelState;
use crate::faces::{FaceLayout, FacesState, ModelInfo, face_label};
use crate::interpolation::Endpoints;
use crate::loader::{JobKind, LoadOutcome, LoadRequest, display_name};
use crate::normal_map_layer::NormalMapLayer;
use crate::registration::RegistrationView;
use crate::transfer::TransferOptions;

/// An edit or request.
#[derive(Debug, Clone)]
pub enum Command {
    /// Read a mesh file into a slot (in the background; the replacement is recorded
    /// when it arrives).
    OpenFile {
        path: PathBuf,
        slot: Slot,
    },
    /// Change the length-unit interpretation; rescales the loaded meshes.
    SetUnits(UnitSetting),
    SetWireframe(bool),
    ToggleWireframe,
    SetShowOverlay(bool),
    ToggleOverlay,
    /// Put a mesh into a slot (or empty it).
    ReplaceMesh {
        slot: Slot,
        entry: Option<Arc<MeshEntry>>,
    },
    /// Set the latent codes of the active face slot. Successive commands with the same
    /// `merge` key (one slider drag) form one undo step.
    SetCodes {
        codes: Codes,
        label: String,
        merge: Option<String>,
    },
    /// Set the latent codes of face slot `face` (merging as [`Command::SetCodes`]).
    SetFaceCodes {
        face: usize,
        codes: Codes,
        label: String,
        merge: Option<String>,
    },
    /// Lock or unlock a factor of a face: locked factors are untouched by randomize,
    /// presets, transfer and interpolation.
    SetLock {
        face: usize,
        factor: String,
        locked: bool,
    },
    /// Choose the face slot the Model panel edits (saved in sessions, not an undo step).
    SetActiveFace(usize),
    /// How the face slots are shown.
    SetLayout(FaceLayout),
    /// Colour the faces by their per-vertex distance (mm).
    SetShowDifference(bool),
    /// Transfer factors (expression, viseme, …) from one face to another.
    Transfer {
        from: usize,
        to: usize,
        options: TransferOptions,
    },
    /// Sample the unlocked factors of a face (or only `factor`) from the prior.
    Randomize {
        face: usize,
        factor: Option<String>,
        seed: u64,
    },
    /// Apply a named preset of the model at an intensity (0 = prior mean, 1 = preset).
    ApplyPreset {
        face: usize,
        preset: String,
        intensity: f32,
        merge: Option<String>,
    },
    /// `code = (1 − t) a + t b` into a face (unlocked factors only).
    Interpolate {
        face: usize,
        endpoints: Box<Endpoints>,
        t: f32,
        merge: Option<String>,
    },
    /// Keep `codes` as a stored interpolation end point named `name`.
    StoreCode {
        name: String,
        codes: Codes,
    },
    /// Set or remove the detail layer of face slot `face`.
    SetFaceDetail {
        face: usize,
        detail: Option<Arc<DetailLayer>>,
    },
    /// Set or remove the normal-map layer of face slot `face`.
    SetFaceNormalMap {
        face: usize,
        layer: Option<Arc<NormalMapLayer>>,
    },
    /// Draw the faces' normal maps (`enabled`) at `strength` (0 = flat, 1 = as baked;
    /// clamped to `0..=`[`MAX_NORMAL_MAP_STRENGTH`]); also the strength of the exported
    /// GLB's `normalTexture`. Successive commands with the same `merge` key (one slider
    /// drag) form one undo step.
    SetNormalMapView {
        enabled: bool,
        strength: f32,
        merge: Option<String>,
    },
    /// Normal maps on/off (strength unchanged).
    ToggleNormalMap,
    /// Show a registration (or none) in the Register tool.
    SetRegistration(Option<Arc<RegistrationView>>),
    /// The frame of the registration on the timeline (not an undo step).
    SetRegistrationFrame(usize),
    /// Draw the registration over its scan instead of the document's meshes.
    SetShowRegistration(bool),
    /// Colour the registration by its distance to the scan.
    SetRegistrationHeatmap(bool),
    /// Several commands as one undo step (undone in reverse order).
    Batch {
        label: String,
        commands: Vec<Command>,
    },
    /// Put back the codes, locks and active slot of every face and the stored codes (a
    /// session).
    RestoreFaces {
        state: Box<FacesState>,
        label: String,
    },
}

impl Command {
    /// Short description for the undo/redo menu.
    pub fn describe(&self) -> String {
        match self {
            Command::OpenFile { path, .. } => format!("open {}", display_name(path)),
            Command::SetUnits(u) => format!("units {}", u.label()),
            Command::SetWireframe(on) => format!("wireframe {}", on_off(*on)),
            Command::ToggleWireframe => "toggle wireframe".to_owned(),
            Command::SetShowOverlay(on) => format!("overlay {}", on_off(*on)),
            Command::ToggleOverlay => "toggle overlay".to_owned(),
            Command::ReplaceMesh { slot, entry } => match entry {
                Some(e) => format!("load {} as {}", e.name, slot.label()),
                None => format!("close {}", slot.label()),
            },
            Command::SetCodes { label, .. }
            | Command::SetFaceCodes { label, .. }
            | Command::RestoreFaces { label, .. } => label.clone(),
            Command::StoreCode { name, .. } => format!("store code {name:?}"),
            Command::SetFaceDetail { face, detail } => match detail {
                Some(d) => format!("detail {} on face {}", d.name, face_label(*face)),
                None => format!("remove the detail of face {}", face_label(*face)),
            },
            Command::SetFaceNormalMap { face, layer } => match layer {
                Some(l) => format!("normal map {} on face {}", l.name, face_label(*face)),
                None => format!("remove the normal map of face {}", face_label(*face)),
            },
            Command::SetNormalMapView {
                enabled, strength, ..
            } => format!("normal maps {} (strength {strength:.2})", on_off(*enabled)),
            Command::ToggleNormalMap => "toggle normal maps".to_owned(),
            Command::SetRegistration(r) => match r {
                Some(r) => format!(
                    "registration of {}",
                    r.result(0).map_or("scan", |f| f.name.as_str())
                ),
                None => "close the registration".to_owned(),
            },
            Command::SetRegistrationFrame(t) => format!("registration frame {}", t + 1),
            Command::SetShowRegistration(on) => format!("registration view {}", on_off(*on)),
            Command::SetRegistrationHeatmap(on) => format!("scan-distance heatmap {}", on_off(*on)),
            Command::Batch { label, .. } => label.clone(),
            Command::SetLock {
                face,
                factor,
                locked,
            } => format!(
                "{} {factor} of face {}",
                if *locked { "lock" } else { "unlock" },
                face_label(*face)
            ),
            Command::SetActiveFace(face) => format!("edit face {}", face_label(*face)),
            Command::SetLayout(layout) => format!("layout {}", layout.label()),
            Command::SetShowDifference(on) => format!("difference heatmap {}", on_off(*on)),
            Command::Transfer { from, to, options } => format!(
                "{} {} {} → {}",
                options.mode.label().to_lowercase(),
                options.factors.join(" + "),
                face_label(*from),
                face_label(*to)
            ),
            Command::Randomize { face, factor, .. } => format!(
                "randomize {} of face {}",
                factor.as_deref().unwrap_or("unlocked factors"),
                face_label(*face)
            ),
            Command::ApplyPreset {
                preset, intensity, ..
            } => format!("{preset} {:.0} %", intensity * 100.0),
            Command::Interpolate { face, t, .. } => {
                format!("interpolate face {} (t = {t:.2})", face_label(*face))
            }
        }
    }
}

impl Command {
    /// Whether the command refers to the codes of the open model (such steps are dropped
    /// from the history when another model is opened).
    pub fn touches_model(&self) -> bool {
        matches!(
            self,
            Command::SetCodes { .. }
                | Command::SetFaceCodes { .. }
                | Command::SetLock { .. }
                | Command::Transfer { .. }
                | Command::Randomize { .. }
                | Command::ApplyPreset { .. }
                | Command::Interpolate { .. }
                | Command::StoreCode { .. }
                | Command::RestoreFaces { .. }
                | Command::SetFaceDetail { .. }
                | Command::SetFaceNormalMap { .. }
        ) || matches!(self, Command::Batch { commands, .. } if commands.iter().any(Command::touches_model))
    }
}

fn on_off(on: bool) -> &'static str {
    if on { "on" } else { "off" }
}

/// View settings that are part of the editing state (undoable).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSettings {
    pub wireframe: bool,
    pub show_overlay: bool,
    pub overlay_opacity: f32,
    /// How the model's face slots are shown.
    pub layout: FaceLayout,
    /// Colour the faces by their per-vertex distance.
    pub show_difference: bool,
    /// Draw the registration (when there is one) over its scan.
    pub show_registration: bool,
    /// Colour the registration by its distance to the scan.
    pub registration_heatmap: bool,
    /// Draw the faces' normal maps (and export the active face's with the rig GLB).
    pub normal_map: bool,
    /// Strength of the normal maps, `0..=`[`MAX_NORMAL_MAP_STRENGTH`] (0 = flat, 1 = as
    /// baked): `mien_render::SceneStyle::normal_map_strength` and the GLB's
    /// `normalTexture.scale`.
    pub normal_map_strength: f32,
}

/// Largest normal-map strength the view accepts.
pub const MAX_NORMAL_MAP_STRENGTH: f32 = 2.0;

impl Default for ViewSettings {
    fn default() -> Self {
        Self {
            wireframe: false,
            show_overlay: true,
            overlay_opacity: 0.5,
            layout: FaceLayout::SideBySide,
            show_difference: false,
            show_registration: true,
            registration_heatmap: true,
            normal_map: true,
            normal_map_strength: 1.0,
        }
    }
}

/// Work the app must do after applying a command.
#[derive(Debug, Clone)]
pub enum Effect {
    /// Run this request in the background and feed the outcome to
    /// [`Editor::finish_load`].
    StartLoad(LoadRequest),
    /// The mesh in this slot changed (new entry or emptied).
    MeshChanged(Slot),
    /// The codes of a face slot changed: evaluate them in the background.
    DecodeFace { face: usize, codes: Codes },
}

/// An error to show to the user.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorReport {
    pub id: u64,
    /// The outermost context, e.g. "Could not open scan.ply".
    pub title: String,
    /// The full chain, outermost first.
    pub chain: Vec<String>,
}

impl ErrorReport {
    /// The chain on one line: "Could not open scan.ply: PLY parse error: ...".
    pub fn message(&self) -> String {
        self.chain.join(": ")
    }
}

/// The editing state: document, view settings, history and pending background work.
#[derive(Debug, Default)]
pub struct Editor {
    pub document: Document,
    pub view: ViewSettings,
    /// Unit setting used for new loads, shown in the units combo box.
    pub units: UnitSetting,
    /// Errors not yet dismissed, oldest first.
    pub errors: Vec<ErrorReport>,
    /// The open model, if any.
    pub model: Option<ModelState>,
    /// The registration of the Register tool, if any.
    pub registration: Option<Arc<RegistrationView>>,
    /// Its frame on the timeline.
    pub registration_frame: usize,
    /// Bumped by every change of the editing state (history steps, undo/redo, active
    /// slot, a new model): autosave writes when it moves.
    pub revision: u64,
    /// The latest informational message (shown in the status bar).
    pub notice: Option<String>,
    /// Merge key of the last recorded step (see [`Command::SetCodes`]).
    last_merge: Option<String>,
    undo: Vec<Command>,
    redo: Vec<Command>,
    pending: HashMap<u64, PendingJob>,
    next_job_id: u64,
    next_error_id: u64,
}

#[derive(Debug, Clone)]
struct PendingJob {
    slot: Slot,
    kind: JobKind,
    /// Whether the replacement is a new history step (open file) or the consequence
    /// of a command already recorded (set units).
    record: bool,
}

impl Editor {
    pub fn new(document: Document, units: UnitSetting) -> Self {
        Self {
            document,
            units,
            ..Default::default()
        }
    }

    /// Applies a command as a new history step (clears the redo stack when it changes
    /// something).
    pub fn apply(&mut self, command: Command) -> Vec<Effect> {
        let merge = match &command {
            Command::SetCodes { merge, .. }
            | Command::SetFaceCodes { merge, .. }
            | Command::ApplyPreset { merge, .. }
            | Command::Interpolate { merge, .. }
            | Command::SetNormalMapView { merge, .. } => merge.clone(),
            _ => None,
        };
        if let Command::SetActiveFace(face) = command {
            self.set_active_face(face);
            return Vec::new();
        }
        if let Command::SetRegistrationFrame(t) = command {
            self.set_registration_frame(t);
            return Vec::new();
        }
        let (effects, inverse) = self.apply_inner(command);
        if let Some(inverse) = inverse {
            self.revision += 1;
            let merged = merge.is_some() && merge == self.last_merge && !self.undo.is_empty();
            // A continued drag keeps the inverse recorded at its start.
            if !merged {
                self.undo.push(inverse);
            }
            self.redo.clear();
            self.last_merge = merge;
        }
        effects
    }

    /// Ends the current merge (a slider drag finished): the next change is a new step.
    pub fn end_merge(&mut self) {
        self.last_merge = None;
    }

    /// Installs an opened model (not an undoable step): every face slot starts at
    /// `codes`; slot 0 is shown by `entry` (slot 0's mesh id).
    pub fn set_model(&mut self, info: Arc<ModelInfo>, codes: Codes, entry_id: u64) {
        let mut entry = crate::document::default_face_entry();
        entry.id = entry_id;
        self.install_model(ModelState::new(info, codes, Arc::new(entry)));
    }

    /// Installs a model with its face slots. When another model was open, the history is
    /// cleared (its steps refer to the other model's codes).
    pub fn install_model(&mut self, model: ModelState) {
        let replaces_other = self
            .model
            .as_ref()
            .is_some_and(|m| m.info.space != model.info.space || m.info.dir != model.info.dir);
        if replaces_other {
            self.undo.retain(|c| !c.touches_model());
            self.redo.retain(|c| !c.touches_model());
        }
        self.last_merge = None;
        self.model = Some(model);
        self.revision += 1;
    }

    /// Whether the primary slot shows the model.
    pub fn primary_is_model(&self) -> bool {
        match (&self.model, &self.document.primary) {
            (Some(m), Some(e)) => m.entry_id() == e.id,
            _ => false,
        }
    }

    /// Makes `face` the slot the Model panel edits (not an undo step).
    pub fn set_active_face(&mut self, face: usize) {
        if let Some(m) = &mut self.model
            && face < m.faces.len()
            && m.active != face
        {
            m.active = face;
            self.last_merge = None;
            self.revision += 1;
        }
    }

    /// Moves the registration's timeline to frame `t` (clamped; not an undo step).
    pub fn set_registration_frame(&mut self, t: usize) {
        let Some(r) = &self.registration else {
            return;
        };
        let t = t.min(r.frames.len().saturating_sub(1));
        if t != self.registration_frame {
            self.registration_frame = t;
            self.revision += 1;
        }
    }

    /// The command of "Use as face X": the registration's identity (and, with
    /// `with_expression`, the expression) of the timeline's frame into face slot `face`,
    /// its refinement as the face's detail layer, and the model faces back in the
    /// viewport; one undo step.
    pub fn use_registration(&self, face: usize, with_expression: bool) -> anyhow::Result<Command> {
        let registration = self
            .registration
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("there is no registration"))?;
        let model = self
            .model
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("no model is open"))?;
        if model.info.id != registration.bundle_id {
            anyhow::bail!(
                "the registration is in model {:?}, the open model is {:?}: open {} first",
                registration.bundle_id,
                model.info.id,
                registration.bundle_id
            );
        }
        let slot = model
            .face(face)
            .ok_or_else(|| anyhow::anyhow!("there is no face slot {face}"))?;
        let t = self.registration_frame;
        let codes =
            registration.codes_of_frame(&model.info.space, t, with_expression, &slot.codes)?;
        let detail = Arc::new(registration.detail_of_frame(t)?);
        let label = format!(
            "use registration frame {} as face {}",
            t + 1,
            face_label(face)
        );
        let mut commands = vec![
            Command::SetFaceCodes {
                face,
                codes,
                label: label.clone(),
                merge: None,
            },
            Command::SetFaceDetail {
                face,
                detail: Some(detail),
            },
        ];
        if !self.primary_is_model() {
            commands.push(Command::ReplaceMesh {
                slot: Slot::Primary,
                entry: Some(Arc::clone(&model.faces[0].entry)),
            });
        }
        Ok(Command::Batch { label, commands })
    }

    /// The command of "Apply to face X" of the Photo panel: the photo's fitted identity and
    /// expression codes into face slot `face`, its baked normal map as the face's
    /// normal-map layer, and the model faces back in the viewport; one undo step
    /// ("fit face A to photo.jpg"). Refused when the fit is of another model or its codes
    /// do not fit the open model's factors.
    pub fn use_photo_fit(
        &self,
        face: usize,
        fit: &crate::photo_job::PhotoFit,
    ) -> anyhow::Result<Command> {
        let model = self
            .model
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("no model is open"))?;
        if model.info.id != fit.model_id {
            anyhow::bail!(
                "the photo was fitted with model {:?}, the open model is {:?}: open {} first",
                fit.model_id,
                model.info.id,
                fit.model_id
            );
        }
        if model.face(face).is_none() {
            anyhow::bail!("there is no face slot {face}");
        }
        let space = &model.info.space;
        if space.factors().len() != 2 {
            anyhow::bail!(
                "a photo fit has an identity and an expression code, the model has {} factors",
                space.factors().len()
            );
        }
        let codes = space
            .codes(vec![fit.identity.clone(), fit.expression.clone()])
            .map_err(|e| anyhow::Error::new(e).context("the photo's codes do not fit the model"))?;
        let label = format!("fit face {} to {}", face_label(face), fit.name);
        let mut commands = vec![
            Command::SetFaceCodes {
                face,
                codes,
                label: label.clone(),
                merge: None,
            },
            Command::SetFaceNormalMap {
                face,
                layer: Some(Arc::clone(&fit.layer)),
            },
        ];
        if !self.primary_is_model() {
            commands.push(Command::ReplaceMesh {
                slot: Slot::Primary,
                entry: Some(Arc::clone(&model.faces[0].entry)),
            });
        }
        Ok(Command::Batch { label, commands })
    }

    /// The normal map an export of the active face carries: its layer and the view's
    /// strength, when the view draws normal maps (`None` otherwise, or without a map).
    pub fn export_normal_map(&self) -> Option<(Arc<NormalMapLayer>, f32)> {
        if !self.view.normal_map {
            return None;
        }
        let layer = self.model.as_ref()?.active_face().normal_map.clone()?;
        Some((layer, self.view.normal_map_strength))
    }

    /// Whether the viewport shows the registration over its scan.
    pub fn showing_registration(&self) -> bool {
        self.registration.is_some() && self.view.show_registration && !self.primary_is_model()
    }

    /// Decode requests for every face slot (after the model entry was shown again).
    pub fn decode_all_faces(&self) -> Vec<Effect> {
        self.model
            .iter()
            .flat_map(|m| {
                m.faces
                    .iter()
                    .enumerate()
                    .map(|(face, f)| Effect::DecodeFace {
                        face,
                        codes: f.codes.clone(),
                    })
            })
            .collect()
    }

    /// Undoes the last step; no-op when there is none.
    pub fn undo(&mut self) -> Vec<Effect> {
        self.last_merge = None;
        let Some(command) = self.undo.pop() else {
            return Vec::new();
        };
        let (effects, inverse) = self.apply_inner(command);
        if let Some(inverse) = inverse {
            self.revision += 1;
            self.redo.push(inverse);
        }
        effects
    }

    /// Redoes the last undone step; no-op when there is none.
    pub fn redo(&mut self) -> Vec<Effect> {
        self.last_merge = None;
        let Some(command) = self.redo.pop() else {
            return Vec::new();
        };
        let (effects, inverse) = self.apply_inner(command);
        if let Some(inverse) = inverse {
            self.revision += 1;
            self.undo.push(inverse);
        }
        effects
    }

    /// What undo would do next (the inverse command), for menus.
    pub fn undo_label(&self) -> Option<String> {
        self.undo.last().map(Command::describe)
    }

    pub fn redo_label(&self) -> Option<String> {
        self.redo.last().map(Command::describe)
    }

    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Whether background work for the document is still running.
    pub fn is_loading(&self) -> bool {
        !self.pending.is_empty()
    }

    /// Takes the result of a background request. On success the mesh replaces the slot's
    /// content; on failure an error is reported and the previous mesh stays. Results of
    /// superseded requests are ignored.
    pub fn finish_load(&mut self, outcome: LoadOutcome) -> Vec<Effect> {
        let Some(job) = self.pending.remove(&outcome.request.job_id) else {
            log::debug!("dropping stale result of job {}", outcome.request.job_id);
            return Vec::new();
        };
        match outcome.result {
            Ok(entry) => {
                for w in &entry.warnings {
                    log::warn!("{}: {w}", entry.name);
                }
                let command = Command::ReplaceMesh {
                    slot: job.slot,
                    entry: Some(Arc::new(entry)),
                };
                if job.record {
                    self.apply(command)
                } else {
                    self.apply_inner(command).0
                }
            }
            Err(error) => {
                log::error!("{error:#}");
                self.report_error(&error);
                // A failed rescale leaves the mesh as it was: show its setting again.
                if !job.record
                    && job.slot == Slot::Primary
                    && let Some(entry) = &self.document.primary
                {
                    self.units = entry.units.setting;
                }
                Vec::new()
            }
        }
    }

    /// Adds an error to the list shown in the UI.
    pub fn report_error(&mut self, error: &anyhow::Error) {
        self.next_error_id += 1;
        // Drop causes whose text the previous message already contains (errors that
        // print their source and also return it from `source()`).
        let mut chain: Vec<String> = Vec::new();
        for cause in error.chain() {
            let text = cause.to_string();
            if chain.last().is_some_and(|prev| prev.contains(&text)) {
                continue;
            }
            chain.push(text);
        }
        self.errors.push(ErrorReport {
            id: self.next_error_id,
            title: chain.first().cloned().unwrap_or_default(),
            chain,
        });
        // Keep the list bounded.
        if self.errors.len() > 8 {
            self.errors.remove(0);
        }
    }

    pub fn dismiss_error(&mut self, id: u64) {
        self.errors.retain(|e| e.id != id);
    }
}
