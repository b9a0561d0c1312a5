//! When the viewport draws a cheap *preview* frame instead of the full-quality one.
//!
//! On a software rasterizer (Mesa lavapipe on a 2-core machine) one full-quality frame
//! of the face — MSAA 4× at the widget's full pixel size — costs several display
//! refreshes, so a dragged slider would update the face at a few frames per second.
//! While the user is interacting (a pointer button held: a slider or the camera being
//! dragged; or the wheel turning) and the picture changes, the viewport instead draws a
//! single-sample frame at [`PreviewOptions::resolution_scale`] of the widget's pixels,
//! which egui scales up with linear filtering. [`PreviewOptions::settle`] after the last
//! such change it draws the full-quality frame once and shows that again. Changes that
//! come without interaction (a preset click, a loaded session) go straight to full
//! quality unless a preview window is still open.
//!
//! This module only decides; the viewport owns the targets and draws.
//!
//! Must not depend on egui or the GPU: plain timing logic, benchmarked headless.

use std::time::{Duration, Instant};

/// Options of the interactive preview.
#[derive(Debug, Clone, PartialEq)]
pub struct PreviewOptions {
    /// Draw previews at all (off: every frame is full quality).
    pub enabled: bool,
    /// Preview size relative to the full frame, per axis; clamped to `0.1..=1`.
    pub resolution_scale: f32,
    /// Quiet time after the last interactive change before the full frame is drawn.
    pub settle: Duration,
}

impl Default for PreviewOptions {
    fn default() -> Self {
        // 0.4 per axis = 16 % of the pixels: on lavapipe (2 cores) a slider move then
        // reaches the new frame of a 1280×800 viewport in 13–19 ms median, against
        // 50–60 ms at full quality (`benches/slider_latency.rs`, crates/mien-app/BENCHMARKS.md).
        Self {
            enabled: true,
            resolution_scale: 0.4,
            settle: Duration::from_millis(200),
        }
    }
}

impl PreviewOptions {
    /// Pixel size of the preview target for a full frame of `full` pixels (each side at
    /// least 1).
    pub fn preview_size(&self, full: (u32, u32)) -> (u32, u32) {
        let s = if self.resolution_scale.is_finite() {
            self.resolution_scale.clamp(0.1, 1.0)
        } else {
            1.0
        };
        let scale = |v: u32| ((v as f32 * s).round() as u32).max(1);
        (scale(full.0), scale(full.1))
    }
}

/// Which frame the viewport shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameQuality {
    /// The renderer's MSAA at full resolution.
    #[default]
    Full,
    /// Single-sample, at [`PreviewOptions::resolution_scale`].
    Preview,
}

/// What to draw this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PreviewDecision {
    pub quality: FrameQuality,
    /// When the preview window closes: the caller must repaint by then so the full frame
    /// gets drawn even if no input arrives. `None` for full-quality frames.
    pub repaint_after: Option<Duration>,
}

/// Remembers the last interactive change; one per viewport.
#[derive(Debug, Clone, Default)]
pub struct PreviewScheduler {
    last_interactive_change: Option<Instant>,
}

impl PreviewScheduler {
    /// Decides the quality of the frame at `now`. `changed`: the picture differs from the
    /// previous frame's (camera, meshes, positions, style, size); `interacting`: a pointer
    /// button is held or the wheel moved this frame.
    pub fn decide(
        &mut self,
        options: &PreviewOptions,
        now: Instant,
        changed: bool,
        interacting: bool,
    ) -> PreviewDecision {
        let full = PreviewDecision {
            quality: FrameQuality::Full,
            repaint_after: None,
        };
        if !options.enabled {
            self.last_interactive_change = None;
            return full;
        }
        if changed && interacting {
            self.last_interactive_change = Some(now);
        }
        match self.last_interactive_change {
            Some(t) => {
                let elapsed = now.saturating_duration_since(t);
                if elapsed < options.settle {
                    PreviewDecision {
                        quality: FrameQuality::Preview,
                        repaint_after: Some(options.settle - elapsed),
                    }
                } else {
                    self.last_interactive_change = None;
                    full
                }
            }
            None => full,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> PreviewOptions {
        PreviewOptions {
            enabled: true,
            resolution_scale: 0.5,
            settle: Duration::from_millis(200),
        }
    }

    #[test]
    fn idle_and_non_interactive_changes_are_full_quality() {
        let mut s = PreviewScheduler::default();
        let t0 = Instant::now();
        for (changed, interacting) in [(false, false), (true, false), (false, true)] {
            let d = s.decide(&opts(), t0, changed, interacting);
            assert_eq!(d.quality, FrameQuality::Full);
            assert_eq!(d.repaint_after, None);
        }
    }

    #[test]
    fn a_drag_previews_then_settles_to_full_quality() {
        let mut s = PreviewScheduler::default();
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        // Slider frames every 16 ms while the pointer is held.
        for k in 0..10 {
            let d = s.decide(&opts(), t0 + ms(16 * k), true, true);
            assert_eq!(d.quality, FrameQuality::Preview, "frame {k}");
            assert_eq!(d.repaint_after, Some(ms(200)));
        }
        let last = t0 + ms(16 * 9);
        // The pointer is released; the last decoded face still arrives as a preview.
        let d = s.decide(&opts(), last + ms(50), true, false);
        assert_eq!(d.quality, FrameQuality::Preview);
        assert_eq!(d.repaint_after, Some(ms(150)));
        // The scheduled repaint after the settle time draws the full frame...
        let d = s.decide(&opts(), last + ms(200), false, false);
        assert_eq!(d.quality, FrameQuality::Full);
        // ...and it stays full while nothing moves.
        let d = s.decide(&opts(), last + ms(1000), false, true);
        assert_eq!(d.quality, FrameQuality::Full);
    }

    #[test]
    fn disabled_is_always_full() {
        let mut s = PreviewScheduler::default();
        let o = PreviewOptions {
            enabled: false,
            ..opts()
        };
        let d = s.decide(&o, Instant::now(), true, true);
        assert_eq!(d.quality, FrameQuality::Full);
    }

    #[test]
    fn preview_size_scales_and_clamps() {
        let o = opts();
        assert_eq!(o.preview_size((1280, 800)), (640, 400));
        assert_eq!(o.preview_size((1, 1)), (1, 1));
        let tiny = PreviewOptions {
            resolution_scale: 0.0,
            ..opts()
        };
        assert_eq!(tiny.preview_size((1000, 500)), (100, 50));
        let nan = PreviewOptions {
            resolution_scale: f32::NAN,
            ..opts()
        };
        assert_eq!(nan.preview_size((640, 480)), (640, 480));
    }
}
