//! The eframe application: window setup, panels, menus, shortcuts, drag-and-drop, the
//! file dialog, error toasts and the `--screenshot` mode.
//!
//! UI code never mutates the document directly: it sends [`Command`]s to the
//! [`Editor`] and runs the [`Effect`]s that come back (background loads).

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow, bail};
use eframe::wgpu;
use egui::{Color32, CornerRadius, Key, KeyboardShortcut, Modifiers, RichText, Stroke, Vec2};

use crate::cli::{CliOptions, PresetArg};
use crate::commands::{Command, Editor, Effect};
use crate::document::{Document, MeshEntry, MeshSource, Slot, UnitSetting};
use crate::loader::Loader;
use crate::model::{ModelEvent, ModelOptions, ModelWorker};
use crate::runtime::RuntimeInfo;
use crate::status::{self, FrameTimer, StatusInfo, format_count, format_duration, format_size_mm};
use crate::viewport::{Viewport, ViewportOptions};

/// File extensions the loaders understand.
pub const MESH_EXTENSIONS: [&str; 4] = ["obj", "ply", "glb", "gltf"];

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

/// A file dialog running on its own thread.
struct PendingDialog {
    slot: Slot,
    started: Instant,
    rx: Receiver<Option<PathBuf>>,
}

/// The mien editor.
pub struct MienApp {
    editor: Editor,
    loader: Loader,
    viewport: Option<Viewport>,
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
    screenshot: Option<ScreenshotJob>,
    /// Last title sent to the window (sent again only when it changes).
    window_title: String,
    /// Frames drawn so far.
    frames: u64,
    /// When the previous frame started (to spot stalls).
    last_frame: Option<Instant>,
    /// The thread that owns the model bundle and evaluates codes.
    model_worker: Option<ModelWorker>,
    model_options: ModelOptions,
    /// The default model is still opening.
    model_pending: bool,
    /// Why the model could not be opened.
    model_error: Option<String>,
    /// Decoded positions and normals not yet on the GPU (generation, positions, normals).
    model_positions: Option<(u64, Vec<glam::Vec3>, Vec<glam::Vec3>)>,
    /// Newest generation shown.
    model_shown: u64,
    /// Model panel state.
    model_ui: ModelUi,
    /// `--preset`, applied once the model opens.
    start_preset: Option<PresetArg>,
    /// Newest generation put on the GPU, and the frame it was put there.
    model_applied: (u64, u64),
}

/// State of the Model panel widgets (not part of the document).
#[derive(Debug, Clone, PartialEq)]
struct ModelUi {
    /// Selected emotion preset name.
    preset: Option<String>,
    /// Preset intensity (0 = prior mean, 1 = the preset).
    intensity: f32,
    /// Seed of the next "Randomize".
    seed: u64,
}

impl Default for ModelUi {
    fn default() -> Self {
        Self {
            preset: None,
            intensity: 1.0,
            seed: 1,
        }
    }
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

        let mut app = Self {
            editor: Editor::new(Document::with_default_face(), options.cli.units),
            loader: Loader::default(),
            viewport,
            viewport_error,
            adapter_label,
            frame_timer: FrameTimer::default(),
            path_text: String::new(),
            path_field_focus: false,
            dialog: None,
            dialog_unavailable: false,
            window_title: "mien".to_owned(),
            frames: 0,
            last_frame: None,
            model_worker: None,
            model_options: options.model.clone(),
            model_pending: false,
            model_error: None,
            model_positions: None,
            model_shown: 0,
            model_ui: ModelUi::default(),
            start_preset: options.cli.preset.clone(),
            model_applied: (0, 0),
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
        if let Some(path) = options.cli.path {
            app.path_text = path.display().to_string();
            app.command(
                &cc.egui_ctx,
                Command::OpenFile {
                    path,
                    slot: Slot::Primary,
                },
            );
        } else {
            app.open_default_model(&cc.egui_ctx);
        }
        Ok(app)
    }

    /// Starts the model worker on the default bundle; on failure the procedural face
    /// stays and the error is shown.
    fn open_default_model(&mut self, ctx: &egui::Context) {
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
        let repaint_ctx = ctx.clone();
        match ModelWorker::spawn(dir, self.model_options.clone(), move || {
            repaint_ctx.request_repaint()
        }) {
            Ok(worker) => {
                self.model_worker = Some(worker);
                self.model_pending = true;
            }
            Err(e) => {
                self.model_error = Some(format!("{e:#}"));
                self.editor.report_error(&e);
            }
        }
    }

    /// Takes what the model worker sent since the last frame.
    fn poll_model(&mut self, ctx: &egui::Context) {
        let Some(worker) = &self.model_worker else {
            return;
        };
        let latest = worker.latest_generation();
        for event in worker.poll() {
            match event {
                ModelEvent::Opened { info, entry, codes } => {
                    self.model_pending = false;
                    let entry = Arc::new(entry);
                    self.editor.set_model(info, codes, entry.id);
                    // Replace the procedural face (not an undo step); a file the user
                    // opened meanwhile stays.
                    let replace = self
                        .editor
                        .document
                        .primary
                        .as_ref()
                        .is_none_or(|e| matches!(e.source, MeshSource::Builtin(_)));
                    if replace {
                        self.editor.document.primary = Some(entry);
                        self.run_effects(ctx, vec![Effect::MeshChanged(Slot::Primary)]);
                    }
                    if let Some(arg) = self.start_preset.take() {
                        self.apply_start_preset(ctx, &arg);
                    }
                }
                ModelEvent::OpenFailed(e) => {
                    self.model_pending = false;
                    log::error!("{e:#}");
                    self.model_error = Some(format!("{e:#}"));
                    self.editor.report_error(&e.context(
                        "The default model could not be opened; showing the procedural face",
                    ));
                }
                ModelEvent::Decoded {
                    generation,
                    positions,
                    normals,
                } => {
                    if generation >= self.model_shown {
                        self.model_shown = generation;
                        self.model_positions = Some((generation, positions, normals));
                    }
                }
                ModelEvent::DecodeFailed { generation, error } => {
                    log::error!("model evaluation {generation} failed: {error:#}");
                    // The face stays; nothing more will come for this request.
                    self.model_applied = (generation, self.frames);
                    if generation == latest {
                        self.editor
                            .report_error(&error.context("Could not evaluate the model"));
                    }
                }
            }
        }
    }

    /// Applies `--preset` (an undoable step like the panel's presets).
    fn apply_start_preset(&mut self, ctx: &egui::Context, arg: &PresetArg) {
        let Some(model) = &self.editor.model else {
            return;
        };
        let result = model
            .info
            .presets
            .iter()
            .find(|p| p.name == arg.name)
            .ok_or_else(|| {
                let known: Vec<&str> = model.info.presets.iter().map(|p| p.name.as_str()).collect();
                anyhow!(
                    "unknown preset {:?}; the model has: {}",
                    arg.name,
                    known.join(", ")
                )
            })
            .and_then(|preset| {
                let mut codes = model.codes.clone();
                codes.apply_preset(preset, arg.intensity)?;
                Ok(codes)
            });
        match result {
            Ok(codes) => {
                if model
                    .info
                    .presets
                    .iter()
                    .any(|p| p.name == arg.name && p.group == "emotion")
                {
                    self.model_ui.preset = Some(arg.name.clone());
                    self.model_ui.intensity = arg.intensity;
                }
                self.command(
                    ctx,
                    Command::SetCodes {
                        codes,
                        label: format!("{} {:.0} %", arg.name, arg.intensity * 100.0),
                        merge: None,
                    },
                );
            }
            Err(e) => {
                let e = e.context("Could not apply --preset");
                log::error!("{e:#}");
                if let Some(job) = &mut self.screenshot
                    && !job.done
                {
                    finish_screenshot(ctx, job, Err(anyhow!("{e:#}")));
                }
                self.editor.report_error(&e);
            }
        }
    }

    /// Whether every requested model evaluation is on screen (for `--screenshot`).
    fn model_settled(&self) -> bool {
        let Some(worker) = &self.model_worker else {
            return true;
        };
        if self.model_pending {
            return false;
        }
        let latest = worker.latest_generation();
        latest == 0
            || (self.model_applied.0 == latest
                && self.frames >= self.model_applied.1 + u64::from(SCREENSHOT_SETTLE_FRAMES))
    }

    /// Puts decoded positions on the GPU (fast path) once the model entry is uploaded.
    fn apply_model_positions(&mut self, ctx: &egui::Context, frame: &eframe::Frame) {
        let (Some(viewport), Some(rs), Some(model)) = (
            &mut self.viewport,
            frame.wgpu_render_state(),
            &self.editor.model,
        ) else {
            return;
        };
        let Some((generation, positions, normals)) = &self.model_positions else {
            return;
        };
        if !self.editor.primary_is_model() {
            // Nothing to show them on (another mesh is in the viewport).
            self.model_applied = (*generation, self.frames);
            self.model_positions = None;
            return;
        }
        match viewport.update_primary_positions(rs, model.entry_id, positions, normals) {
            Ok(true) => {
                self.model_applied = (*generation, self.frames);
                if let (Some((_, p, n)), Some(worker)) =
                    (self.model_positions.take(), &self.model_worker)
                {
                    worker.recycle(p, n);
                }
            }
            Ok(false) => ctx.request_repaint(),
            Err(e) => {
                log::error!("{e:#}");
                self.model_applied = (*generation, self.frames);
                self.model_positions = None;
                self.editor.report_error(&e);
            }
        }
    }

    /// Applies a command and runs its effects.
    fn command(&mut self, ctx: &egui::Context, command: Command) {
        let effects = self.editor.apply(command);
        self.run_effects(ctx, effects);
    }

    fn run_effects(&mut self, ctx: &egui::Context, effects: Vec<Effect>) {
        for effect in effects {
            match effect {
                Effect::StartLoad(request) => {
                    let ctx = ctx.clone();
                    self.loader.spawn(request, move || ctx.request_repaint());
                }
                Effect::MeshChanged(slot) => {
                    if slot == Slot::Primary
                        && let Some(v) = &mut self.viewport
                    {
                        v.request_frame_all();
                    }
                }
                Effect::DecodeModel(codes) => match &mut self.model_worker {
                    Some(worker) => {
                        if let Err(e) = worker.request(codes) {
                            self.editor.report_error(&e);
                        }
                    }
                    None => self
                        .editor
                        .report_error(&anyhow!("the model is not running; the face was kept")),
                },
            }
        }
    }

    /// Camera moves (not edits: they are not recorded for undo).
    fn camera_action(&mut self, action: CameraAction) {
        let Some(v) = &mut self.viewport else { return };
        match action {
            CameraAction::FrameAll => v.request_frame_all(),
            CameraAction::Front => v.front_view(),
            CameraAction::Side => v.side_view(),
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

    /// Opens a path typed by the user or dropped on the window.
    fn open_path(&mut self, ctx: &egui::Context, path: PathBuf, slot: Slot) {
        self.path_text = path.display().to_string();
        self.command(ctx, Command::OpenFile { path, slot });
    }

    fn open_dialog(&mut self, slot: Slot) {
        if self.dialog.is_some() {
            return;
        }
        let (tx, rx) = channel();
        let spawned = std::thread::Builder::new()
            .name("mien-file-dialog".to_owned())
            .spawn(move || {
                let picked = rfd::FileDialog::new()
                    .set_title("Open mesh")
                    .add_filter("Meshes (OBJ, PLY, GLB, glTF)", &MESH_EXTENSIONS)
                    .add_filter("All files", &["*"])
                    .pick_file();
                let _ = tx.send(picked);
            });
        match spawned {
            Ok(_) => {
                self.dialog = Some(PendingDialog {
                    slot,
                    started: Instant::now(),
                    rx,
                });
            }
            Err(e) => {
                log::warn!("could not start the file dialog: {e}");
                self.dialog_unavailable = true;
                self.path_field_focus = true;
            }
        }
    }

    fn poll_dialog(&mut self, ctx: &egui::Context) {
        let Some(dialog) = &self.dialog else { return };
        match dialog.rx.try_recv() {
            Ok(Some(path)) => {
                let slot = dialog.slot;
                self.dialog = None;
                self.dialog_unavailable = false;
                self.open_path(ctx, path, slot);
            }
            Ok(None) => {
                // A dialog that "returns" within half a second was never shown: most
                // likely no desktop portal is running. Offer the path field instead.
                if dialog.started.elapsed() < Duration::from_millis(500) {
                    self.dialog_unavailable = true;
                    self.path_field_focus = true;
                }
                self.dialog = None;
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => {
                ctx.request_repaint_after(Duration::from_millis(100));
            }
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                self.dialog = None;
                self.dialog_unavailable = true;
                self.path_field_focus = true;
            }
        }
    }

    fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        // First file → mesh, a second one → overlay.
        for (i, path) in dropped.into_iter().take(2).enumerate() {
            let slot = if i == 0 { Slot::Primary } else { Slot::Overlay };
            self.open_path(ctx, path, slot);
        }
    }

    fn handle_shortcuts(&mut self, ctx: &egui::Context) {
        let open = KeyboardShortcut::new(Modifiers::COMMAND, Key::O);
        let undo = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
        let redo = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
        let redo_y = KeyboardShortcut::new(Modifiers::COMMAND, Key::Y);
        if ctx.input_mut(|i| i.consume_shortcut(&open)) {
            self.open_dialog(Slot::Primary);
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
        if self.loader.is_busy() {
            // Keep the spinner turning.
            ctx.request_repaint_after(Duration::from_millis(50));
        }
    }

    fn busy_label(&self) -> Option<String> {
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

    // ---------------------------------------------------------------------------------
    // Panels

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui
                    .add(egui::Button::new("Open…").shortcut_text("Ctrl+O"))
                    .clicked()
                {
                    self.open_dialog(Slot::Primary);
                }
                if ui.button("Open overlay…").clicked() {
                    self.open_dialog(Slot::Overlay);
                }
                if ui
                    .add_enabled(
                        self.editor.document.overlay.is_some(),
                        egui::Button::new("Close overlay"),
                    )
                    .clicked()
                {
                    self.command(
                        &ctx,
                        Command::ReplaceMesh {
                            slot: Slot::Overlay,
                            entry: None,
                        },
                    );
                }
                ui.separator();
                if ui.button("Quit").clicked() {
                    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("Edit", |ui| {
                let undo_text = match self.editor.undo_label() {
                    Some(l) => format!("Undo: {l}"),
                    None => "Undo".to_owned(),
                };
                if ui
                    .add_enabled(
                        self.editor.can_undo(),
                        egui::Button::new(undo_text).shortcut_text("Ctrl+Z"),
                    )
                    .clicked()
                {
                    self.undo(&ctx);
                }
                let redo_text = match self.editor.redo_label() {
                    Some(l) => format!("Redo: {l}"),
                    None => "Redo".to_owned(),
                };
                if ui
                    .add_enabled(
                        self.editor.can_redo(),
                        egui::Button::new(redo_text).shortcut_text("Ctrl+Shift+Z"),
                    )
                    .clicked()
                {
                    self.redo(&ctx);
                }
            });
            ui.menu_button("View", |ui| {
                let has_viewport = self.viewport.is_some();
                if ui
                    .add_enabled(
                        has_viewport,
                        egui::Button::new("Frame all").shortcut_text("F"),
                    )
                    .clicked()
                {
                    self.camera_action(CameraAction::FrameAll);
                }
                if ui
                    .add_enabled(
                        has_viewport,
                        egui::Button::new("Front view").shortcut_text("1"),
                    )
                    .clicked()
                {
                    self.camera_action(CameraAction::Front);
                }
                if ui
                    .add_enabled(
                        has_viewport,
                        egui::Button::new("Side view").shortcut_text("3"),
                    )
                    .clicked()
                {
                    self.camera_action(CameraAction::Side);
                }
                ui.separator();
                let mut wire = self.editor.view.wireframe;
                if ui.checkbox(&mut wire, "Wireframe  (W)").changed() {
                    self.command(&ctx, Command::SetWireframe(wire));
                }
                let has_overlay = self.editor.document.overlay.is_some();
                let mut overlay = self.editor.view.show_overlay && has_overlay;
                if ui
                    .add_enabled(
                        has_overlay,
                        egui::Checkbox::new(&mut overlay, "Overlay  (O)"),
                    )
                    .changed()
                {
                    self.command(&ctx, Command::SetShowOverlay(overlay));
                }
            });
        });
    }

    fn side_panel(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::ScrollArea::vertical().show(ui, |ui| {
            ui.add_space(4.0);
            section(ui, "File", |ui| self.file_section(ui, &ctx));
            section(ui, "Model", |ui| self.model_section(ui, &ctx));
            section(ui, "View", |ui| self.view_section(ui, &ctx));
            section(ui, "Mesh info", |ui| {
                match self.editor.document.primary.clone() {
                    Some(entry) => mesh_info(ui, &entry, "mesh_info_primary"),
                    None => {
                        ui.weak("No mesh loaded.");
                    }
                }
                if let Some(overlay) = self.editor.document.overlay.clone() {
                    ui.add_space(6.0);
                    ui.label(RichText::new("Overlay").strong());
                    mesh_info(ui, &overlay, "mesh_info_overlay");
                }
            });
        });
    }

    fn file_section(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        let dialog_open = self.dialog.is_some();
        ui.horizontal(|ui| {
            if ui
                .add_enabled(!dialog_open, egui::Button::new("Open…"))
                .on_hover_text(
                    "Open an OBJ, PLY, GLB or glTF file (Ctrl+O); or drop one on the window",
                )
                .clicked()
            {
                self.open_dialog(Slot::Primary);
            }
            if ui
                .add_enabled(!dialog_open, egui::Button::new("Overlay…"))
                .on_hover_text("Open a second mesh drawn translucently on top")
                .clicked()
            {
                self.open_dialog(Slot::Overlay);
            }
            if dialog_open {
                ui.add(egui::Spinner::new().size(14.0));
            }
        });
        if self.dialog_unavailable {
            ui.label(
                RichText::new("No file dialog is available here — type a path:")
                    .small()
                    .color(Color32::from_rgb(230, 180, 90)),
            );
        }
        // Button on the right, the field takes exactly the rest (a field sized from
        // `available_width` before the button would grow the panel every frame).
        let row = Vec2::new(ui.available_width(), ui.spacing().interact_size.y);
        ui.allocate_ui_with_layout(
            row,
            egui::Layout::right_to_left(egui::Align::Center),
            |ui| {
                let can_open = !self.path_text.trim().is_empty();
                let clicked = ui
                    .add_enabled(can_open, egui::Button::new("Open"))
                    .on_hover_text("Open the typed path")
                    .clicked();
                let field = egui::TextEdit::singleline(&mut self.path_text)
                    .hint_text("/path/to/mesh.ply")
                    .desired_width(ui.available_width());
                let response = ui.add(field);
                if self.path_field_focus {
                    response.request_focus();
                    self.path_field_focus = false;
                }
                let enter = response.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
                if (enter || clicked) && can_open {
                    let path = PathBuf::from(self.path_text.trim());
                    self.open_path(ctx, path, Slot::Primary);
                }
            },
        );

        ui.add_space(6.0);
        egui::Grid::new("units_grid")
            .num_columns(2)
            .spacing([8.0, 4.0])
            .show(ui, |ui| {
                ui.label("Units");
                let mut chosen = self.editor.units;
                egui::ComboBox::from_id_salt("units_combo")
                    .selected_text(chosen.label())
                    .width(80.0)
                    .show_ui(ui, |ui| {
                        for setting in UnitSetting::ALL {
                            ui.selectable_value(&mut chosen, setting, setting.label());
                        }
                    })
                    .response
                    .on_hover_text(
                        "Length unit of the file. Auto detects it from the size of the mesh; \
                         everything inside mien is millimetres.",
                    );
                if chosen != self.editor.units {
                    self.command(ctx, Command::SetUnits(chosen));
                }
                ui.end_row();
                if let Some(entry) = &self.editor.document.primary {
                    ui.label("");
                    ui.label(RichText::new(entry.units.describe()).small().weak());
                    ui.end_row();
                }
            });

        if let Some(label) = self.busy_label() {
            ui.add_space(4.0);
            ui.horizontal(|ui| {
                ui.add(egui::Spinner::new().size(14.0));
                ui.label(label);
            });
        }
    }

    fn model_section(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        let Some(model) = self.editor.model.clone() else {
            if self.model_pending {
                ui.horizontal(|ui| {
                    ui.add(egui::Spinner::new().size(14.0));
                    ui.label("Opening the default model…");
                });
            } else if let Some(e) = &self.model_error {
                ui.label(
                    RichText::new(format!("No model: {e}"))
                        .small()
                        .color(Color32::from_rgb(230, 150, 110)),
                );
            } else {
                ui.weak("No model open (a mesh file was given).");
            }
            return;
        };
        let info = &model.info;
        egui::Grid::new("model_info")
            .num_columns(2)
            .spacing([12.0, 3.0])
            .show(ui, |ui| {
                ui.label(RichText::new("Bundle").weak());
                ui.add(egui::Label::new(info.name.as_str()).truncate())
                    .on_hover_text(info.dir.display().to_string());
                ui.end_row();
                ui.label(RichText::new("Decoder").weak());
                ui.label(info.backend.as_str());
                ui.end_row();
            });
        if !self.editor.primary_is_model() {
            ui.label(
                RichText::new("The viewport shows another mesh; edits apply to the model.")
                    .small()
                    .weak(),
            );
        }

        let mut commands: Vec<Command> = Vec::new();
        let mut errors: Vec<anyhow::Error> = Vec::new();
        let mut end_merge = false;
        let codes = &model.codes;
        let sigma = self.model_options.slider_sigma;
        for (fi, factor) in info.space.factors().iter().enumerate() {
            let name = factor.name.as_str();
            egui::CollapsingHeader::new(format!("{name} ({})", factor.dim()))
                .id_salt(("model_factor", fi))
                .default_open(true)
                .show(ui, |ui| {
                    ui.horizontal(|ui| {
                        if ui
                            .button("Reset")
                            .on_hover_text("Back to the prior mean")
                            .clicked()
                        {
                            let mut c = codes.clone();
                            match c.set_factor(name, &factor.mean) {
                                Ok(()) => commands.push(Command::SetCodes {
                                    codes: c,
                                    label: format!("reset {name}"),
                                    merge: None,
                                }),
                                Err(e) => errors.push(anyhow!(e)),
                            }
                        }
                        if ui
                            .button("Randomize")
                            .on_hover_text("A sample of the prior (within 3 σ)")
                            .clicked()
                        {
                            let mut c = codes.clone();
                            let options = mien_model::RandomOptions {
                                seed: self.model_ui.seed,
                                ..Default::default()
                            };
                            self.model_ui.seed = self.model_ui.seed.wrapping_add(1);
                            match c.randomize_factor(name, &options) {
                                Ok(()) => commands.push(Command::SetCodes {
                                    codes: c,
                                    label: format!("randomize {name}"),
                                    merge: None,
                                }),
                                Err(e) => errors.push(anyhow!(e)),
                            }
                        }
                    });
                    let values = &codes.values()[fi];
                    let shown = factor.dim().min(self.model_options.slider_components);
                    let prior = factor.mean.iter().zip(&factor.std);
                    for (k, (&value, (&m, &s))) in values.iter().zip(prior).take(shown).enumerate()
                    {
                        let z_before = (value - m) / s;
                        let mut z = z_before;
                        // Values outside the range (presets, random samples) stay as they
                        // are until the user moves the slider.
                        let response = ui.add(
                            egui::Slider::new(&mut z, -sigma..=sigma)
                                .clamping(egui::SliderClamping::Edits)
                                .text(format!("{name} {k}"))
                                .suffix(" σ")
                                .fixed_decimals(2),
                        );
                        if response.changed() && z != z_before {
                            let mut c = codes.clone();
                            match c.set_component(name, k, m + z * s) {
                                Ok(()) => commands.push(Command::SetCodes {
                                    codes: c,
                                    label: format!("{name} {k}"),
                                    merge: Some(format!("{name}/{k}")),
                                }),
                                Err(e) => errors.push(anyhow!(e)),
                            }
                        }
                        if response.drag_stopped() {
                            end_merge = true;
                        }
                    }
                    if factor.dim() > shown {
                        ui.label(
                            RichText::new(format!(
                                "{} more components not shown",
                                factor.dim() - shown
                            ))
                            .small()
                            .weak(),
                        );
                    }
                });
        }

        // Emotion presets.
        let emotions: Vec<&mien_model::Preset> = info
            .presets
            .iter()
            .filter(|p| p.group == "emotion")
            .collect();
        if !emotions.is_empty() {
            ui.add_space(4.0);
            ui.label(RichText::new("Emotion").strong());
            let mut chosen = self.model_ui.preset.clone();
            egui::ComboBox::from_id_salt("emotion_preset")
                .selected_text(chosen.as_deref().unwrap_or("choose…"))
                .width(140.0)
                .show_ui(ui, |ui| {
                    for p in &emotions {
                        ui.selectable_value(&mut chosen, Some(p.name.clone()), p.name.as_str())
                            .on_hover_text(p.description.as_str());
                    }
                });
            let mut intensity = self.model_ui.intensity;
            let response = ui.add(
                egui::Slider::new(&mut intensity, 0.0..=1.5)
                    .clamping(egui::SliderClamping::Edits)
                    .text("intensity")
                    .fixed_decimals(2),
            );
            if response.drag_stopped() {
                end_merge = true;
            }
            let preset_changed = chosen != self.model_ui.preset;
            let intensity_changed = response.changed() && intensity != self.model_ui.intensity;
            self.model_ui.preset = chosen;
            self.model_ui.intensity = intensity;
            if (preset_changed || intensity_changed)
                && let Some(preset) = emotions
                    .iter()
                    .find(|p| Some(&p.name) == self.model_ui.preset.as_ref())
            {
                let mut c = codes.clone();
                match c.apply_preset(preset, intensity) {
                    Ok(()) => commands.push(Command::SetCodes {
                        codes: c,
                        label: format!("{} {:.0} %", preset.name, intensity * 100.0),
                        merge: (!preset_changed).then(|| "preset intensity".to_owned()),
                    }),
                    Err(e) => errors.push(anyhow!(e)),
                }
            }
        }

        for e in errors {
            self.editor
                .report_error(&e.context("Invalid model code; the face was kept"));
        }
        for command in commands {
            self.command(ctx, command);
        }
        if end_merge {
            self.editor.end_merge();
        }
    }

    fn view_section(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        ui.horizontal(|ui| {
            let enabled = self.viewport.is_some();
            if ui
                .add_enabled(enabled, egui::Button::new("Frame all"))
                .on_hover_text("F")
                .clicked()
            {
                self.camera_action(CameraAction::FrameAll);
            }
            if ui
                .add_enabled(enabled, egui::Button::new("Front"))
                .on_hover_text("1")
                .clicked()
            {
                self.camera_action(CameraAction::Front);
            }
            if ui
                .add_enabled(enabled, egui::Button::new("Side"))
                .on_hover_text("3")
                .clicked()
            {
                self.camera_action(CameraAction::Side);
            }
        });
        let mut wire = self.editor.view.wireframe;
        if ui
            .checkbox(&mut wire, "Wireframe")
            .on_hover_text("W")
            .changed()
        {
            self.command(ctx, Command::SetWireframe(wire));
        }
        let has_overlay = self.editor.document.overlay.is_some();
        let mut overlay = self.editor.view.show_overlay && has_overlay;
        if ui
            .add_enabled(has_overlay, egui::Checkbox::new(&mut overlay, "Overlay"))
            .on_hover_text("O — show the overlay mesh (File › Open overlay…)")
            .on_disabled_hover_text("No overlay mesh: use Overlay… or drop two files")
            .changed()
        {
            self.command(ctx, Command::SetShowOverlay(overlay));
        }
        ui.add_space(2.0);
        ui.label(
            RichText::new("Left drag: orbit · Right/middle or Shift+left: pan · Wheel: zoom")
                .small()
                .weak(),
        );
    }

    fn central_panel(&mut self, ui: &mut egui::Ui, frame: &eframe::Frame) {
        let ctx = ui.ctx().clone();
        let rect = ui.available_rect_before_wrap();
        match (&mut self.viewport, frame.wgpu_render_state()) {
            (Some(viewport), Some(rs)) => {
                if let Err(e) = viewport.show(ui, rs, &self.editor.document, &self.editor.view) {
                    // Show the failure once per distinct message.
                    let message = format!("{e:#}");
                    if !self.editor.errors.iter().any(|r| r.message() == message) {
                        self.editor.report_error(&e);
                    }
                }
            }
            _ => {
                ui.centered_and_justified(|ui| {
                    ui.label(
                        RichText::new(format!(
                            "The 3D viewport is not available:\n{}",
                            self.viewport_error.as_deref().unwrap_or("no GPU")
                        ))
                        .color(Color32::from_rgb(230, 120, 100)),
                    );
                });
            }
        }

        if self.viewport.is_some() {
            self.viewport_toolbar(&ctx, rect);
        }

        // Loading indicator over the viewport.
        if let Some(label) = self.busy_label() {
            egui::Area::new(egui::Id::unique("loading_badge"))
                .order(egui::Order::Foreground)
                .fixed_pos(rect.left_top() + Vec2::new(12.0, 12.0))
                .interactable(false)
                .show(&ctx, |ui| {
                    badge_frame().show(ui, |ui| {
                        ui.horizontal(|ui| {
                            ui.add(egui::Spinner::new().size(16.0));
                            ui.label(RichText::new(label).color(Color32::from_gray(230)));
                        });
                    });
                });
        }

        // Drop hint while files hover over the window.
        let hovering = ctx.input(|i| !i.raw.hovered_files.is_empty());
        if hovering {
            let painter = ctx.layer_painter(egui::LayerId::new(
                egui::Order::Foreground,
                egui::Id::unique("drop_hint"),
            ));
            painter.rect_filled(rect, 0.0, Color32::from_black_alpha(140));
            painter.rect_stroke(
                rect.shrink(6.0),
                CornerRadius::same(8),
                Stroke::new(2.0, accent()),
                egui::StrokeKind::Inside,
            );
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Drop to open (a second file opens as overlay)",
                egui::FontId::proportional(20.0),
                Color32::WHITE,
            );
        }

        self.error_toasts(&ctx, rect);
    }

    /// Floating buttons at the top centre of the viewport.
    fn viewport_toolbar(&mut self, ctx: &egui::Context, rect: egui::Rect) {
        egui::Area::new(egui::Id::unique("viewport_toolbar"))
            .order(egui::Order::Middle)
            .fixed_pos(rect.center_top() + Vec2::new(0.0, 10.0))
            .pivot(egui::Align2::CENTER_TOP)
            .show(ctx, |ui| {
                badge_frame().show(ui, |ui| {
                    ui.horizontal(|ui| {
                        ui.spacing_mut().item_spacing.x = 4.0;
                        if ui.button("Frame").on_hover_text("Frame all (F)").clicked() {
                            self.camera_action(CameraAction::FrameAll);
                        }
                        if ui.button("Front").on_hover_text("Front view (1)").clicked() {
                            self.camera_action(CameraAction::Front);
                        }
                        if ui.button("Side").on_hover_text("Side view (3)").clicked() {
                            self.camera_action(CameraAction::Side);
                        }
                        ui.separator();
                        let wire = self.editor.view.wireframe;
                        if ui
                            .selectable_label(wire, "Wireframe")
                            .on_hover_text("Toggle wireframe (W)")
                            .clicked()
                        {
                            self.command(ctx, Command::SetWireframe(!wire));
                        }
                        let overlay = self.editor.view.show_overlay;
                        let has_overlay = self.editor.document.overlay.is_some();
                        if ui
                            .add_enabled(
                                has_overlay,
                                egui::Button::selectable(overlay && has_overlay, "Overlay"),
                            )
                            .on_hover_text("Toggle overlay (O)")
                            .on_disabled_hover_text("No overlay mesh loaded")
                            .clicked()
                        {
                            self.command(ctx, Command::SetShowOverlay(!overlay));
                        }
                    });
                });
            });
    }

    fn error_toasts(&mut self, ctx: &egui::Context, rect: egui::Rect) {
        if self.editor.errors.is_empty() {
            return;
        }
        let mut dismiss = Vec::new();
        egui::Area::new(egui::Id::unique("error_toasts"))
            .order(egui::Order::Foreground)
            .fixed_pos(rect.right_top() + Vec2::new(-12.0, 56.0))
            .pivot(egui::Align2::RIGHT_TOP)
            .show(ctx, |ui| {
                ui.set_max_width(460.0_f32.min(rect.width() - 24.0).max(200.0));
                for report in &self.editor.errors {
                    egui::Frame::new()
                        .fill(Color32::from_rgb(58, 24, 26))
                        .stroke(Stroke::new(1.0, Color32::from_rgb(170, 60, 60)))
                        .corner_radius(CornerRadius::same(6))
                        .inner_margin(egui::Margin::same(10))
                        .show(ui, |ui| {
                            ui.horizontal(|ui| {
                                ui.label(
                                    RichText::new("Error")
                                        .strong()
                                        .color(Color32::from_rgb(255, 140, 130)),
                                );
                                ui.with_layout(
                                    egui::Layout::right_to_left(egui::Align::Center),
                                    |ui| {
                                        if ui.small_button("×").on_hover_text("Dismiss").clicked()
                                        {
                                            dismiss.push(report.id);
                                        }
                                        if ui
                                            .small_button("Copy")
                                            .on_hover_text("Copy the message")
                                            .clicked()
                                        {
                                            ui.ctx().copy_text(report.message());
                                        }
                                    },
                                );
                            });
                            ui.label(RichText::new(&report.title).color(Color32::WHITE));
                            for cause in report.chain.iter().skip(1) {
                                ui.label(
                                    RichText::new(format!("↳ {cause}"))
                                        .small()
                                        .color(Color32::from_gray(210)),
                                );
                            }
                        });
                    ui.add_space(6.0);
                }
            });
        for id in dismiss {
            self.editor.dismiss_error(id);
        }
    }

    // ---------------------------------------------------------------------------------
    // Screenshot mode

    fn drive_screenshot(&mut self, ctx: &egui::Context) {
        let model_settled = self.model_settled();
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
        let ready = !self.editor.is_loading()
            && model_settled
            && self.editor.document.primary.as_ref().is_some_and(|entry| {
                self.viewport
                    .as_ref()
                    .is_some_and(|v| v.frames_drawn_with(entry.id) >= SCREENSHOT_SETTLE_FRAMES)
            });
        if ready {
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
        self.apply_model_positions(&ctx, frame);
        self.poll_dialog(&ctx);
        self.handle_dropped_files(&ctx);
        self.handle_shortcuts(&ctx);

        let title = match &self.editor.document.primary {
            Some(e) if e.path().is_some() => format!("{} — mien", e.name),
            _ => "mien".to_owned(),
        };
        if title != self.window_title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.window_title = title;
        }

        egui::Panel::top("menu_bar")
            .frame(
                egui::Frame::side_top_panel(&ctx.global_style())
                    .inner_margin(egui::Margin::symmetric(8, 4)),
            )
            .show(ui, |ui| self.menu_bar(ui));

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
                        frame_ms: self.frame_timer.smoothed_ms(),
                        adapter: self.adapter_label.as_deref(),
                    },
                );
            });

        egui::Panel::left("side_panel")
            .default_size(310.0)
            .min_size(220.0)
            .max_size(480.0)
            .frame(
                egui::Frame::side_top_panel(&ctx.global_style())
                    .inner_margin(egui::Margin::symmetric(10, 6)),
            )
            .show(ui, |ui| self.side_panel(ui));

        egui::CentralPanel::no_frame().show(ui, |ui| self.central_panel(ui, frame));

        self.drive_screenshot(&ctx);
    }

    fn clear_color(&self, _visuals: &egui::Visuals) -> [f32; 4] {
        Color32::from_rgb(18, 19, 22).to_normalized_gamma_f32()
    }
}

/// A titled, collapsible side-panel section.
fn section(ui: &mut egui::Ui, title: &str, add: impl FnOnce(&mut egui::Ui)) {
    egui::CollapsingHeader::new(RichText::new(title).strong().size(14.0))
        .default_open(true)
        .show(ui, |ui| {
            ui.add_space(2.0);
            add(ui);
            ui.add_space(4.0);
        });
    ui.separator();
}

fn mesh_info(ui: &mut egui::Ui, entry: &MeshEntry, id: &str) {
    egui::Grid::new(id)
        .num_columns(2)
        .spacing([12.0, 3.0])
        .striped(true)
        .show(ui, |ui| {
            // Values truncate (full text on hover) so long ones never widen the panel.
            let row = |ui: &mut egui::Ui, k: &str, v: String| {
                ui.label(RichText::new(k).weak());
                ui.add(egui::Label::new(v.as_str()).truncate())
                    .on_hover_text(v);
                ui.end_row();
            };
            row(ui, "Name", entry.name.clone());
            let source = match entry.path() {
                Some(p) => p.display().to_string(),
                None => "built-in".to_owned(),
            };
            row(ui, "Source", source);
            row(ui, "Vertices", format_count(entry.mesh.vertex_count()));
            row(ui, "Triangles", format_count(entry.mesh.triangle_count()));
            if let Some(b) = entry.bounds {
                row(ui, "Size", format_size_mm(b.size()));
            }
            row(ui, "Units", entry.units.describe());
            let mut attrs = Vec::new();
            if entry.mesh.normals.is_some() {
                attrs.push("normals");
            }
            if entry.mesh.uvs.is_some() {
                attrs.push("UVs");
            }
            if entry.mesh.tangents.is_some() {
                attrs.push("tangents");
            }
            if entry.mesh.colors.is_some() {
                attrs.push("colours");
            }
            row(
                ui,
                "Attributes",
                if attrs.is_empty() {
                    "positions only".to_owned()
                } else {
                    attrs.join(", ")
                },
            );
            if entry.path().is_some() {
                row(ui, "Load time", format_duration(entry.load_time));
            }
        });
    for w in &entry.warnings {
        ui.label(
            RichText::new(format!("Warning: {w}"))
                .small()
                .color(Color32::from_rgb(230, 180, 90)),
        );
    }
}

fn accent() -> Color32 {
    Color32::from_rgb(86, 156, 214)
}

fn badge_frame() -> egui::Frame {
    egui::Frame::new()
        .fill(Color32::from_rgba_unmultiplied(20, 22, 26, 220))
        .stroke(Stroke::new(1.0, Color32::from_gray(70)))
        .corner_radius(CornerRadius::same(6))
        .inner_margin(egui::Margin::symmetric(10, 6))
}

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
        v.selection.bg_fill = accent().gamma_multiply(0.6);
        v.selection.stroke = Stroke::new(1.0, accent());
        v.hyperlink_color = accent();
        v.widgets.noninteractive.bg_stroke = Stroke::new(1.0, Color32::from_gray(52));
        style.spacing.item_spacing = Vec2::new(8.0, 5.0);
        style.spacing.button_padding = Vec2::new(8.0, 3.0);
    });
}
