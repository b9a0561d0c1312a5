//! The Photo tool's app side (issue 26): an image dropped on the window, opened with
//! File › Open image… or given on the command line starts a [`PhotoJob`] off the UI
//! thread (find the face, its normals, fit the open model to the landmarks, bake the
//! normal map); its progress shows in the status bar and the Photo section, which can
//! cancel it. When it finishes, the fit goes into the active face as one undo step
//! (codes + normal map, [`Editor::use_photo_fit`]) and the result stays in the Photo
//! section ([`crate::ui::panels::photo_panel`]), which can apply it to another face.
//! Errors become notices; the open work is kept.
//!
//! [`PhotoTool`] needs no window (the app's test drives it with an [`Editor`]); the
//! [`MienApp`] methods below connect it to the frame loop. Changes the editor only
//! through commands.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::anyhow;

use super::MienApp;
use crate::editor::commands::{Editor, Effect};
use crate::editor::faces::face_label;
use crate::editor::photo_job::{CachedEstimator, PhotoDone, PhotoJob, PhotoRequest};
use crate::ui::panels::photo_panel::PhotoTextures;

/// Everything the Photo tool keeps between frames.
#[derive(Default)]
pub struct PhotoTool {
    pub job: Option<PhotoJob>,
    /// The estimator of the last run, kept so that the next photo does not reopen it.
    cached: Option<CachedEstimator>,
    /// The last photo that was fitted (shown in the Photo section).
    pub last: Option<PhotoDone>,
    /// Its images as egui textures, made when the section first shows them.
    pub textures: Option<PhotoTextures>,
    /// A photo given before the model was open (the command line): started once it is.
    pub pending: Option<PathBuf>,
}

impl PhotoTool {
    /// Starts fitting the open model to the photo at `photo`; `repaint` is called on
    /// every progress report. Refused while a photo is running or without a model.
    pub fn start(
        &mut self,
        editor: &Editor,
        photo: PathBuf,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> anyhow::Result<()> {
        if let Some(job) = &self.job {
            anyhow::bail!("{} is still being read", job.label);
        }
        let model = editor
            .model
            .as_ref()
            .ok_or_else(|| anyhow!("no model is open to fit to the photo (open ict-mae first)"))?;
        let request = PhotoRequest {
            photo,
            bundle_dir: model.info.dir.clone(),
            options: Default::default(),
        };
        self.job = Some(PhotoJob::spawn(request, self.cached.take(), repaint)?);
        Ok(())
    }

    /// Asks the running photo to stop.
    pub fn cancel(&self) {
        if let Some(job) = &self.job {
            job.cancel();
        }
    }

    /// Takes the result of a finished photo: on success the fit goes into the editor's
    /// active face (one undo step) and the result is kept for the Photo section; on
    /// failure the error is reported. Returns the effects of the edit.
    pub fn poll(&mut self, editor: &mut Editor) -> Vec<Effect> {
        let Some(job) = &self.job else {
            return Vec::new();
        };
        let Some((result, cached)) = job.poll() else {
            return Vec::new();
        };
        let label = job.label.clone();
        self.job = None;
        if cached.is_some() {
            self.cached = cached;
        }
        match result {
            Ok(done) => self.finish(editor, done),
            Err(e) => {
                editor.notice = None;
                editor.report_error(&e.context(format!(
                    "Could not use the photo {label}; the open work is kept"
                )));
                Vec::new()
            }
        }
    }

    /// Blocks until the running photo ends, then [`Self::poll`]s (tests, headless use).
    pub fn wait(&mut self, editor: &mut Editor, timeout: Duration) -> anyhow::Result<Vec<Effect>> {
        let started = std::time::Instant::now();
        while self.job.is_some() {
            let effects = self.poll(editor);
            if self.job.is_none() {
                return Ok(effects);
            }
            if started.elapsed() > timeout {
                anyhow::bail!("the photo did not finish in {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(Vec::new())
    }

    fn finish(&mut self, editor: &mut Editor, done: PhotoDone) -> Vec<Effect> {
        let face = editor.model.as_ref().map_or(0, |m| m.active);
        let effects = match editor.use_photo_fit(face, &done.fit) {
            Ok(command) => {
                let mut notice = format!(
                    "Fitted face {} to {} in {:.1} s (landmark RMS {:.1} px, normal map covers {:.0} %)",
                    face_label(face),
                    done.fit.name,
                    done.elapsed.as_secs_f32(),
                    done.fit.rms_px,
                    100.0 * done.fit.layer.coverage()
                );
                if let Some(message) = &done.face.message {
                    notice.push_str(": ");
                    notice.push_str(message);
                }
                editor.notice = Some(notice);
                editor.apply(command)
            }
            Err(e) => {
                editor.report_error(&e.context(format!(
                    "Could not apply the photo {} to face {}",
                    done.fit.name,
                    face_label(face)
                )));
                Vec::new()
            }
        };
        self.last = Some(done);
        self.textures = None;
        effects
    }

    /// "Reading portrait.jpg: landmarks … 40 %" for the status bar.
    pub fn busy_label(&self) -> Option<String> {
        let job = self.job.as_ref()?;
        let p = job.progress();
        Some(format!(
            "{} {}: {} … {:.0} %",
            if job.is_cancelling() {
                "Cancelling"
            } else {
                "Reading"
            },
            job.label,
            if p.stage.is_empty() {
                "starting"
            } else {
                &p.stage
            },
            100.0 * p.fraction
        ))
    }
}

impl MienApp {
    /// Starts the photo job on `path` (an image file); while the model is still opening
    /// the photo waits for it.
    pub(super) fn open_photo(&mut self, ctx: &egui::Context, path: PathBuf) {
        let name = crate::editor::loader::display_name(&path);
        if self.editor.model.is_none() && self.host.opening().is_some() {
            self.editor.notice = Some(format!("{name}: waiting for the model to open…"));
            self.photo.pending = Some(path);
            return;
        }
        let repaint = ctx.clone();
        match self
            .photo
            .start(&self.editor, path, move || repaint.request_repaint())
        {
            Ok(()) => self.editor.notice = Some(format!("Reading {name}…")),
            Err(e) => self.editor.report_error(&e.context(format!(
                "Could not read the photo {name}; the open work is kept"
            ))),
        }
    }

    /// Takes the result of a finished photo and runs the edit's effects.
    pub(super) fn poll_photo(&mut self, ctx: &egui::Context) {
        if self.photo.job.is_none()
            && (self.editor.model.is_some() || self.host.opening().is_none())
            && let Some(path) = self.photo.pending.take()
        {
            self.open_photo(ctx, path);
        }
        if self.photo.job.is_none() {
            return;
        }
        ctx.request_repaint_after(Duration::from_millis(100));
        let effects = self.photo.poll(&mut self.editor);
        self.run_effects(ctx, effects);
    }
}
