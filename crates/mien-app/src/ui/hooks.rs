//! Hooks for tests and benchmarks, grouped in [`TestHooks`]: the `--screenshot` mode
//! (wait until everything requested is drawn, save the window as PNG, exit; a watchdog
//! ends a run that hangs) and the `MIEN_FRAME_LOG` per-frame log
//! ([`crate::ui::frame_log`]). Nothing here changes what the user sees.
//!
//! Must not change what the app does for a user.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow};

use super::MienApp;
use crate::editor::document::Slot;
use crate::ui::viewport::Viewport;

/// How long `--screenshot` waits for the mesh to load and draw.
pub const SCREENSHOT_TIMEOUT: Duration = Duration::from_secs(60);

/// Frames drawn with the final mesh before the screenshot is taken.
pub(super) const SCREENSHOT_SETTLE_FRAMES: u32 = 3;

/// Hooks for tests and benchmarks: nothing here changes what the user sees.
pub(super) struct TestHooks {
    /// The `--screenshot` run, if this is one.
    pub(super) screenshot: Option<ScreenshotJob>,
    /// `MIEN_FRAME_LOG`: per-frame timings for the window benchmark.
    pub(super) frame_log: Option<crate::ui::frame_log::FrameLog>,
    /// Where the Model panel put the first slider of each factor (for the frame log).
    pub(super) first_sliders: Vec<crate::ui::panels::SliderPlace>,
}

/// State of the `--screenshot` run.
pub(super) struct ScreenshotJob {
    pub(super) out: PathBuf,
    pub(super) started: Instant,
    /// Set once the screenshot has been requested from the backend.
    pub(super) requested: bool,
    /// Filled by the backend's callback.
    pub(super) image: Arc<Mutex<Option<Arc<egui::ColorImage>>>>,
    pub(super) outcome: Arc<Mutex<Option<anyhow::Result<PathBuf>>>>,
    pub(super) done: bool,
}

/// Kills the process if the screenshot mode hangs (e.g. no adapter ever appears).
pub(super) fn start_watchdog(after: Duration) {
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

impl MienApp {
    /// Takes the screenshot once everything requested is on screen.
    pub(super) fn drive_screenshot(&mut self, ctx: &egui::Context) {
        let model_settled = self.model_settled();
        let drawn = |v: &Option<Viewport>, id: Option<u64>| match (v, id) {
            (_, None) => true,
            (Some(v), Some(id)) => v.frames_drawn_with(id) >= SCREENSHOT_SETTLE_FRAMES,
            (None, Some(_)) => false,
        };
        let views_drawn = self.views.shown[0].is_some()
            && drawn(&self.views.viewport, self.views.shown[0])
            && drawn(&self.views.viewport_b, self.views.shown[1]);
        let loading = self.editor.is_loading()
            || self.registration_busy()
            || self.photo.job.is_some()
            || self.photo.pending.is_some();
        let Some(job) = &mut self.hooks.screenshot else {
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

pub(super) fn finish_screenshot(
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
    pub(super) fn log_frame(&mut self, ctx: &egui::Context, started: Instant, cpu_s: Option<f32>) {
        let Some(log) = &mut self.hooks.frame_log else {
            return;
        };
        let (shown, quality) = match &self.views.viewport {
            Some(v) => (
                v.positions_generation(Slot::Primary),
                match v.shown_quality() {
                    crate::ui::preview::FrameQuality::Full => "full",
                    crate::ui::preview::FrameQuality::Preview => "preview",
                },
            ),
            None => (0, "full"),
        };
        let record = crate::ui::frame_log::FrameRecord {
            frame: self.clock.frames,
            t_ms: log.ms_since_open(started),
            requested: self.host.latest_request(0),
            shown,
            quality,
            pointer_down: ctx.input(|i| i.pointer.any_down()),
            cpu_ms: cpu_s.map(|s| s * 1e3),
            sliders: &self.hooks.first_sliders,
        };
        log.record(&record);
    }
}
