//! What each [`Command`] does to the [`Editor`]: one function per command, each
//! returning the command's effects and its inverse (`None` when nothing changed or the
//! result is recorded later). [`Editor::apply_inner`] only dispatches; the history
//! (merging, undo and redo stacks) stays in the parent module.
//!
//! Must not depend on egui or the GPU.

use std::sync::Arc;

use mien_model::{Codes, RandomOptions};

use super::{Command, Editor, Effect, PendingJob};
use crate::document::{MeshEntry, Slot, UnitSetting};
use crate::faces::{FaceLayout, FacesState, StoredCode, face_label, randomize_unlocked};
use crate::interpolation::{Endpoints, interpolate_unlocked};
use crate::loader::{JobKind, LoadRequest};
use crate::transfer::{TransferOptions, transfer};

/// Effects of a command and its inverse.
pub(super) type Applied = (Vec<Effect>, Option<Command>);

/// Nothing changed: no effects, nothing to record.
fn unchanged() -> Applied {
    (Vec::new(), None)
}

impl Editor {
    /// Applies a command and returns its effects and inverse (`None` when nothing
    /// changed or the command is a request whose result is recorded later).
    pub(super) fn apply_inner(&mut self, command: Command) -> Applied {
        match command {
            Command::OpenFile { path, slot } => {
                let request = self.new_request(slot, JobKind::OpenFile { path }, true);
                (vec![Effect::StartLoad(request)], None)
            }
            Command::SetUnits(setting) => self.apply_set_units(setting),
            Command::SetWireframe(on) => self.apply_set_wireframe(on),
            Command::ToggleWireframe => self.apply_set_wireframe(!self.view.wireframe),
            Command::SetShowOverlay(on) => self.apply_set_show_overlay(on),
            Command::ToggleOverlay => self.apply_set_show_overlay(!self.view.show_overlay),
            Command::ReplaceMesh { slot, entry } => self.apply_replace_mesh(slot, entry),
            Command::SetCodes {
                codes,
                label,
                merge,
            } => self.apply_set_codes(codes, label, merge),
            Command::SetFaceCodes {
                face,
                codes,
                label,
                merge,
            } => self.set_face_codes(face, codes, label, merge),
            Command::SetLock {
                face,
                factor,
                locked,
            } => self.apply_set_lock(face, factor, locked),
            Command::SetActiveFace(face) => {
                self.set_active_face(face);
                unchanged()
            }
            Command::SetLayout(layout) => self.apply_set_layout(layout),
            Command::SetShowDifference(on) => self.apply_set_show_difference(on),
            Command::Transfer { from, to, options } => self.apply_transfer(from, to, options),
            Command::Randomize { face, factor, seed } => self.apply_randomize(face, factor, seed),
            Command::ApplyPreset {
                face,
                preset,
                intensity,
                merge,
            } => self.apply_preset(face, preset, intensity, merge),
            Command::Interpolate {
                face,
                endpoints,
                t,
                merge,
            } => self.apply_interpolate(face, &endpoints, t, merge),
            Command::StoreCode { name, codes } => self.apply_store_code(name, codes),
            Command::RestoreFaces { state, label } => self.apply_restore_faces(&state, label),
            Command::SetFaceDetail { face, detail } => self.apply_set_face_detail(face, detail),
            Command::SetFaceNormalMap { face, layer } => {
                self.apply_set_face_normal_map(face, layer)
            }
            Command::SetNormalMapView {
                enabled,
                strength,
                merge,
            } => self.apply_set_normal_map_view(enabled, strength, merge),
            Command::ToggleNormalMap => self.apply_set_normal_map_view(
                !self.view.normal_map,
                self.view.normal_map_strength,
                None,
            ),
            Command::SetRegistration(r) => self.apply_set_registration(r),
            Command::SetRegistrationFrame(t) => {
                self.set_registration_frame(t);
                unchanged()
            }
            Command::SetShowRegistration(on) => {
                if self.view.show_registration == on {
                    return unchanged();
                }
                self.view.show_registration = on;
                (Vec::new(), Some(Command::SetShowRegistration(!on)))
            }
            Command::SetRegistrationHeatmap(on) => {
                if self.view.registration_heatmap == on {
                    return unchanged();
                }
                self.view.registration_heatmap = on;
                (Vec::new(), Some(Command::SetRegistrationHeatmap(!on)))
            }
            Command::Batch { label, commands } => self.apply_batch(label, commands),
        }
    }

    /// [`Command::SetUnits`]: loaded files are read again (or rescaled) in the
    /// background with the new setting.
    fn apply_set_units(&mut self, setting: UnitSetting) -> Applied {
        if setting == self.units {
            return unchanged();
        }
        let previous = self.units;
        self.units = setting;
        let mut effects = Vec::new();
        for slot in [Slot::Primary, Slot::Overlay] {
            // A file still loading is read again with the new setting.
            let pending_open = self.pending.values().find_map(|job| match &job.kind {
                JobKind::OpenFile { path } if job.slot == slot => Some((path.clone(), job.record)),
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

    /// [`Command::SetWireframe`] (and [`Command::ToggleWireframe`]).
    fn apply_set_wireframe(&mut self, on: bool) -> Applied {
        if self.view.wireframe == on {
            return unchanged();
        }
        self.view.wireframe = on;
        (Vec::new(), Some(Command::SetWireframe(!on)))
    }

    /// [`Command::SetShowOverlay`] (and [`Command::ToggleOverlay`]).
    fn apply_set_show_overlay(&mut self, on: bool) -> Applied {
        if self.view.show_overlay == on {
            return unchanged();
        }
        self.view.show_overlay = on;
        (Vec::new(), Some(Command::SetShowOverlay(!on)))
    }

    /// [`Command::ReplaceMesh`]: any job still running for the slot is dropped.
    fn apply_replace_mesh(&mut self, slot: Slot, entry: Option<Arc<MeshEntry>>) -> Applied {
        // Any job still running for this slot is now stale.
        self.pending.retain(|_, job| job.slot != slot);
        if let (Slot::Primary, Some(e)) = (slot, &entry) {
            self.units = e.units.setting;
        }
        let previous = std::mem::replace(self.document.slot_mut(slot), entry);
        let mut effects = vec![Effect::MeshChanged(slot)];
        // The model entry holds the mean face: show the current codes again.
        if slot == Slot::Primary && self.primary_is_model() {
            effects.extend(self.decode_all_faces());
        }
        (
            effects,
            Some(Command::ReplaceMesh {
                slot,
                entry: previous,
            }),
        )
    }

    /// [`Command::SetCodes`]: the codes of the active face.
    fn apply_set_codes(&mut self, codes: Codes, label: String, merge: Option<String>) -> Applied {
        let Some(face) = self.model.as_ref().map(|m| m.active) else {
            self.report_error(&anyhow::anyhow!("No model is open: {label} ignored"));
            return unchanged();
        };
        self.set_face_codes(face, codes, label, merge)
    }

    /// [`Command::SetLock`].
    fn apply_set_lock(&mut self, face: usize, factor: String, locked: bool) -> Applied {
        let result = self.face_mut(face).and_then(|f| {
            f.codes.space().index_of(&factor)?;
            let changed = if locked {
                f.locked.insert(factor.clone())
            } else {
                f.locked.remove(&factor)
            };
            Ok(changed)
        });
        match result {
            Ok(true) => (
                Vec::new(),
                Some(Command::SetLock {
                    face,
                    factor,
                    locked: !locked,
                }),
            ),
            Ok(false) => unchanged(),
            Err(e) => {
                self.report_error(&e.context("Could not change the lock"));
                unchanged()
            }
        }
    }

    /// [`Command::SetLayout`].
    fn apply_set_layout(&mut self, layout: FaceLayout) -> Applied {
        if self.view.layout == layout {
            return unchanged();
        }
        let previous = std::mem::replace(&mut self.view.layout, layout);
        (Vec::new(), Some(Command::SetLayout(previous)))
    }

    /// [`Command::SetShowDifference`].
    fn apply_set_show_difference(&mut self, on: bool) -> Applied {
        if self.view.show_difference == on {
            return unchanged();
        }
        self.view.show_difference = on;
        (Vec::new(), Some(Command::SetShowDifference(!on)))
    }

    /// [`Command::Transfer`]: the notice says which factors were locked and skipped.
    fn apply_transfer(&mut self, from: usize, to: usize, options: TransferOptions) -> Applied {
        let label = Command::Transfer {
            from,
            to,
            options: options.clone(),
        }
        .describe();
        let result = self.model_ref().and_then(|m| {
            let (Some(source), Some(target)) = (m.face(from), m.face(to)) else {
                anyhow::bail!("there is no face slot {from} or {to}");
            };
            if from == to {
                anyhow::bail!("source and target are the same face");
            }
            transfer(
                &source.codes,
                &target.codes,
                &target.locked,
                &m.info.presets,
                &options,
            )
        });
        match result {
            Ok(r) => {
                self.notice = Some(if r.skipped_locked.is_empty() {
                    format!("{label}: done")
                } else if r.applied.is_empty() {
                    format!(
                        "{label}: nothing transferred, {} locked in face {}",
                        r.skipped_locked.join(", "),
                        face_label(to)
                    )
                } else {
                    format!(
                        "{label}: {} locked in face {}, left as it was",
                        r.skipped_locked.join(", "),
                        face_label(to)
                    )
                });
                self.set_face_codes(to, r.codes, label, None)
            }
            Err(e) => {
                self.report_error(&e.context(format!("Could not {label}")));
                unchanged()
            }
        }
    }

    /// [`Command::Randomize`]: unlocked factors (or only `factor`) from the prior.
    fn apply_randomize(&mut self, face: usize, factor: Option<String>, seed: u64) -> Applied {
        let label = Command::Randomize {
            face,
            factor: factor.clone(),
            seed,
        }
        .describe();
        let result = self.face_ref(face).and_then(|f| {
            let mut codes = f.codes.clone();
            let options = RandomOptions {
                seed,
                ..RandomOptions::default()
            };
            let changed = randomize_unlocked(&mut codes, &f.locked, factor.as_deref(), &options)?;
            Ok((codes, changed))
        });
        match result {
            Ok((_, changed)) if changed.is_empty() => {
                self.notice = Some(format!("{label}: the factor is locked"));
                unchanged()
            }
            Ok((codes, _)) => self.set_face_codes(face, codes, label, None),
            Err(e) => {
                self.report_error(&e.context(format!("Could not {label}")));
                unchanged()
            }
        }
    }

    /// [`Command::ApplyPreset`]: refused when the preset's factor is locked.
    fn apply_preset(
        &mut self,
        face: usize,
        preset: String,
        intensity: f32,
        merge: Option<String>,
    ) -> Applied {
        let label = format!("{preset} {:.0} %", intensity * 100.0);
        let result = self.model_ref().and_then(|m| {
            let f = m
                .face(face)
                .ok_or_else(|| anyhow::anyhow!("there is no face slot {face}"))?;
            let p = m
                .info
                .presets
                .iter()
                .find(|p| p.name == preset)
                .ok_or_else(|| anyhow::anyhow!("the model has no preset {preset:?}"))?;
            if f.is_locked(&p.factor) {
                anyhow::bail!(
                    "{} is locked in face {} (unlock it first)",
                    p.factor,
                    face_label(face)
                );
            }
            let mut codes = f.codes.clone();
            codes.apply_preset(p, intensity)?;
            Ok(codes)
        });
        match result {
            Ok(codes) => self.set_face_codes(face, codes, label, merge),
            Err(e) => {
                self.report_error(&e.context(format!("Could not apply {label}")));
                unchanged()
            }
        }
    }

    /// [`Command::Interpolate`]: unlocked factors only.
    fn apply_interpolate(
        &mut self,
        face: usize,
        endpoints: &Endpoints,
        t: f32,
        merge: Option<String>,
    ) -> Applied {
        let label = format!("interpolate face {} (t = {t:.2})", face_label(face));
        let result = self
            .face_ref(face)
            .and_then(|f| interpolate_unlocked(endpoints, &f.codes, &f.locked, t));
        match result {
            Ok(codes) => self.set_face_codes(face, codes, label, merge),
            Err(e) => {
                self.report_error(&e.context(format!("Could not {label}")));
                unchanged()
            }
        }
    }

    /// [`Command::StoreCode`]: undone by restoring the faces as they were.
    fn apply_store_code(&mut self, name: String, codes: Codes) -> Applied {
        let label = format!("store code {name:?}");
        let Some(model) = &mut self.model else {
            self.report_error(&anyhow::anyhow!("No model is open: {label} ignored"));
            return unchanged();
        };
        if codes.space() != model.codes_space() {
            let e = anyhow::anyhow!("the code is not of the open model");
            self.report_error(&e.context(format!("Could not {label}")));
            return unchanged();
        }
        let previous = model.state();
        model.stored.push(StoredCode { name, codes });
        (
            Vec::new(),
            Some(Command::RestoreFaces {
                state: Box::new(previous),
                label,
            }),
        )
    }

    /// [`Command::RestoreFaces`]: refused when the state does not fit the open model.
    fn apply_restore_faces(&mut self, state: &FacesState, label: String) -> Applied {
        let Some(model) = &mut self.model else {
            self.report_error(&anyhow::anyhow!("No model is open: {label} ignored"));
            return unchanged();
        };
        let n = model.info.vertex_count;
        let fits = state.codes.len() == model.faces.len()
            && state.locked.len() == model.faces.len()
            && state.details.len() == model.faces.len()
            && state.normal_maps.len() == model.faces.len()
            && state
                .details
                .iter()
                .flatten()
                .all(|d| d.check_fits(n).is_ok())
            && state.active < model.faces.len()
            && state.codes.iter().all(|c| c.space() == model.codes_space())
            && state
                .stored
                .iter()
                .all(|s| s.codes.space() == model.codes_space());
        if !fits {
            let e = anyhow::anyhow!("the saved faces do not fit the open model");
            self.report_error(&e.context(format!("Could not {label}")));
            return unchanged();
        }
        let previous = model.state();
        if previous == *state {
            return unchanged();
        }
        let mut effects = Vec::new();
        for (i, (face, (((codes, locked), detail), normal_map))) in model
            .faces
            .iter_mut()
            .zip(
                state
                    .codes
                    .iter()
                    .zip(&state.locked)
                    .zip(&state.details)
                    .zip(&state.normal_maps),
            )
            .enumerate()
        {
            face.normal_map.clone_from(normal_map);
            if face.codes != *codes || face.detail != *detail {
                face.codes = codes.clone();
                face.detail.clone_from(detail);
                effects.push(Effect::DecodeFace {
                    face: i,
                    codes: codes.clone(),
                });
            }
            face.locked.clone_from(locked);
        }
        model.active = state.active;
        model.stored.clone_from(&state.stored);
        (
            effects,
            Some(Command::RestoreFaces {
                state: Box::new(previous),
                label,
            }),
        )
    }

    /// [`Command::SetFaceDetail`]: refused when the layer does not fit the model.
    fn apply_set_face_detail(
        &mut self,
        face: usize,
        detail: Option<Arc<crate::detail_layer::DetailLayer>>,
    ) -> Applied {
        let label = format!("set the detail of face {}", face_label(face));
        let Some(model) = &mut self.model else {
            self.report_error(&anyhow::anyhow!("No model is open: {label} ignored"));
            return unchanged();
        };
        if let Some(d) = &detail
            && let Err(e) = d.check_fits(model.info.vertex_count)
        {
            self.report_error(&anyhow::Error::new(e).context(format!("Could not {label}")));
            return unchanged();
        }
        let Some(slot) = model.faces.get_mut(face) else {
            let e = anyhow::anyhow!("there is no face slot {face}");
            self.report_error(&e.context(format!("Could not {label}")));
            return unchanged();
        };
        if slot.detail == detail {
            return unchanged();
        }
        let previous = std::mem::replace(&mut slot.detail, detail);
        (
            vec![Effect::DecodeFace {
                face,
                codes: slot.codes.clone(),
            }],
            Some(Command::SetFaceDetail {
                face,
                detail: previous,
            }),
        )
    }

    /// [`Command::SetFaceNormalMap`]: the map is drawn, not decoded, so there is no
    /// effect; the viewport picks the active face's map up.
    fn apply_set_face_normal_map(
        &mut self,
        face: usize,
        layer: Option<Arc<crate::normal_map_layer::NormalMapLayer>>,
    ) -> Applied {
        let label = format!("set the normal map of face {}", face_label(face));
        let Some(model) = &mut self.model else {
            self.report_error(&anyhow::anyhow!("No model is open: {label} ignored"));
            return unchanged();
        };
        let Some(slot) = model.faces.get_mut(face) else {
            let e = anyhow::anyhow!("there is no face slot {face}");
            self.report_error(&e.context(format!("Could not {label}")));
            return unchanged();
        };
        let same = match (&slot.normal_map, &layer) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        };
        if same {
            return unchanged();
        }
        let previous = std::mem::replace(&mut slot.normal_map, layer);
        (
            Vec::new(),
            Some(Command::SetFaceNormalMap {
                face,
                layer: previous,
            }),
        )
    }

    /// [`Command::SetNormalMapView`] (and [`Command::ToggleNormalMap`]); the strength is
    /// clamped to `0..=MAX_NORMAL_MAP_STRENGTH`, a non-finite one is ignored.
    fn apply_set_normal_map_view(
        &mut self,
        enabled: bool,
        strength: f32,
        _merge: Option<String>,
    ) -> Applied {
        let strength = if strength.is_finite() {
            strength.clamp(0.0, super::MAX_NORMAL_MAP_STRENGTH)
        } else {
            self.view.normal_map_strength
        };
        if self.view.normal_map == enabled && self.view.normal_map_strength == strength {
            return unchanged();
        }
        let inverse = Command::SetNormalMapView {
            enabled: self.view.normal_map,
            strength: self.view.normal_map_strength,
            merge: None,
        };
        self.view.normal_map = enabled;
        self.view.normal_map_strength = strength;
        (Vec::new(), Some(inverse))
    }

    /// [`Command::SetRegistration`]: the timeline starts at the first frame.
    fn apply_set_registration(
        &mut self,
        registration: Option<Arc<crate::registration::RegistrationView>>,
    ) -> Applied {
        let same = match (&self.registration, &registration) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        };
        if same {
            return unchanged();
        }
        let previous = std::mem::replace(&mut self.registration, registration);
        self.registration_frame = 0;
        (
            vec![Effect::MeshChanged(Slot::Primary)],
            Some(Command::SetRegistration(previous)),
        )
    }

    /// [`Command::Batch`]: each command in order; the inverse undoes them in reverse.
    fn apply_batch(&mut self, label: String, commands: Vec<Command>) -> Applied {
        let mut effects = Vec::new();
        let mut inverses = Vec::new();
        for command in commands {
            let (e, inverse) = self.apply_inner(command);
            effects.extend(e);
            inverses.extend(inverse);
        }
        if inverses.is_empty() {
            return unchanged();
        }
        inverses.reverse();
        (
            effects,
            Some(Command::Batch {
                label,
                commands: inverses,
            }),
        )
    }

    /// Sets the codes of one face, checking that they fit the model.
    pub(super) fn set_face_codes(
        &mut self,
        face: usize,
        codes: Codes,
        label: String,
        merge: Option<String>,
    ) -> Applied {
        let Some(model) = &mut self.model else {
            self.report_error(&anyhow::anyhow!("No model is open: {label} ignored"));
            return unchanged();
        };
        if let Some(bad) = codes.values().iter().flatten().find(|v| !v.is_finite()) {
            let e = anyhow::anyhow!("invalid code value {bad}");
            self.report_error(&e.context(format!("Could not {label}")));
            return unchanged();
        }
        let Some(slot) = model.faces.get_mut(face) else {
            let e = anyhow::anyhow!("there is no face slot {face}");
            self.report_error(&e.context(format!("Could not {label}")));
            return unchanged();
        };
        if !Arc::ptr_eq(codes.space(), slot.codes.space()) && codes.space() != slot.codes.space() {
            let e = anyhow::anyhow!("the codes belong to another model");
            self.report_error(&e.context(format!("Could not {label}")));
            return unchanged();
        }
        if codes == slot.codes {
            return unchanged();
        }
        let previous = std::mem::replace(&mut slot.codes, codes.clone());
        (
            vec![Effect::DecodeFace { face, codes }],
            Some(Command::SetFaceCodes {
                face,
                codes: previous,
                label,
                merge,
            }),
        )
    }

    fn model_ref(&self) -> anyhow::Result<&crate::faces::ModelState> {
        self.model
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("no model is open"))
    }

    fn face_ref(&self, face: usize) -> anyhow::Result<&crate::faces::Face> {
        self.model_ref()?
            .face(face)
            .ok_or_else(|| anyhow::anyhow!("there is no face slot {face}"))
    }

    fn face_mut(&mut self, face: usize) -> anyhow::Result<&mut crate::faces::Face> {
        self.model
            .as_mut()
            .ok_or_else(|| anyhow::anyhow!("no model is open"))?
            .faces
            .get_mut(face)
            .ok_or_else(|| anyhow::anyhow!("there is no face slot {face}"))
    }

    /// A background request for `slot`; the newest request for a slot wins.
    pub(super) fn new_request(&mut self, slot: Slot, kind: JobKind, record: bool) -> LoadRequest {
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
}
