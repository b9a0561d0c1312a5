//! The eframe application: window setup, the frame loop, commands and their effects,
//! shortcuts, drag-and-drop and the `--screenshot` mode. Menus and side-panel sections
//! live in [`menus`], the viewports and face layouts in [`central`], sessions, bundles,
//! dialogs and exports in [`documents`]; the Model and Faces panels in
//! [`crate::panels`].
//!
//! UI code never mutates the document directly: it sends [`Command`]s to the
//! [`Editor`] and runs the [`Effect`]s that come back (background loads, decodes).

mod central;
mod documents;
mod menus;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow, bail};
use eframe::wgpu;
use egui::{Color32, Key, KeyboardShortcut, Modifiers, Stroke, Vec2};

use crate::autosave::{Autosave, AutosaveOptions, Recovered};
use crate::bundles::BundleListing;
use crate::cli::{CliOptions, PresetArg};
use crate::commands::{Command, Editor, Effect};
use crate::dialogs::PendingDialog;
use crate::document::{Document, Slot};
use crate::export::ExportJob;
use crate::loader::Loader;
use crate::model::ModelOptions;
use crate::model_host::{AfterOpen, HostEvent, ModelHost};
use crate::panels::PanelOutput;
use crate::panels::faces_panel::FacesPanelState;
use crate::panels::model_panel::ModelPanelState;
use crate::runtime::RuntimeInfo;
use crate::status::{self, FrameTimer, StatusInfo};
use crate::viewport::{Viewport, ViewportOptions};

pub use crate::dialogs::MESH_EXTENSIONS;

/// How long `--screenshot` waits for the mesh to load and draw.
pub const SCREENSHOT_TIMEOUT: Duration = Duration::from_secs(60);

/// Frames ignored by the frame-time display (pipeline creation, first uploads).
const WARMUP_FRAMES: u64 = 3;

/// Frames drawn with the final mesh before the screenshot is taken.
const SCREENSHOT_SETTLE_FRAMES: u32 = 3;

/// Options of one run of the app (built from the command line).
#[derive(Debug, Clone, Default)]
pub struct AppOptions {
    pub cli: CliOptions,
    /// What start-up found (ONNX Runtime); its errors are shown in the UI.
    pub runtime: RuntimeInfo,
    /// The learned model shown when no PATH is given.
    pub model: ModelOptions,
}

/// Runs the window until it is closed. In screenshot mode returns an error when the
/// screenshot could not be taken.
pub fn run(options: AppOptions) -> anyhow::Result<()> {
    let size = options.cli.size.unwrap_or_default();
    let screenshot_mode = options.cli.screenshot.is_some();
    let outcome: Arc<Mutex<Option<anyhow::Result<PathBuf>>>> = Arc::new(Mutex::new(None));

    if screenshot_mode {
        start_watchdog(SCREENSHOT_TIMEOUT + Duration::from_secs(15));
    }

    let native_options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("mien")
            .with_app_id("mien")
            .with_inner_size(Vec2::new(size.width as f32, size.height as f32))
            .with_min_inner_size(Vec2::new(480.0, 320.0))
            .with_drag_and_drop(true),
        centered: !screenshot_mode,
        wgpu_options: wgpu_configuration(),
        ..Default::default()
    };

    let app_outcome = outcome.clone();
    eframe::run_native(
        "mien",
        native_options,
        Box::new(move |cc| {
            let app = MienApp::new(cc, options, app_outcome).map_err(|e| format!("{e:#}"))?;
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow!("{e}"))
    .context("could not open the mien window")?;

    if screenshot_mode {
        let result = outcome
            .lock()
            .map_err(|_| anyhow!("screenshot state poisoned"))?
            .take();
        match result {
            Some(Ok(path)) => {
                log::info!("screenshot saved to {}", path.display());
                Ok(())
            }
            Some(Err(e)) => Err(e),
            None => bail!("the window closed before the screenshot was taken"),
        }
    } else {
        Ok(())
    }
}

/// eframe's wgpu setup, adjusted for the mesh renderer: primary backends only (the
/// renderer pulls vertices from storage buffers, which GL cannot do in vertex shaders;
/// `WGPU_BACKEND` still overrides) and the adapter's buffer-size limits so large scans fit.
fn wgpu_configuration() -> egui_wgpu::WgpuConfiguration {
    let mut config = egui_wgpu::WgpuConfiguration::default();
    if let egui_wgpu::WgpuSetup::CreateNew(create) = &mut config.wgpu_setup {
        create.instance_descriptor.backends =
            wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
        create.device_descriptor = Arc::new(|adapter| {
            let adapter_limits = adapter.limits();
            wgpu::DeviceDescriptor {
                label: Some("mien device"),
                // Texture sizes: the adapter's (big windows, big viewports).
                required_limits: wgpu::Limits {
                    max_storage_buffer_binding_size: adapter_limits.max_storage_buffer_binding_size,
                    max_buffer_size: adapter_limits.max_buffer_size,
                    ..wgpu::Limits::default()
                }
                .using_resolution(adapter_limits.clone())
                .using_alignment(adapter_limits),
                ..Default::default()
            }
        });
    }
    config
}

/// Kills the process if the screenshot mode hangs (e.g. no adapter ever appears).
fn start_watchdog(after: Duration) {
    let spawned = std::thread::Builder::new()
        .name("mien-watchdog".to_owned())
        .spawn(move || {
            std::thread::sleep(after);
            eprintln!(
                "mien: error: --screenshot timed out after {} s (the window never finished drawing)",
                after.as_secs()
            );
            std::process::exit(3);
        });
    if let Err(e) = spawned {
        log::warn!("could not start the screenshot watchdog: {e}");
    }
}

/// State of the `--screenshot` run.
struct ScreenshotJob {
    out: PathBuf,
    started: Instant,
    /// Set once the screenshot has been requested from the backend.
    requested: bool,
    /// Filled by the backend's callback.
    image: Arc<Mutex<Option<Arc<egui::ColorImage>>>>,
    outcome: Arc<Mutex<Option<anyhow::Result<PathBuf>>>>,
    done: bool,
}

/// Camera shortcuts shared by the menu, the side panel, the toolbar and the keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CameraAction {
    FrameAll,
    Front,
    Side,
}

/// The mien editor.
pub struct MienApp {
    editor: Editor,
    loader: Loader,
    /// The main viewport (face A, or the mesh file).
    viewport: Option<Viewport>,
    /// The second viewport of the side-by-side layout (face B), made on first use.
    viewport_b: Option<Viewport>,
    /// Why the viewport could not be created (no wgpu backend).
    viewport_error: Option<String>,
    adapter_label: Option<String>,
    frame_timer: FrameTimer,
    /// Typed path for the fallback "open by path" field.
    path_text: String,
    path_field_focus: bool,
    dialog: Option<PendingDialog>,
    /// Set when a dialog returned at once without a file: no dialog is available.
    dialog_unavailable: bool,
    /// What the path field does (the purpose of the dialog that was not available).
    path_purpose: crate::dialogs::DialogPurpose,
    screenshot: Option<ScreenshotJob>,
    /// Last title sent to the window (sent again only when it changes).
    window_title: String,
    /// Frames drawn so far.
    frames: u64,
    /// When the previous frame started (to spot stalls).
    last_frame: Option<Instant>,
    /// `MIEN_FRAME_LOG`: per-frame timings for the window benchmark.
    frame_log: Option<crate::frame_log::FrameLog>,
    /// Where the Model panel put the first slider of each factor (for the frame log).
    first_sliders: Vec<crate::panels::SliderPlace>,
    /// The model worker(s) and decoded faces.
    host: ModelHost,
    /// Why the model could not be opened.
    model_error: Option<String>,
    /// `--preset`, applied once the model opens.
    start_preset: Option<PresetArg>,
    model_panel: ModelPanelState,
    faces_panel: FacesPanelState,
    /// Bundles found in the models folder (for the picker).
    bundles: Vec<BundleListing>,
    /// The session file last saved or opened (Ctrl+S writes there).
    session_path: Option<PathBuf>,
    autosave: Autosave,
    /// An autosave of a run that did not exit cleanly, offered for restore.
    recovered: Option<Recovered>,
    /// A session of another model, waiting for the user to agree to switch.
    switch_offer: Option<documents::SwitchOffer>,
    /// Camera to apply once the viewport exists / the pending model opened.
    pending_camera: Option<mien_render::OrbitCamera>,
    /// Camera of a session whose model is still opening.
    camera_after_open: Option<mien_render::OrbitCamera>,
    /// Frame in which new positions or scalars last went to the GPU.
    last_content_update: u64,
    /// Entry ids shown as the primary mesh of each viewport this frame.
    shown: [Option<u64>; 2],
    /// The colour bar of the heatmap legend.
    legend: Option<egui::TextureHandle>,
    export: Option<ExportJob>,
}

impl MienApp {
    fn new(
        cc: &eframe::CreationContext<'_>,
        options: AppOptions,
        outcome: Arc<Mutex<Option<anyhow::Result<PathBuf>>>>,
    ) -> anyhow::Result<Self> {
        apply_theme(&cc.egui_ctx);

        let (viewport, viewport_error, adapter_label) = match cc.wgpu_render_state.as_ref() {
            Some(rs) => {
                let info = rs.adapter.get_info();
                let label = format!("{} ({:?})", info.name, info.backend);
                match Viewport::new(rs, &ViewportOptions::default()) {
                    Ok(v) => (Some(v), None, Some(label)),
                    Err(e) => (None, Some(format!("{e:#}")), Some(label)),
                }
            }
            None => (
                None,
                Some("eframe did not provide a wgpu render state".to_owned()),
                None,
            ),
        };
        if let Some(err) = &viewport_error
            && options.cli.screenshot.is_some()
        {
            bail!("the 3D viewport could not start: {err}");
        }

        let screenshot_mode = options.cli.screenshot.is_some();
        // Autosave: the per-user file; in `--screenshot` mode only where `MIEN_AUTOSAVE`
        // names one (tests).
        let autosave_options = AutosaveOptions {
            path: if screenshot_mode {
                std::env::var_os(crate::autosave::AUTOSAVE_VAR)
                    .filter(|v| !v.is_empty())
                    .map(PathBuf::from)
            } else {
                crate::autosave::default_autosave_path()
            },
        };
        let repaint_ctx = cc.egui_ctx.clone();
        let mut app = Self {
            editor: Editor::new(Document::with_default_face(), options.cli.units),
            loader: Loader::default(),
            viewport,
            viewport_b: None,
            viewport_error,
            adapter_label,
            frame_timer: FrameTimer::default(),
            path_text: String::new(),
            path_field_focus: false,
            dialog: None,
            dialog_unavailable: false,
            path_purpose: crate::dialogs::DialogPurpose::Open(Slot::Primary),
            window_title: "mien".to_owned(),
            frames: 0,
            last_frame: None,
            frame_log: crate::frame_log::FrameLog::from_env(),
            first_sliders: Vec::new(),
            host: ModelHost::new(options.model.clone(), move || repaint_ctx.request_repaint()),
            model_error: None,
            start_preset: options.cli.preset.clone(),
            model_panel: ModelPanelState::default(),
            faces_panel: FacesPanelState::default(),
            bundles: Vec::new(),
            session_path: None,
            autosave: Autosave::disabled(),
            recovered: None,
            switch_offer: None,
            pending_camera: None,
            camera_after_open: None,
            last_content_update: 0,
            shown: [None, None],
            legend: None,
            export: None,
            screenshot: options.cli.screenshot.map(|out| ScreenshotJob {
                out,
                started: Instant::now(),
                requested: false,
                image: Arc::new(Mutex::new(None)),
                outcome,
                done: false,
            }),
        };
        for message in &options.runtime.errors {
            app.editor.report_error(&anyhow!("{message}"));
        }
        app.refresh_bundles();
        if let Some(path) = &autosave_options.path {
            match crate::autosave::take_recovered(path) {
                Ok(found) => app.recovered = found,
                Err(e) => app.editor.report_error(&e),
            }
        }
        app.autosave = Autosave::new(&autosave_options);
        match options.cli.path {
            Some(path) if crate::session::is_session_path(&path) => {
                if !app.open_session_path(&cc.egui_ctx, &path) && !app.host_busy() {
                    app.open_default_model();
                }
            }
            Some(path) => {
                app.path_text = path.display().to_string();
                app.command(
                    &cc.egui_ctx,
                    Command::OpenFile {
                        path,
                        slot: Slot::Primary,
                    },
                );
            }
            None => app.open_default_model(),
        }
        app.autosave.mark_saved(&app.editor);
        Ok(app)
    }

    /// Whether a model is open or opening.
    fn host_busy(&self) -> bool {
        self.host.has_model() || self.host.opening().is_some()
    }

    /// Starts opening the default bundle; on failure the procedural face stays and the
    /// error is shown.
    fn open_default_model(&mut self) {
        let Some(dir) = crate::model::find_default_bundle() else {
            let message = format!(
                "The default model {} was not found next to the executable, above it, or \
                 in the current directory; showing the procedural face",
                crate::model::DEFAULT_BUNDLE
            );
            self.model_error = Some(message.clone());
            self.editor.report_error(&anyhow!(message));
            return;
        };
        if let Err(e) = self.host.open(&dir, AfterOpen::Nothing) {
            self.model_error = Some(format!("{e:#}"));
            self.editor.report_error(&e);
        }
    }

    /// Takes what the model workers sent since the last frame.
    fn poll_model(&mut self, ctx: &egui::Context) {
        for event in self.host.poll(&mut self.editor) {
            match event {
                HostEvent::Opened {
                    info,
                    effects,
                    restored,
                } => {
                    log::info!("model {} opened ({})", info.id, info.backend);
                    self.model_error = None;
                    self.run_effects(ctx, effects);
                    if let Some(camera) = self.camera_after_open.take() {
                        self.pending_camera = Some(camera);
                    }
                    if let Some(arg) = self.start_preset.take() {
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
                    self.camera_after_open = None;
                    let name = crate::loader::display_name(&dir);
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
                        self.model_error = Some(format!("{error:#}"));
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
    fn apply_start_preset(&mut self, ctx: &egui::Context, arg: &PresetArg) {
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
            if let Some(job) = &mut self.screenshot
                && !job.done
            {
                finish_screenshot(ctx, job, Err(anyhow!("{e:#}")));
            }
            self.editor.report_error(&e);
            return;
        }
        self.model_panel.last_preset = Some(arg.name.clone());
        self.model_panel.intensity = arg.intensity;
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
    fn model_settled(&self) -> bool {
        self.start_preset.is_none()
            && self.host.settled()
            && self.frames >= self.last_content_update + u64::from(SCREENSHOT_SETTLE_FRAMES)
    }

    /// Applies a command and runs its effects.
    fn command(&mut self, ctx: &egui::Context, command: Command) {
        let effects = self.editor.apply(command);
        self.run_effects(ctx, effects);
    }

    /// Applies what a panel produced.
    fn panel_output(&mut self, ctx: &egui::Context, out: PanelOutput) {
        for e in out.errors {
            self.editor
                .report_error(&e.context("Invalid model code; the face was kept"));
        }
        for command in out.commands {
            self.command(ctx, command);
        }
        for request in out.requests {
            self.panel_request(request);
        }
        if out.end_merge {
            self.editor.end_merge();
        }
        if !out.first_sliders.is_empty() {
            self.first_sliders = out.first_sliders;
        }
    }

    fn run_effects(&mut self, ctx: &egui::Context, effects: Vec<Effect>) {
        for effect in effects {
            match effect {
                Effect::StartLoad(request) => {
                    let ctx = ctx.clone();
                    self.loader.spawn(request, move || ctx.request_repaint());
                }
                Effect::MeshChanged(slot) => {
                    if slot == Slot::Primary {
                        for v in [&mut self.viewport, &mut self.viewport_b]
                            .into_iter()
                            .flatten()
                        {
                            v.request_frame_all();
                        }
                    }
                }
                Effect::DecodeFace { face, codes } => {
                    if let Err(e) = self.host.request(face, codes) {
                        self.editor.report_error(&e);
                    }
                }
            }
        }
    }

    /// Camera moves (not edits: they are not recorded for undo).
    fn camera_action(&mut self, action: CameraAction) {
        for v in [&mut self.viewport, &mut self.viewport_b]
            .into_iter()
            .flatten()
        {
            match action {
                CameraAction::FrameAll => v.request_frame_all(),
                CameraAction::Front => v.front_view(),
                CameraAction::Side => v.side_view(),
            }
        }
    }

    fn undo(&mut self, ctx: &egui::Context) {
        let effects = self.editor.undo();
        self.run_effects(ctx, effects);
    }

    fn redo(&mut self, ctx: &egui::Context) {
        let effects = self.editor.redo();
        self.run_effects(ctx, effects);
    }

    fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        // First file → mesh (or session), a second one → overlay.
        for (i, path) in dropped.into_iter().take(2).enumerate() {
            let slot = if i == 0 { Slot::Primary } else { Slot::Overlay };
            self.open_path(ctx, path, slot);
        }
    }

    fn handle_shortcuts(&mut self, ctx: &egui::Context) {
        let open = KeyboardShortcut::new(Modifiers::COMMAND, Key::O);
        let save_as = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::S);
        let save = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
        let undo = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
        let redo = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
        let redo_y = KeyboardShortcut::new(Modifiers::COMMAND, Key::Y);
        let quit = KeyboardShortcut::new(Modifiers::COMMAND, Key::Q);
        if ctx.input_mut(|i| i.consume_shortcut(&quit)) {
            // The same clean exit as File › Quit and the window's close button.
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        if ctx.input_mut(|i| i.consume_shortcut(&open)) {
            self.open_dialog(crate::dialogs::DialogPurpose::Open(Slot::Primary));
        }
        let (do_save_as, do_save) = ctx.input_mut(|i| {
            let a = i.consume_shortcut(&save_as);
            let s = i.consume_shortcut(&save);
            (a, s)
        });
        if do_save_as {
            self.save_session_as();
        } else if do_save {
            self.save_session(ctx);
        }
        // The rest only when no text field has the keyboard (it has its own undo).
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let (do_redo, do_undo) = ctx.input_mut(|i| {
            let r = i.consume_shortcut(&redo) || i.consume_shortcut(&redo_y);
            let u = i.consume_shortcut(&undo);
            (r, u)
        });
        if do_redo {
            self.redo(ctx);
        } else if do_undo {
            self.undo(ctx);
        }

        let (f, one, three, w, o) = ctx.input(|i| {
            let plain = i.modifiers.is_none();
            (
                plain && i.key_pressed(Key::F),
                plain && i.key_pressed(Key::Num1),
                plain && i.key_pressed(Key::Num3),
                plain && i.key_pressed(Key::W),
                plain && i.key_pressed(Key::O),
            )
        });
        if f {
            self.camera_action(CameraAction::FrameAll);
        }
        if one {
            self.camera_action(CameraAction::Front);
        }
        if three {
            self.camera_action(CameraAction::Side);
        }
        if w {
            self.command(ctx, Command::ToggleWireframe);
        }
        if o && self.editor.document.overlay.is_some() {
            self.command(ctx, Command::ToggleOverlay);
        }
    }

    fn poll_loader(&mut self, ctx: &egui::Context) {
        for outcome in self.loader.poll() {
            let errors_before = self.editor.errors.len();
            let effects = self.editor.finish_load(outcome);
            self.run_effects(ctx, effects);
            // In screenshot mode a load the editor reports as failed fails the run.
            if self.editor.errors.len() > errors_before
                && let (Some(report), Some(job)) = (self.editor.errors.last(), &mut self.screenshot)
                && !job.done
            {
                finish_screenshot(ctx, job, Err(anyhow!(report.message())));
            }
        }
        if self.loader.is_busy() || self.export.is_some() {
            // Keep the spinner turning.
            ctx.request_repaint_after(Duration::from_millis(50));
        }
    }

    fn busy_label(&self) -> Option<String> {
        if let Some(job) = &self.export {
            return Some(format!(
                "{}… {:.0} s",
                job.label,
                job.started.elapsed().as_secs_f32().floor()
            ));
        }
        if !self.editor.is_loading() {
            return None;
        }
        self.loader.in_flight().last().map(|j| {
            format!(
                "{}… {:.0} s",
                j.label,
                j.started.elapsed().as_secs_f32().floor()
            )
        })
    }

    /// Writes the autosave when the editor changed; reports write errors once.
    fn autosave(&mut self) {
        let camera = self.viewport.as_ref().map(|v| *v.camera());
        self.autosave.update(&self.editor, camera.as_ref());
        for message in self.autosave.poll_errors() {
            self.editor.report_error(&anyhow!(message));
        }
    }

    // ---------------------------------------------------------------------------------
    // Screenshot mode

    fn drive_screenshot(&mut self, ctx: &egui::Context) {
        let model_settled = self.model_settled();
        let drawn = |v: &Option<Viewport>, id: Option<u64>| match (v, id) {
            (_, None) => true,
            (Some(v), Some(id)) => v.frames_drawn_with(id) >= SCREENSHOT_SETTLE_FRAMES,
            (None, Some(_)) => false,
        };
        let views_drawn = self.shown[0].is_some()
            && drawn(&self.viewport, self.shown[0])
            && drawn(&self.viewport_b, self.shown[1]);
        let loading = self.editor.is_loading();
        let Some(job) = &mut self.screenshot else {
            return;
        };
        if job.done {
            return;
        }
        ctx.request_repaint();

        if job.started.elapsed() > SCREENSHOT_TIMEOUT {
            let secs = SCREENSHOT_TIMEOUT.as_secs();
            finish_screenshot(
                ctx,
                job,
                Err(anyhow!(
                    "timed out after {secs} s waiting for the mesh to load and draw"
                )),
            );
            return;
        }

        // Image arrived?
        let image = job.image.lock().ok().and_then(|mut g| g.take());
        if let Some(image) = image {
            let result = save_color_image(&image, &job.out).map(|()| job.out.clone());
            finish_screenshot(ctx, job, result);
            return;
        }

        if job.requested {
            return;
        }
        if !loading && model_settled && views_drawn {
            let slot = job.image.clone();
            let repaint_ctx = ctx.clone();
            ctx.request_screenshot(move |image| {
                if let Ok(mut guard) = slot.lock() {
                    *guard = Some(image);
                }
                repaint_ctx.request_repaint();
            });
            job.requested = true;
        }
    }
}

fn finish_screenshot(
    ctx: &egui::Context,
    job: &mut ScreenshotJob,
    result: anyhow::Result<PathBuf>,
) {
    job.done = true;
    if let Ok(mut guard) = job.outcome.lock() {
        *guard = Some(result);
    }
    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
}

/// Writes an egui screenshot as PNG.
pub fn save_color_image(image: &egui::ColorImage, path: &Path) -> anyhow::Result<()> {
    let [w, h] = image.size;
    let mut bytes = Vec::with_capacity(w * h * 4);
    for c in &image.pixels {
        bytes.extend_from_slice(&c.to_srgba_unmultiplied());
    }
    let buffer = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| anyhow!("screenshot has inconsistent size {w}×{h}"))?;
    if let Some(parent) = path.parent()
        && !parent.as_os_str().is_empty()
    {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("could not create {}", parent.display()))?;
    }
    buffer
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("could not write the screenshot {}", path.display()))
}

impl MienApp {
    /// Appends this frame (started at `started`) to the `MIEN_FRAME_LOG` log, if any.
    fn log_frame(&mut self, ctx: &egui::Context, started: Instant, cpu_s: Option<f32>) {
        let Some(log) = &mut self.frame_log else {
            return;
        };
        let (shown, quality) = match &self.viewport {
            Some(v) => (
                v.positions_generation(Slot::Primary),
                match v.shown_quality() {
                    crate::preview::FrameQuality::Full => "full",
                    crate::preview::FrameQuality::Preview => "preview",
                },
            ),
            None => (0, "full"),
        };
        let record = crate::frame_log::FrameRecord {
            frame: self.frames,
            t_ms: log.ms_since_open(started),
            requested: self.host.latest_request(0),
            shown,
            quality,
            pointer_down: ctx.input(|i| i.pointer.any_down()),
            cpu_ms: cpu_s.map(|s| s * 1e3),
            sliders: &self.first_sliders,
        };
        log.record(&record);
    }
}

impl eframe::App for MienApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.frames += 1;
        let now = Instant::now();
        if let Some(last) = self.last_frame.replace(now) {
            let gap = now - last;
            if gap > Duration::from_millis(250) && self.loader.is_busy() {
                log::debug!(
                    "{} ms between frames while loading (frame {})",
                    gap.as_millis(),
                    self.frames
                );
            }
        }
        // The first frames build pipelines and upload meshes: not representative.
        if self.frames > WARMUP_FRAMES
            && let Some(cpu) = frame.info().cpu_usage
        {
            self.frame_timer.add_sample(cpu * 1000.0);
        }
        self.poll_loader(&ctx);
        self.poll_model(&ctx);
        self.poll_dialog(&ctx);
        self.poll_export();
        self.handle_dropped_files(&ctx);
        self.handle_shortcuts(&ctx);
        self.update_title(&ctx);

        egui::Panel::top("menu_bar")
            .frame(
                egui::Frame::side_top_panel(&ctx.global_style())
                    .inner_margin(egui::Margin::symmetric(8, 4)),
            )
            .show(ui, |ui| self.menu_bar(ui));

        if self.recovered.is_some() {
            egui::Panel::top("restore_bar")
                .frame(
                    egui::Frame::side_top_panel(&ctx.global_style())
                        .fill(Color32::from_rgb(40, 44, 30))
                        .inner_margin(egui::Margin::symmetric(10, 6)),
                )
                .show(ui, |ui| self.restore_bar(ui));
        }

        if self.switch_offer.is_some() {
            egui::Panel::top("switch_bar")
                .frame(
                    egui::Frame::side_top_panel(&ctx.global_style())
                        .fill(Color32::from_rgb(44, 38, 28))
                        .inner_margin(egui::Margin::symmetric(10, 6)),
                )
                .show(ui, |ui| self.switch_bar(ui));
        }

        egui::Panel::bottom("status_bar")
            .frame(
                egui::Frame::side_top_panel(&ctx.global_style())
                    .fill(Color32::from_rgb(22, 24, 28))
                    .inner_margin(egui::Margin::symmetric(10, 4)),
            )
            .exact_size(26.0)
            .show(ui, |ui| {
                let busy = self.busy_label();
                status::status_bar(
                    ui,
                    &StatusInfo {
                        mesh: self.editor.document.primary.as_deref(),
                        busy,
                        notice: self.editor.notice.as_deref(),
                        frame_ms: self.frame_timer.smoothed_ms(),
                        adapter: self.adapter_label.as_deref(),
                    },
                );
            });

        egui::Panel::left("side_panel")
            .default_size(SIDE_PANEL_WIDTH)
            .min_size(220.0)
            .max_size(520.0)
            .frame(
                egui::Frame::side_top_panel(&ctx.global_style())
                    .inner_margin(egui::Margin::symmetric(10, 6)),
            )
            .show(ui, |ui| self.side_panel(ui));

        egui::CentralPanel::no_frame().show(ui, |ui| self.central_panel(ui, frame));

        self.autosave();
        self.drive_screenshot(&ctx);
        self.log_frame(&ctx, now, frame.info().cpu_usage);
    }

    fn on_exit(&mut self) {
        // A clean exit: nothing to restore next time.
        self.autosave.remove();
    }

    fn clear_color(&self, _visuals: &egui::Visuals) -> [f32; 4] {
        Color32::from_rgb(18, 19, 22).to_normalized_gamma_f32()
    }
}

/// Default width of the side panel, in points.
pub const SIDE_PANEL_WIDTH: f32 = 310.0;

/// Dark theme with a blue accent; the monospace font (Hack) backs up the proportional
/// one for symbols it lacks (arrows, box drawing, warning sign).
fn apply_theme(ctx: &egui::Context) {
    let mut fonts = egui::FontDefinitions::default();
    if let Some(family) = fonts.families.get_mut(&egui::FontFamily::Proportional) {
        let at = family.len().min(1);
        family.insert(at, "Hack".to_owned());
    }
    ctx.set_fonts(fonts);
    ctx.set_theme(egui::Theme::Dark);
    ctx.style_mut_of(egui::Theme::Dark, |style| {
        let v = &mut style.visuals;
        v.panel_fill = Color32::from_rgb(30, 32, 36);
        v.window_fill = Color32::from_rgb(34, 36, 41);
        v.extreme_bg_color = Color32::from_rgb(20, 21, 24);
        v.faint_bg_color = Color32::from_rgb(36, 38, 43);
        v.selection.bg_fill = crate::panels::accent().gamma_multiply(0.6);
        v.selection.stroke = Stroke::new(1.0, crate::panels::accent());
        v.hyperlink_color = crate::panels::accent();
        v.widgets.noninteractive.bg_stroke = Stroke::new(1.0, Color32::from_gray(52));
        style.spacing.item_spacing = Vec2::new(8.0, 5.0);
        style.spacing.button_padding = Vec2::new(8.0, 3.0);
    });
}
