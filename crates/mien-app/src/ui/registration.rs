//! The Register tool's app side: opening a folder (a sequence of scan frames, a
//! registration's output folder, or a bundle), starting and cancelling a registration
//! ([`RegistrationJob`], off the UI thread), reading a saved registration back, the
//! timeline's playback, and the sequence GLB export. What the tool shows is in
//! [`crate::ui::panels::register_panel`] and the registration view in `central`.
//!
//! Changes the editor only through commands.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow};

use super::MienApp;
use crate::editor::commands::Command;
use crate::editor::document::{MeshSource, Slot, UnitSetting};
use crate::editor::registration::RegistrationView;
use crate::editor::registration_job::{
    CachedRegistrar, RegistrationJob, RegistrationRequest, new_output_folder,
};
use crate::editor::session::RegistrationFile;
use crate::ui::panels::register_panel::RegisterPanelState;

/// A folder of scan frames opened as a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanSequence {
    pub dir: PathBuf,
    pub frames: Vec<PathBuf>,
}

/// Background work of the Register tool other than the registration itself.
enum TaskResult {
    /// A registration read back from its folder, and the timeline frame to show.
    Read(anyhow::Result<Box<RegistrationView>>, usize),
    /// The sequence GLB was written (or not).
    Glb(anyhow::Result<String>),
}

struct Task {
    label: String,
    started: Instant,
    rx: Receiver<TaskResult>,
}

/// Everything the Register tool keeps between frames.
#[derive(Default)]
pub struct RegisterTool {
    pub job: Option<RegistrationJob>,
    /// The registrar of the last run, kept so that the next one does not reopen the bundle.
    cached: Option<CachedRegistrar>,
    task: Option<Task>,
    /// A folder of frames opened for registration.
    pub sequence: Option<ScanSequence>,
    pub panel: RegisterPanelState,
    /// A session's registration to read once the UI runs (its model is opening).
    pub pending_read: Option<RegistrationFile>,
    /// `--register`: register the opened scan or sequence as soon as it is shown.
    pub register_when_loaded: bool,
}

/// Where the editor writes registrations: `$MIEN_REGISTRATIONS_DIR`, else `registrations/`
/// next to the autosave file.
pub fn registrations_root() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("MIEN_REGISTRATIONS_DIR").filter(|v| !v.is_empty()) {
        return Some(PathBuf::from(dir));
    }
    crate::editor::autosave::default_autosave_path()
        .and_then(|p| p.parent().map(|d| d.join("registrations")))
}

impl MienApp {
    /// Opens a folder: a model bundle (it has `manifest.json`), a registration's output
    /// folder (`registration.json`), or a folder of scan frames (a sequence: its first
    /// frame is shown, the Register tool offers the whole sequence).
    pub(super) fn open_folder(&mut self, ctx: &egui::Context, dir: &Path) {
        if dir.join("manifest.json").is_file() {
            self.open_bundle(dir);
            return;
        }
        if dir.join(mien_register::result_file::RESULT_JSON).is_file() {
            self.read_registration(
                ctx,
                RegistrationFile {
                    folder: dir.to_path_buf(),
                    scans: Vec::new(),
                    units: None,
                    frame: 0,
                },
            );
            return;
        }
        match crate::cli::register::frames_of(dir) {
            Ok(frames) => {
                let first = frames[0].clone();
                self.editor.notice = Some(format!(
                    "{}: {} scan frames; Register them in the Register section",
                    crate::editor::loader::display_name(dir),
                    frames.len()
                ));
                self.register.sequence = Some(ScanSequence {
                    dir: dir.to_path_buf(),
                    frames,
                });
                self.command(
                    ctx,
                    Command::OpenFile {
                        path: first,
                        slot: Slot::Primary,
                    },
                );
            }
            Err(e) => self.editor.report_error(&e.context(format!(
                "{} is not a model bundle, a registration or a folder of scans",
                dir.display()
            ))),
        }
    }

    /// The bundle registrations are made with: the open model when it is `ict-mae`-like
    /// (it has an encoder), else `ict-mae` from the models folder.
    fn registration_bundle(&self) -> anyhow::Result<PathBuf> {
        if let Some(m) = &self.editor.model
            && m.info.dir.join("manifest.json").is_file()
            && crate::model::bundles::read_manifest(&m.info.dir)
                .is_ok_and(|man| man.graphs.encoder.is_some())
        {
            return Ok(m.info.dir.clone());
        }
        let models = crate::model::bundles::models_dir();
        crate::model::bundles::find_bundle(
            crate::model::bundles::DEFAULT_BUNDLE_ID,
            None,
            models.as_deref(),
        )
        .ok_or_else(|| anyhow!("no ict-mae bundle (with an encoder) was found to register with"))
    }

    /// Starts registering `scans` (one scan, or a sequence's frames) off the UI thread.
    pub(super) fn start_registration(&mut self, ctx: &egui::Context, scans: Vec<PathBuf>) {
        if self.register.job.is_some() {
            return;
        }
        let result = (|| -> anyhow::Result<RegistrationJob> {
            let bundle_dir = self.registration_bundle()?;
            let root = registrations_root().ok_or_else(|| {
                anyhow!("no folder for registrations (set MIEN_REGISTRATIONS_DIR)")
            })?;
            let mut request = RegistrationRequest {
                bundle_dir,
                scans,
                units: self.editor.units,
                method: self.register.panel.method,
                out: PathBuf::new(),
            };
            request.out = new_output_folder(&root, &request.label());
            let repaint = ctx.clone();
            RegistrationJob::spawn(request, self.register.cached.clone(), move || {
                repaint.request_repaint();
            })
        })();
        match result {
            Ok(job) => {
                self.editor.notice = Some(format!("Registering {}…", job.label));
                self.register.job = Some(job);
            }
            Err(e) => self
                .editor
                .report_error(&e.context("Could not start the registration")),
        }
    }

    /// The scans the Register button registers: the opened sequence when its first
    /// frame is shown, else the scan file in the viewport.
    pub(super) fn registration_source(&self) -> Option<Vec<PathBuf>> {
        let primary = self.editor.document.primary.as_ref()?;
        let MeshSource::File(path) = &primary.source else {
            return None;
        };
        match &self.register.sequence {
            Some(seq) if seq.frames.contains(path) => Some(seq.frames.clone()),
            _ => Some(vec![path.clone()]),
        }
    }

    /// Takes the result of a finished registration or task; keeps the playback going.
    pub(super) fn poll_registration(&mut self, ctx: &egui::Context) {
        if self.register.register_when_loaded && !self.editor.is_loading() {
            self.register.register_when_loaded = false;
            match self.registration_source() {
                Some(scans) => self.start_registration(ctx, scans),
                None => self.editor.report_error(&anyhow!(
                    "--register: there is no scan file to register (the file did not open)"
                )),
            }
        }
        if self.register.task.is_none()
            && let Some(file) = self.register.pending_read.take()
        {
            self.read_registration(ctx, file);
        }
        if let Some(job) = &self.register.job {
            ctx.request_repaint_after(Duration::from_millis(100));
            if let Some((result, cached)) = job.poll() {
                let label = job.label.clone();
                self.register.job = None;
                if cached.is_some() {
                    self.register.cached = cached;
                }
                match result {
                    Ok(done) => {
                        for note in &done.notes {
                            log::warn!("registration: {note}");
                        }
                        let view = done.view;
                        let interpolated = view.interpolated_count();
                        self.editor.notice = Some(format!(
                            "Registered {label} in {:.1} s ({} frames, {interpolated} interpolated, median scan distance {})",
                            done.elapsed.as_secs_f32(),
                            view.frames.len(),
                            view.median_scan_distance_mm()
                                .map_or("–".to_owned(), |d| format!("{d:.2} mm"))
                        ));
                        self.show_registration(ctx, view, 0);
                    }
                    Err(e) => {
                        self.editor.notice = None;
                        self.editor.report_error(
                            &e.context(format!(
                                "Could not register {label}; the open work is kept"
                            )),
                        );
                    }
                }
            }
        }
        if let Some(task) = &self.register.task {
            ctx.request_repaint_after(Duration::from_millis(100));
            let result = match task.rx.try_recv() {
                Ok(r) => Some(r),
                Err(TryRecvError::Empty) => None,
                Err(TryRecvError::Disconnected) => {
                    Some(TaskResult::Glb(Err(anyhow!("the background task stopped"))))
                }
            };
            if let Some(result) = result {
                let label = task.label.clone();
                self.register.task = None;
                match result {
                    TaskResult::Read(Ok(view), frame) => self.show_registration(ctx, *view, frame),
                    TaskResult::Read(Err(e), _) => self
                        .editor
                        .report_error(&e.context(format!("Could not {label}"))),
                    TaskResult::Glb(Ok(message)) => self.editor.notice = Some(message),
                    TaskResult::Glb(Err(e)) => self.editor.report_error(
                        &e.context(format!("Could not {label} (nothing was written)")),
                    ),
                }
            }
        }
        self.drive_playback(ctx);
    }

    /// Puts `view` into the editor (one undo step) and shows it over its scan.
    fn show_registration(&mut self, ctx: &egui::Context, view: RegistrationView, frame: usize) {
        let first_scan = view.frames.first().and_then(|f| f.scan.clone());
        let mut commands = vec![
            Command::SetRegistration(Some(Arc::new(view))),
            Command::SetShowRegistration(true),
        ];
        // The registration view needs a file in the viewport rather than the model faces.
        if self.editor.primary_is_model()
            && let Some(scan) = first_scan
        {
            commands.push(Command::ReplaceMesh {
                slot: Slot::Primary,
                entry: Some(scan),
            });
        }
        self.command(
            ctx,
            Command::Batch {
                label: "show the registration".to_owned(),
                commands,
            },
        );
        self.editor.set_registration_frame(frame);
        self.register.panel.playing = None;
    }

    /// Reads a saved registration (a session's, or an output folder) in the background.
    pub(super) fn read_registration(&mut self, ctx: &egui::Context, file: RegistrationFile) {
        let units = file
            .units
            .as_deref()
            .and_then(UnitSetting::parse)
            .unwrap_or_default();
        let label = format!(
            "open the registration {}",
            crate::editor::loader::display_name(&file.folder)
        );
        let repaint = ctx.clone();
        self.spawn_task(label, "mien-read-registration", move || {
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                RegistrationView::read_folder(&file.folder, &file.scans, units).map(Box::new)
            }))
            .unwrap_or_else(|_| Err(anyhow!("internal error while reading")));
            repaint.request_repaint();
            TaskResult::Read(result, file.frame)
        });
    }

    /// Writes the registration as a GLB (morph targets + weight animation + head motion).
    pub(super) fn export_sequence_glb(&mut self, path: PathBuf) {
        let Some(view) = self.editor.registration.clone() else {
            self.editor
                .report_error(&anyhow!("There is no registration to export"));
            return;
        };
        let fps = self.register.panel.fps;
        let label = format!("export {}", crate::editor::loader::display_name(&path));
        self.spawn_task(label, "mien-sequence-glb", move || {
            let result = mien_register::write_sequence_glb(
                &path,
                &view.source,
                &mien_register::SequenceGlbOptions {
                    fps,
                    ..Default::default()
                },
            )
            .with_context(|| format!("could not write {}", path.display()))
            .map(|report| {
                format!(
                    "Exported {} ({} frames, {} morph targets; largest difference to the registered frames {:.2} mm)",
                    crate::editor::loader::display_name(&path),
                    view.frames.len(),
                    report.morph_targets,
                    report.error.max_mm
                )
            });
            TaskResult::Glb(result)
        });
    }

    /// Runs `work` on a thread named `thread` as the tool's background task.
    fn spawn_task(
        &mut self,
        label: String,
        thread: &str,
        work: impl FnOnce() -> TaskResult + Send + 'static,
    ) {
        let (tx, rx) = channel();
        let spawned = std::thread::Builder::new()
            .name(thread.to_owned())
            .spawn(move || {
                let _ = tx.send(work());
            });
        match spawned {
            Ok(_) => {
                self.register.task = Some(Task {
                    label,
                    started: Instant::now(),
                    rx,
                })
            }
            Err(e) => self
                .editor
                .report_error(&anyhow!(e).context(format!("Could not {label}"))),
        }
    }

    /// Advances the timeline while it plays.
    fn drive_playback(&mut self, ctx: &egui::Context) {
        let Some((started, from)) = self.register.panel.playing else {
            return;
        };
        let Some(view) = &self.editor.registration else {
            self.register.panel.playing = None;
            return;
        };
        let frames = view.frames.len().max(1);
        let fps = self.register.panel.fps.clamp(1.0, 240.0);
        let step = (started.elapsed().as_secs_f32() * fps) as usize;
        let t = (from + step) % frames;
        if t != self.editor.registration_frame {
            self.editor.set_registration_frame(t);
        }
        ctx.request_repaint_after(Duration::from_secs_f32(1.0 / fps));
    }

    /// Whether the Register tool has background work running.
    pub(super) fn registration_busy(&self) -> bool {
        self.register.job.is_some() || self.register.task.is_some()
    }

    /// The label of the Register tool's background work, for the busy badge.
    pub(super) fn registration_busy_label(&self) -> Option<String> {
        if let Some(job) = &self.register.job {
            let p = job.progress();
            return Some(format!(
                "{} {} … {:.0} %",
                if job.is_cancelling() {
                    "Cancelling"
                } else {
                    "Registering"
                },
                job.label,
                100.0 * p.fraction
            ));
        }
        self.register.task.as_ref().map(|t| {
            format!(
                "{}… {:.0} s",
                t.label,
                t.started.elapsed().as_secs_f32().floor()
            )
        })
    }
}
