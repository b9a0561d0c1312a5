//! The eframe application ([`MienApp`]): window setup, the frame loop, commands and
//! their effects. Its parts: shortcuts and dropped files (`input`), the model host's
//! events (`model_events`), the menu bar (`menus`), the side panel (`side_panel`,
//! with the Model and Faces sections in [`panels`]), the central views (`central`,
//! their toolbar row in `toolbar`, the 3D widget in [`viewport`] and its preview
//! scheduling in [`preview`]), error toasts and offers (`notices`), files, sessions,
//! bundles and exports (`documents`, native dialogs in [`dialogs`]), the status bar
//! ([`status`]), the Photo tool ([`photo`]: a dropped image → the fitted face and its
//! normal map), the theme (`theme`) and the test and benchmark hooks (`hooks`:
//! `--screenshot`, the frame log of [`frame_log`]).
//!
//! The only layer that uses egui and eframe; it reads [`crate::editor`] and
//! [`crate::model`] and changes them only through commands.
//!
//! UI code never mutates the document directly: it sends [`Command`]s to the
//! [`Editor`] and runs the [`Effect`]s that come back (background loads, decodes).

mod central;
pub mod dialogs;
mod documents;
pub mod frame_log;
mod hooks;
mod input;
mod menus;
mod model_events;
mod notices;
pub mod panels;
pub mod photo;
pub mod preview;
mod registration;
mod side_panel;
pub mod status;
mod theme;
mod toolbar;
pub mod viewport;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow, bail};
use eframe::wgpu;
use egui::{Color32, Vec2};

use crate::cli::{CliOptions, PresetArg};
use crate::editor::autosave::{Autosave, AutosaveOptions, Recovered};
use crate::editor::commands::{Command, Editor, Effect};
use crate::editor::document::{Document, Slot};
use crate::editor::export::ExportJob;
use crate::editor::loader::Loader;
use crate::model::ModelOptions;
use crate::model::bundles::BundleListing;
use crate::model::host::ModelHost;
use crate::runtime::RuntimeInfo;
use crate::ui::dialogs::PendingDialog;
use crate::ui::panels::PanelOutput;
use crate::ui::panels::faces_panel::FacesPanelState;
use crate::ui::panels::model_panel::ModelPanelState;
use crate::ui::status::{FrameTimer, StatusInfo};
use crate::ui::viewport::{Viewport, ViewportOptions};

pub use crate::ui::dialogs::MESH_EXTENSIONS;
pub use hooks::{SCREENSHOT_TIMEOUT, save_color_image};
use hooks::{ScreenshotJob, TestHooks, finish_screenshot, start_watchdog};

/// Frames ignored by the frame-time display (pipeline creation, first uploads).
const WARMUP_FRAMES: u64 = 3;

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

/// Camera shortcuts shared by the menu, the side panel, the toolbar and the keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CameraAction {
    FrameAll,
    Front,
    Side,
}

impl CameraAction {
    const ALL: [CameraAction; 3] = [
        CameraAction::FrameAll,
        CameraAction::Front,
        CameraAction::Side,
    ];

    /// The label in the View menu.
    fn menu_label(self) -> &'static str {
        match self {
            CameraAction::FrameAll => "Frame all",
            CameraAction::Front => "Front view",
            CameraAction::Side => "Side view",
        }
    }

    /// The short label of a button.
    fn button_label(self) -> &'static str {
        match self {
            CameraAction::FrameAll => "Frame",
            CameraAction::Front => "Front",
            CameraAction::Side => "Side",
        }
    }

    /// The key that does it.
    fn key(self) -> &'static str {
        match self {
            CameraAction::FrameAll => "F",
            CameraAction::Front => "1",
            CameraAction::Side => "3",
        }
    }
}

/// The mien editor.
pub struct MienApp {
    editor: Editor,
    loader: Loader,
    /// The model worker(s) and decoded faces.
    host: ModelHost,
    autosave: Autosave,
    export: Option<ExportJob>,
    /// The Register tool: its job, the opened sequence, playback.
    register: registration::RegisterTool,
    /// The Photo tool: its job, the last result.
    photo: photo::PhotoTool,
    views: Views,
    files: Files,
    panels: Panels,
    clock: FrameClock,
    hooks: TestHooks,
}

/// The viewports and what they show.
struct Views {
    /// The main viewport (face A, or the mesh file).
    viewport: Option<Viewport>,
    /// The second viewport of the side-by-side layout (face B), made on first use.
    viewport_b: Option<Viewport>,
    /// Why the viewport could not be created (no wgpu backend).
    viewport_error: Option<String>,
    adapter_label: Option<String>,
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
    /// Colour range of the registration's scan-distance heatmap.
    registration_range: mien_render::ScalarRange,
}

/// Files, dialogs and the offers about them.
struct Files {
    /// Typed path for the fallback "open by path" field.
    path_text: String,
    path_field_focus: bool,
    dialog: Option<PendingDialog>,
    /// Set when a dialog returned at once without a file: no dialog is available.
    dialog_unavailable: bool,
    /// What the path field does (the purpose of the dialog that was not available).
    path_purpose: crate::ui::dialogs::DialogPurpose,
    /// Bundles found in the models folder (for the picker).
    bundles: Vec<BundleListing>,
    /// The session file last saved or opened (Ctrl+S writes there).
    session_path: Option<PathBuf>,
    /// An autosave of a run that did not exit cleanly, offered for restore.
    recovered: Option<Recovered>,
    /// A session of another model, waiting for the user to agree to switch.
    switch_offer: Option<documents::SwitchOffer>,
}

/// State of the side-panel sections about the model.
struct Panels {
    model_panel: ModelPanelState,
    faces_panel: FacesPanelState,
    /// Why the model could not be opened.
    model_error: Option<String>,
    /// `--preset`, applied once the model opens.
    start_preset: Option<PresetArg>,
}

/// Frame counting and timing.
struct FrameClock {
    frame_timer: FrameTimer,
    /// Frames drawn so far.
    frames: u64,
    /// When the previous frame started (to spot stalls).
    last_frame: Option<Instant>,
    /// Last title sent to the window (sent again only when it changes).
    window_title: String,
}

impl MienApp {
    fn new(
        cc: &eframe::CreationContext<'_>,
        options: AppOptions,
        outcome: Arc<Mutex<Option<anyhow::Result<PathBuf>>>>,
    ) -> anyhow::Result<Self> {
        theme::apply_theme(&cc.egui_ctx);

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
                std::env::var_os(crate::editor::autosave::AUTOSAVE_VAR)
                    .filter(|v| !v.is_empty())
                    .map(PathBuf::from)
            } else {
                crate::editor::autosave::default_autosave_path()
            },
        };
        let repaint_ctx = cc.egui_ctx.clone();
        let mut app = Self {
            editor: Editor::new(Document::with_default_face(), options.cli.units),
            loader: Loader::default(),
            host: ModelHost::new(options.model.clone(), move || repaint_ctx.request_repaint()),
            autosave: Autosave::disabled(),
            export: None,
            register: registration::RegisterTool::default(),
            photo: photo::PhotoTool::default(),
            views: Views {
                viewport,
                viewport_b: None,
                viewport_error,
                adapter_label,
                pending_camera: None,
                camera_after_open: None,
                last_content_update: 0,
                shown: [None, None],
                legend: None,
                registration_range: mien_render::ScalarRange {
                    min: 0.0,
                    max: crate::editor::registration::SCAN_DISTANCE_RANGE_MM,
                    label: "scan distance (mm)".to_owned(),
                },
            },
            files: Files {
                path_text: String::new(),
                path_field_focus: false,
                dialog: None,
                dialog_unavailable: false,
                path_purpose: crate::ui::dialogs::DialogPurpose::Open(Slot::Primary),
                bundles: Vec::new(),
                session_path: None,
                recovered: None,
                switch_offer: None,
            },
            panels: Panels {
                model_panel: ModelPanelState::default(),
                faces_panel: FacesPanelState::default(),
                model_error: None,
                start_preset: options.cli.preset.clone(),
            },
            clock: FrameClock {
                frame_timer: FrameTimer::default(),
                frames: 0,
                last_frame: None,
                window_title: "mien".to_owned(),
            },
            hooks: TestHooks {
                screenshot: options.cli.screenshot.map(|out| ScreenshotJob {
                    out,
                    started: Instant::now(),
                    requested: false,
                    image: Arc::new(Mutex::new(None)),
                    outcome,
                    done: false,
                }),
                frame_log: crate::ui::frame_log::FrameLog::from_env(),
                first_sliders: Vec::new(),
            },
        };
        for message in &options.runtime.errors {
            app.editor.report_error(&anyhow!("{message}"));
        }
        app.refresh_bundles();
        if let Some(path) = &autosave_options.path {
            match crate::editor::autosave::take_recovered(path) {
                Ok(found) => app.files.recovered = found,
                Err(e) => app.editor.report_error(&e),
            }
        }
        app.autosave = Autosave::new(&autosave_options);
        match options.cli.path {
            Some(path) if crate::editor::session::is_session_path(&path) => {
                if !app.open_session_path(&cc.egui_ctx, &path) && !app.host_busy() {
                    app.open_default_model();
                }
            }
            // A face photo is fitted with the default model.
            Some(path) if crate::editor::photo_job::is_photo_path(&path) => {
                app.open_default_model();
                app.open_path(&cc.egui_ctx, path, Slot::Primary);
            }
            Some(path) => {
                app.register.register_when_loaded = options.cli.register;
                app.open_path(&cc.egui_ctx, path, Slot::Primary);
            }
            None => app.open_default_model(),
        }
        app.autosave.mark_saved(&app.editor);
        Ok(app)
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
            self.panel_request(ctx, request);
        }
        if out.end_merge {
            self.editor.end_merge();
        }
        if !out.first_sliders.is_empty() {
            self.hooks.first_sliders = out.first_sliders;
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
                        for v in [&mut self.views.viewport, &mut self.views.viewport_b]
                            .into_iter()
                            .flatten()
                        {
                            v.request_frame_all();
                        }
                    }
                }
                Effect::DecodeFace { face, codes } => {
                    let detail = self
                        .editor
                        .model
                        .as_ref()
                        .and_then(|m| m.face(face))
                        .and_then(|f| f.detail.clone());
                    if let Err(e) = self.host.request_with_detail(face, codes, detail) {
                        self.editor.report_error(&e);
                    }
                }
            }
        }
    }

    /// Camera moves (not edits: they are not recorded for undo).
    fn camera_action(&mut self, action: CameraAction) {
        for v in [&mut self.views.viewport, &mut self.views.viewport_b]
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

    fn poll_loader(&mut self, ctx: &egui::Context) {
        for outcome in self.loader.poll() {
            let errors_before = self.editor.errors.len();
            let effects = self.editor.finish_load(outcome);
            self.run_effects(ctx, effects);
            // In screenshot mode a load the editor reports as failed fails the run.
            if self.editor.errors.len() > errors_before
                && let (Some(report), Some(job)) =
                    (self.editor.errors.last(), &mut self.hooks.screenshot)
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
        if let Some(label) = self.registration_busy_label() {
            return Some(label);
        }
        if let Some(label) = self.photo.busy_label() {
            return Some(label);
        }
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
        let camera = self.views.viewport.as_ref().map(|v| *v.camera());
        self.autosave.update(&self.editor, camera.as_ref());
        for message in self.autosave.poll_errors() {
            self.editor.report_error(&anyhow!(message));
        }
    }
}

impl eframe::App for MienApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.clock.frames += 1;
        let now = Instant::now();
        if let Some(last) = self.clock.last_frame.replace(now) {
            let gap = now - last;
            if gap > Duration::from_millis(250) && self.loader.is_busy() {
                log::debug!(
                    "{} ms between frames while loading (frame {})",
                    gap.as_millis(),
                    self.clock.frames
                );
            }
        }
        // The first frames build pipelines and upload meshes: not representative.
        if self.clock.frames > WARMUP_FRAMES
            && let Some(cpu) = frame.info().cpu_usage
        {
            self.clock.frame_timer.add_sample(cpu * 1000.0);
        }
        self.poll_loader(&ctx);
        self.poll_model(&ctx);
        self.poll_dialog(&ctx);
        self.poll_export();
        self.poll_registration(&ctx);
        self.poll_photo(&ctx);
        self.handle_dropped_files(&ctx);
        self.handle_shortcuts(&ctx);
        self.update_title(&ctx);

        egui::Panel::top("menu_bar")
            .frame(bar_frame(&ctx, None, (8, 4)))
            .show(ui, |ui| self.menu_bar(ui));

        if self.files.recovered.is_some() {
            egui::Panel::top("restore_bar")
                .frame(bar_frame(
                    &ctx,
                    Some(Color32::from_rgb(40, 44, 30)),
                    (10, 6),
                ))
                .show(ui, |ui| self.restore_bar(ui));
        }

        if self.files.switch_offer.is_some() {
            egui::Panel::top("switch_bar")
                .frame(bar_frame(
                    &ctx,
                    Some(Color32::from_rgb(44, 38, 28)),
                    (10, 6),
                ))
                .show(ui, |ui| self.switch_bar(ui));
        }

        egui::Panel::bottom("status_bar")
            .frame(bar_frame(
                &ctx,
                Some(Color32::from_rgb(22, 24, 28)),
                (10, 4),
            ))
            .exact_size(26.0)
            .show(ui, |ui| {
                let busy = self.busy_label();
                status::status_bar(
                    ui,
                    &StatusInfo {
                        mesh: self.editor.document.primary.as_deref(),
                        busy,
                        notice: self.editor.notice.as_deref(),
                        frame_ms: self.clock.frame_timer.smoothed_ms(),
                        adapter: self.views.adapter_label.as_deref(),
                    },
                );
            });

        egui::Panel::left("side_panel")
            .default_size(SIDE_PANEL_WIDTH)
            .min_size(220.0)
            .max_size(520.0)
            .frame(bar_frame(&ctx, None, (10, 6)))
            .show(ui, |ui| self.side_panel(ui));

        // The toolbar gets a row of its own above the views (after the side panel, so
        // it spans the views only): it hides nothing of them.
        if self.views.viewport.is_some() {
            egui::Panel::top("viewport_toolbar")
                .frame(bar_frame(&ctx, Some(Color32::from_rgb(24, 26, 30)), (8, 2)))
                .exact_size(toolbar::TOOLBAR_HEIGHT)
                .show(ui, |ui| self.viewport_toolbar(ui));
        }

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

/// The frame of a panel or bar: the theme's panel frame, with `fill` if given, and the
/// inner margins `(x, y)`.
fn bar_frame(ctx: &egui::Context, fill: Option<Color32>, (x, y): (i8, i8)) -> egui::Frame {
    let frame = egui::Frame::side_top_panel(&ctx.global_style())
        .inner_margin(egui::Margin::symmetric(x, y));
    match fill {
        Some(fill) => frame.fill(fill),
        None => frame,
    }
}

/// Default width of the side panel, in points.
pub const SIDE_PANEL_WIDTH: f32 = 310.0;
