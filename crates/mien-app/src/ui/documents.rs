//! Files of the app: opening meshes and sessions (by dialog, typed path, drop or the
//! command line), saving sessions, switching model bundles, and exports. A file that
//! cannot be used gives a clear message and the current work is kept.
//!
//! Changes the editor only through commands and session restores.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, anyhow};

use super::MienApp;
use crate::editor::commands::Command;
use crate::editor::document::Slot;
use crate::editor::export::{ExportJob, ExportRequest, with_extension};
use crate::editor::faces::FACE_COUNT;
use crate::editor::session::{
    SessionError, SessionFile, apply_view, is_session_path, restore_into, write_session,
};
use crate::model::host::AfterOpen;
use crate::ui::dialogs::{DialogPurpose, DialogResult, PendingDialog};
use crate::ui::panels::PanelRequest;

impl MienApp {
    /// Re-reads the list of bundles of the models folder.
    pub(super) fn refresh_bundles(&mut self) {
        self.files.bundles = crate::model::bundles::models_dir()
            .map(|d| crate::model::bundles::list_bundles(&d))
            .unwrap_or_default();
    }

    pub(super) fn panel_request(&mut self, ctx: &egui::Context, request: PanelRequest) {
        match request {
            PanelRequest::OpenBundle(dir) => self.open_bundle(&dir),
            PanelRequest::PickBundleFolder => self.open_dialog(DialogPurpose::OpenBundle),
            PanelRequest::StartRegistration(scans) => self.start_registration(ctx, scans),
            PanelRequest::CancelRegistration => {
                if let Some(job) = &self.register.job {
                    job.cancel();
                }
            }
            PanelRequest::PickScanFolder => self.open_dialog(DialogPurpose::OpenScanFolder),
            PanelRequest::ExportSequenceGlb => self.open_dialog(DialogPurpose::ExportSequenceGlb),
            PanelRequest::PickImage => self.open_dialog(DialogPurpose::OpenImage),
            PanelRequest::CancelPhoto => self.photo.cancel(),
            PanelRequest::ApplyPhoto(face) => {
                let Some(done) = &self.photo.last else { return };
                match self.editor.use_photo_fit(face, &done.fit) {
                    Ok(command) => self.command(ctx, command),
                    Err(e) => self.editor.report_error(&e.context(format!(
                        "Could not apply the photo {} to face {}",
                        done.fit.name,
                        crate::editor::faces::face_label(face)
                    ))),
                }
            }
        }
    }

    /// Starts opening the bundle in `dir`; the current model stays until it is ready.
    pub(super) fn open_bundle(&mut self, dir: &Path) {
        if !dir.join("manifest.json").is_file() {
            self.editor.report_error(&anyhow!(
                "{} has no manifest.json (not a model bundle folder); the current model is kept",
                dir.display()
            ));
            return;
        }
        if let Err(e) = self.host.open(dir, AfterOpen::Nothing) {
            self.editor
                .report_error(&e.context(format!("Could not open the model {}", dir.display())));
        }
    }

    /// Opens a path typed by the user, dropped on the window or given on the command
    /// line: a session (`*.mien.json`), a folder (a bundle, a registration, or scan
    /// frames: [`Self::open_folder`]), a `registration.json`, a face photo (the Photo
    /// tool: [`Self::open_photo`]), or a mesh.
    pub(super) fn open_path(&mut self, ctx: &egui::Context, path: PathBuf, slot: Slot) {
        self.files.path_text = path.display().to_string();
        let result_file = path
            .file_name()
            .is_some_and(|n| n == mien_register::result_file::RESULT_JSON);
        if is_session_path(&path) {
            self.open_session_path(ctx, &path);
        } else if result_file && let Some(dir) = path.parent().map(Path::to_path_buf) {
            self.open_folder(ctx, &dir);
        } else if path.is_dir() {
            self.open_folder(ctx, &path);
        } else if crate::editor::photo_job::is_photo_path(&path) {
            self.open_photo(ctx, path);
        } else {
            self.command(ctx, Command::OpenFile { path, slot });
        }
    }

    /// Reads a session file and applies it. Returns whether it was applied (or its model
    /// is opening to apply it).
    pub(super) fn open_session_path(&mut self, ctx: &egui::Context, path: &Path) -> bool {
        let name = crate::editor::loader::display_name(path);
        match SessionFile::read(path) {
            Ok(file) => {
                let ok = self.apply_session_file(ctx, file, &format!("open session {name}"));
                if ok {
                    self.files.session_path = Some(path.to_path_buf());
                }
                ok
            }
            Err(e) => {
                self.editor
                    .report_error(&anyhow::Error::new(e).context(format!(
                        "Could not open the session {name}; the current work is kept"
                    )));
                false
            }
        }
    }

    /// Applies a parsed session: to the open model (one undoable step), or after opening
    /// the session's model when it is another one that can be found.
    pub(super) fn apply_session_file(
        &mut self,
        ctx: &egui::Context,
        file: SessionFile,
        label: &str,
    ) -> bool {
        let result = self.apply_session_inner(ctx, &file, label);
        match result {
            Ok(()) => true,
            Err(e) => {
                self.editor.report_error(
                    &e.context(format!("Could not {label}; the current work is kept")),
                );
                false
            }
        }
    }

    fn apply_session_inner(
        &mut self,
        ctx: &egui::Context,
        file: &SessionFile,
        label: &str,
    ) -> anyhow::Result<()> {
        if let Some(model) = &self.editor.model
            && model.info.id == file.model
        {
            let (valid, effects) = restore_into(&mut self.editor, file, label)?;
            self.run_effects(ctx, effects);
            if let Some(r) = &valid.registration {
                self.read_registration(ctx, r.clone());
            }
            if let Some(camera) = valid.camera {
                self.views.pending_camera = Some(camera);
            }
            self.editor.notice = Some(format!("{label}: done"));
            return Ok(());
        }
        // Another model (or none yet): find its bundle, check the codes against its
        // manifest, and open it; the faces go in once it has opened.
        let models_dir = crate::model::bundles::models_dir();
        let Some(dir) = crate::model::bundles::find_bundle(
            &file.model,
            file.bundle.as_deref(),
            models_dir.as_deref(),
        ) else {
            let e = match &self.editor.model {
                Some(m) => SessionError::OtherModel {
                    session_model: file.model.clone(),
                    open_model: m.info.id.clone(),
                },
                None => SessionError::NoModel(file.model.clone()),
            };
            let where_ = models_dir
                .map(|d| d.display().to_string())
                .unwrap_or_else(|| "assets/models".to_owned());
            return Err(anyhow::Error::new(e).context(format!(
                "no bundle with id {:?} was found in {where_}",
                file.model
            )));
        };
        let manifest = crate::model::bundles::read_manifest(&dir)?;
        let space = mien_model::CodeSpace::from_manifest(&manifest)
            .with_context(|| format!("{}: invalid factors", dir.display()))?;
        let valid = file.validate_space(&space, FACE_COUNT)?;
        let offer = SwitchOffer {
            dir,
            model: file.model.clone(),
            valid,
            label: label.to_owned(),
        };
        match &self.editor.model {
            // Another model is open: its faces would be replaced, so ask first.
            Some(m) => {
                self.editor.notice = Some(format!(
                    "The session is for model {}, the open model is {}",
                    file.model, m.info.id
                ));
                self.files.switch_offer = Some(offer);
                Ok(())
            }
            None => self.open_model_for_session(offer),
        }
    }

    /// Opens the session's model; its faces go in once it has opened.
    pub(super) fn open_model_for_session(&mut self, offer: SwitchOffer) -> anyhow::Result<()> {
        apply_view(&mut self.editor, &offer.valid);
        self.views.camera_after_open = offer.valid.camera;
        self.register
            .pending_read
            .clone_from(&offer.valid.registration);
        self.host.open(
            &offer.dir,
            AfterOpen::Restore {
                faces: Box::new(offer.valid.faces),
                label: offer.label,
            },
        )?;
        self.editor.notice = Some(format!("Opening model {} for the session…", offer.model));
        Ok(())
    }

    /// Asks whether to switch to the model of a session (the current faces would go).
    pub(super) fn switch_bar(&mut self, ui: &mut egui::Ui) {
        let Some(offer) = &self.files.switch_offer else {
            return;
        };
        let open_model = self
            .editor
            .model
            .as_ref()
            .map(|m| m.info.id.clone())
            .unwrap_or_default();
        let text = format!(
            "The session is for model {} (the open model is {open_model}). Open {} and load \
             the session? The current faces are replaced (undo does not bring them back; save \
             them first with Ctrl+S).",
            offer.model, offer.model
        );
        let mut choice = None;
        ui.horizontal_wrapped(|ui| {
            ui.label(egui::RichText::new(text).color(egui::Color32::from_rgb(230, 220, 170)));
            if ui.button(format!("Open {}", offer.model)).clicked() {
                choice = Some(true);
            }
            if ui.button("Keep the current model").clicked() {
                choice = Some(false);
            }
        });
        match choice {
            Some(true) => {
                if let Some(offer) = self.files.switch_offer.take()
                    && let Err(e) = self.open_model_for_session(offer)
                {
                    self.editor.report_error(
                        &e.context("Could not open the session's model; the current work is kept"),
                    );
                }
            }
            Some(false) => {
                self.files.switch_offer = None;
                self.editor.notice = Some("Session not opened; the current work is kept".into());
            }
            None => {}
        }
    }

    /// Ctrl+S: saves to the session file last used, or asks for one.
    pub(super) fn save_session(&mut self, ctx: &egui::Context) {
        let _ = ctx;
        match self.files.session_path.clone() {
            Some(path) => self.save_session_to(&path),
            None => self.save_session_as(),
        }
    }

    pub(super) fn save_session_as(&mut self) {
        if self.editor.model.is_none() {
            self.editor
                .report_error(&anyhow!("No model is open: there is no session to save"));
            return;
        }
        self.open_dialog(DialogPurpose::SaveSession);
    }

    pub(super) fn save_session_to(&mut self, path: &Path) {
        let camera = self.views.viewport.as_ref().map(|v| *v.camera());
        let Some(session) = SessionFile::from_editor(&self.editor, camera.as_ref()) else {
            self.editor
                .report_error(&anyhow!("No model is open: there is no session to save"));
            return;
        };
        let path = session_file_name(path);
        match write_session(&path, &session) {
            Ok(()) => {
                self.editor.notice = Some(format!("Saved session {}", path.display()));
                self.files.session_path = Some(path);
            }
            Err(e) => self
                .editor
                .report_error(&e.context("Could not save the session")),
        }
    }

    /// Starts a dialog (one at a time).
    pub(super) fn open_dialog(&mut self, purpose: DialogPurpose) {
        if self.files.dialog.is_some() {
            return;
        }
        let suggested = match purpose {
            DialogPurpose::SaveSession => Some(
                self.files
                    .session_path
                    .clone()
                    .unwrap_or_else(|| PathBuf::from("face.mien.json")),
            ),
            DialogPurpose::Export(kind) => {
                Some(PathBuf::from(format!("mien_face.{}", kind.extension())))
            }
            DialogPurpose::OpenBundle => crate::model::bundles::models_dir(),
            DialogPurpose::Open(_) | DialogPurpose::OpenScanFolder | DialogPurpose::OpenImage => {
                None
            }
            DialogPurpose::ExportSequenceGlb => Some(PathBuf::from("registration.glb")),
        };
        match PendingDialog::spawn(purpose, suggested) {
            Ok(d) => self.files.dialog = Some(d),
            Err(e) => {
                log::warn!("{e:#}");
                self.files.dialog_unavailable = true;
                self.files.path_purpose = purpose;
                self.files.path_field_focus = true;
            }
        }
    }

    pub(super) fn poll_dialog(&mut self, ctx: &egui::Context) {
        let Some(dialog) = &self.files.dialog else {
            return;
        };
        let Some(result) = dialog.poll() else {
            ctx.request_repaint_after(std::time::Duration::from_millis(100));
            return;
        };
        let purpose = dialog.purpose;
        self.files.dialog = None;
        match result {
            DialogResult::Picked(path) => {
                self.files.dialog_unavailable = false;
                self.use_path(ctx, purpose, path);
            }
            DialogResult::Cancelled => {}

            DialogResult::Unavailable => {
                self.files.dialog_unavailable = true;
                self.files.path_purpose = purpose;
                self.files.path_field_focus = true;
            }
        }
    }

    /// Does what a dialog (or the path field standing in for it) was for.
    pub(super) fn use_path(&mut self, ctx: &egui::Context, purpose: DialogPurpose, path: PathBuf) {
        match purpose {
            DialogPurpose::Open(slot) => self.open_path(ctx, path, slot),
            DialogPurpose::OpenBundle => self.open_bundle(&path),
            DialogPurpose::SaveSession => self.save_session_to(&path),
            DialogPurpose::Export(kind) => {
                self.start_export(ctx, with_extension(&path, kind), kind)
            }
            DialogPurpose::OpenScanFolder => self.open_folder(ctx, &path),
            DialogPurpose::OpenImage => self.open_photo(ctx, path),
            DialogPurpose::ExportSequenceGlb => self.export_sequence_glb(with_extension(
                &path,
                crate::editor::export::ExportKind::Glb,
            )),
        }
    }

    /// Exports the active face on a background thread.
    pub(super) fn start_export(
        &mut self,
        ctx: &egui::Context,
        path: PathBuf,
        kind: crate::editor::export::ExportKind,
    ) {
        let Some(model) = &self.editor.model else {
            self.editor
                .report_error(&anyhow!("No model is open: nothing to export"));
            return;
        };
        let request = ExportRequest {
            kind,
            path,
            bundle_dir: model.info.dir.clone(),
            codes: model.active_codes().clone(),
            onnx_runtime: self.host.options().onnx_runtime,
            bake: mien_rig::BakeOptions::default(),
            detail: model.active_face().detail.clone(),
            normal_map: self.editor.export_normal_map(),
        };
        let repaint = ctx.clone();
        match ExportJob::spawn(request, move || repaint.request_repaint()) {
            Ok(job) => self.export = Some(job),
            Err(e) => self.editor.report_error(&e.context("Could not export")),
        }
    }

    pub(super) fn poll_export(&mut self) {
        let Some(job) = &self.export else { return };
        let Some(result) = job.poll() else { return };
        self.export = None;
        match result {
            Ok(summary) => {
                for w in &summary.warnings {
                    log::warn!("export: {w}");
                }
                self.editor.notice = Some(summary.describe());
            }
            Err(e) => {
                self.editor.notice = None;
                self.editor
                    .report_error(&e.context("Export failed (nothing was written)"));
            }
        }
    }

    pub(super) fn update_title(&mut self, ctx: &egui::Context) {
        let title = match (&self.files.session_path, &self.editor.document.primary) {
            (Some(s), _) if self.editor.primary_is_model() => {
                format!("{} — mien", crate::editor::loader::display_name(s))
            }
            (_, Some(e)) if e.path().is_some() => format!("{} — mien", e.name),
            _ => "mien".to_owned(),
        };
        if title != self.clock.window_title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.clock.window_title = title;
        }
    }
}

/// A session of another model, waiting for the user to agree to switch models.
#[derive(Debug, Clone)]
pub(super) struct SwitchOffer {
    pub dir: PathBuf,
    pub model: String,
    pub valid: crate::editor::session::ValidSession,
    pub label: String,
}

/// `face` → `face.mien.json`; `x.json` → `x.mien.json`; `x.mien.json` stays.
pub fn session_file_name(path: &Path) -> PathBuf {
    if is_session_path(path) {
        return path.to_path_buf();
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "session".to_owned());
    let stem = name.strip_suffix(".json").unwrap_or(&name);
    path.with_file_name(format!("{stem}{}", crate::editor::session::SESSION_SUFFIX))
}
