//! The app's side of the model host's events: opening the default bundle, what to do
//! when a bundle opened or failed to open (a broken bundle never loses the current
//! work), applying `--preset` once the model is there, and whether every requested
//! decode is on screen (for `--screenshot`).

use anyhow::anyhow;

use super::MienApp;
use super::hooks::{SCREENSHOT_SETTLE_FRAMES, finish_screenshot};
use crate::cli::PresetArg;
use crate::editor::commands::Command;
use crate::model::host::{AfterOpen, HostEvent};

impl MienApp {
    /// Whether a model is open or opening.
    pub(super) fn host_busy(&self) -> bool {
        self.host.has_model() || self.host.opening().is_some()
    }

    /// Starts opening the default bundle; on failure the procedural face stays and the
    /// error is shown.
    pub(super) fn open_default_model(&mut self) {
        let Some(dir) = crate::model::find_default_bundle() else {
            let message = format!(
                "The default model {} was not found (in $MIEN_MODELS_DIR, above the current \
                 directory, above the executable, or in the source tree); showing the \
                 procedural face",
                crate::model::DEFAULT_BUNDLE
            );
            self.panels.model_error = Some(message.clone());
            self.editor.report_error(&anyhow!(message));
            return;
        };
        if let Err(e) = self.host.open(&dir, AfterOpen::Nothing) {
            self.panels.model_error = Some(format!("{e:#}"));
            self.editor.report_error(&e);
        }
    }

    /// Takes what the model workers sent since the last frame.
    pub(super) fn poll_model(&mut self, ctx: &egui::Context) {
        for event in self.host.poll(&mut self.editor) {
            match event {
                HostEvent::Opened {
                    info,
                    effects,
                    restored,
                } => {
                    log::info!("model {} opened ({})", info.id, info.backend);
                    self.panels.model_error = None;
                    self.run_effects(ctx, effects);
                    if let Some(camera) = self.views.camera_after_open.take() {
                        self.views.pending_camera = Some(camera);
                    }
                    if let Some(arg) = self.panels.start_preset.take() {
                        self.apply_start_preset(ctx, &arg);
                    }
                    if restored {
                        self.editor.notice = Some(format!("Session restored ({})", info.id));
                    } else if !self.editor.can_undo() {
                        self.autosave.mark_saved(&self.editor);
                    }
                    self.refresh_bundles();
                }
                HostEvent::OpenFailed { dir, error } => {
                    log::error!("{error:#}");
                    self.views.camera_after_open = None;
                    let name = crate::editor::loader::display_name(&dir);
                    let default = crate::model::find_default_bundle();
                    if self.editor.model.is_none()
                        && default.as_ref().is_some_and(|d| *d != dir)
                        && self.host.opening().is_none()
                    {
                        // A session's model failed at start: show the default model.
                        self.editor.report_error(&error.context(format!(
                            "The model {name} could not be opened; opening the default model"
                        )));
                        self.open_default_model();
                    } else if self.editor.model.is_none() {
                        self.panels.model_error = Some(format!("{error:#}"));
                        self.editor.report_error(&error.context(format!(
                            "The model {name} could not be opened; showing the procedural face"
                        )));
                    } else {
                        self.editor.report_error(&error.context(format!(
                            "Could not open the model {name}; the current model and faces are kept"
                        )));
                    }
                }
                HostEvent::DecodeFailed { face, error } => {
                    log::error!("model evaluation of face {face} failed: {error:#}");
                    self.editor
                        .report_error(&error.context("Could not evaluate the model"));
                }
            }
        }
    }

    /// Applies `--preset` (an undoable step like the panel's presets).
    pub(super) fn apply_start_preset(&mut self, ctx: &egui::Context, arg: &PresetArg) {
        let Some(model) = &self.editor.model else {
            return;
        };
        let known: Vec<&str> = model.info.presets.iter().map(|p| p.name.as_str()).collect();
        if !known.contains(&arg.name.as_str()) {
            let e = anyhow!(
                "unknown preset {:?}; the model has: {}",
                arg.name,
                known.join(", ")
            )
            .context("Could not apply --preset");
            log::error!("{e:#}");
            if let Some(job) = &mut self.hooks.screenshot
                && !job.done
            {
                finish_screenshot(ctx, job, Err(anyhow!("{e:#}")));
            }
            self.editor.report_error(&e);
            return;
        }
        self.panels.model_panel.last_preset = Some(arg.name.clone());
        self.panels.model_panel.intensity = arg.intensity;
        let face = model.active;
        self.command(
            ctx,
            Command::ApplyPreset {
                face,
                preset: arg.name.clone(),
                intensity: arg.intensity,
                merge: None,
            },
        );
    }

    /// Whether every requested model evaluation is on screen (for `--screenshot`).
    pub(super) fn model_settled(&self) -> bool {
        self.panels.start_preset.is_none()
            && self.host.settled()
            && self.clock.frames
                >= self.views.last_content_update + u64::from(SCREENSHOT_SETTLE_FRAMES)
    }
}
