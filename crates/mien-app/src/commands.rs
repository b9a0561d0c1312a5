//! Edits as commands: every change to the document or the view settings goes through
//! [`Editor::apply`], which records the inverse so it can be undone and redone.
//!
//! The editor is free of GPU and UI types; work that takes time (reading files) is
//! returned as an [`Effect`] for the app to run in the background, and its result comes
//! back through [`Editor::finish_load`].

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use crate::document::{Document, MeshEntry, Slot, UnitSetting};
use mien_model::Codes;

use crate::loader::{JobKind, LoadOutcome, LoadRequest, display_name};
use crate::model::ModelInfo;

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
    /// Set the latent codes of the open model. Successive commands with the same
    /// `merge` key (one slider drag) form one undo step.
    SetCodes {
        codes: Codes,
        label: String,
        merge: Option<String>,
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
            Command::SetCodes { label, .. } => label.clone(),
        }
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
}

impl Default for ViewSettings {
    fn default() -> Self {
        Self {
            wireframe: false,
            show_overlay: true,
            overlay_opacity: 0.5,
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
    /// The model codes changed: evaluate them in the background.
    DecodeModel(Codes),
}

/// The open learned model and its current codes.
#[derive(Debug, Clone)]
pub struct ModelState {
    pub info: Arc<ModelInfo>,
    pub codes: Codes,
    /// Id of the mesh entry that shows the model.
    pub entry_id: u64,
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
            Command::SetCodes { merge, .. } => merge.clone(),
            _ => None,
        };
        let (effects, inverse) = self.apply_inner(command);
        if let Some(inverse) = inverse {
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

    /// Installs an opened model (not an undoable step) shown by `entry_id`.
    pub fn set_model(&mut self, info: Arc<ModelInfo>, codes: Codes, entry_id: u64) {
        self.model = Some(ModelState {
            info,
            codes,
            entry_id,
        });
    }

    /// Whether the primary slot shows the model.
    pub fn primary_is_model(&self) -> bool {
        match (&self.model, &self.document.primary) {
            (Some(m), Some(e)) => m.entry_id == e.id,
            _ => false,
        }
    }

    /// Undoes the last step; no-op when there is none.
    pub fn undo(&mut self) -> Vec<Effect> {
        self.last_merge = None;
        let Some(command) = self.undo.pop() else {
            return Vec::new();
        };
        let (effects, inverse) = self.apply_inner(command);
        if let Some(inverse) = inverse {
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

    /// Applies a command and returns its effects and inverse (`None` when nothing
    /// changed or the command is a request whose result is recorded later).
    fn apply_inner(&mut self, command: Command) -> (Vec<Effect>, Option<Command>) {
        match command {
            Command::OpenFile { path, slot } => {
                let request = self.new_request(slot, JobKind::OpenFile { path }, true);
                (vec![Effect::StartLoad(request)], None)
            }
            Command::SetUnits(setting) => {
                if setting == self.units {
                    return (Vec::new(), None);
                }
                let previous = self.units;
                self.units = setting;
                let mut effects = Vec::new();
                for slot in [Slot::Primary, Slot::Overlay] {
                    // A file still loading is read again with the new setting.
                    let pending_open = self.pending.values().find_map(|job| match &job.kind {
                        JobKind::OpenFile { path } if job.slot == slot => {
                            Some((path.clone(), job.record))
                        }
                        _ => None,
                    });
                    if let Some((path, record)) = pending_open {
                        let request = self.new_request(slot, JobKind::OpenFile { path }, record);
                        effects.push(Effect::StartLoad(request));
                        continue;
                    }
                    // Built-in meshes are generated in millimetres; nothing to rescale.
                    if let Some(entry) = self.document.get(slot).cloned()
                        && entry.path().is_some()
                    {
                        let request = self.new_request(slot, JobKind::Rescale { entry }, false);
                        effects.push(Effect::StartLoad(request));
                    }
                }
                (effects, Some(Command::SetUnits(previous)))
            }
            Command::SetWireframe(on) => {
                if self.view.wireframe == on {
                    return (Vec::new(), None);
                }
                self.view.wireframe = on;
                (Vec::new(), Some(Command::SetWireframe(!on)))
            }
            Command::ToggleWireframe => {
                self.apply_inner(Command::SetWireframe(!self.view.wireframe))
            }
            Command::SetShowOverlay(on) => {
                if self.view.show_overlay == on {
                    return (Vec::new(), None);
                }
                self.view.show_overlay = on;
                (Vec::new(), Some(Command::SetShowOverlay(!on)))
            }
            Command::ToggleOverlay => {
                self.apply_inner(Command::SetShowOverlay(!self.view.show_overlay))
            }
            Command::ReplaceMesh { slot, entry } => {
                // Any job still running for this slot is now stale.
                self.pending.retain(|_, job| job.slot != slot);
                if let (Slot::Primary, Some(e)) = (slot, &entry) {
                    self.units = e.units.setting;
                }
                let previous = std::mem::replace(self.document.slot_mut(slot), entry);
                let mut effects = vec![Effect::MeshChanged(slot)];
                // The model entry holds the mean face: show the current codes again.
                if slot == Slot::Primary
                    && self.primary_is_model()
                    && let Some(m) = &self.model
                {
                    effects.push(Effect::DecodeModel(m.codes.clone()));
                }
                (
                    effects,
                    Some(Command::ReplaceMesh {
                        slot,
                        entry: previous,
                    }),
                )
            }
            Command::SetCodes {
                codes,
                label,
                merge,
            } => {
                let Some(model) = &mut self.model else {
                    self.report_error(&anyhow::anyhow!("No model is open: {label} ignored"));
                    return (Vec::new(), None);
                };
                if let Some(bad) = codes.values().iter().flatten().find(|v| !v.is_finite()) {
                    let e = anyhow::anyhow!("invalid code value {bad}");
                    self.report_error(&e.context(format!("Could not {label}")));
                    return (Vec::new(), None);
                }
                if !Arc::ptr_eq(codes.space(), model.codes.space())
                    && codes.space() != model.codes.space()
                {
                    let e = anyhow::anyhow!("the codes belong to another model");
                    self.report_error(&e.context(format!("Could not {label}")));
                    return (Vec::new(), None);
                }
                if codes == model.codes {
                    return (Vec::new(), None);
                }
                let previous = std::mem::replace(&mut model.codes, codes.clone());
                (
                    vec![Effect::DecodeModel(codes)],
                    Some(Command::SetCodes {
                        codes: previous,
                        label,
                        merge,
                    }),
                )
            }
        }
    }

    fn new_request(&mut self, slot: Slot, kind: JobKind, record: bool) -> LoadRequest {
        self.next_job_id += 1;
        let job_id = self.next_job_id;
        // The newest request for a slot wins; older ones are dropped when they arrive.
        self.pending.retain(|_, job| job.slot != slot);
        self.pending.insert(
            job_id,
            PendingJob {
                slot,
                kind: kind.clone(),
                record,
            },
        );
        LoadRequest {
            job_id,
            slot,
            units: self.units,
            kind,
        }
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
