//! Progress events and cancellation: the one channel through which the CLI's progress
//! bar and the editor's job panel follow a registration.

use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

/// A pipeline stage, in the order they run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// Reading a scan file and converting its units.
    Load,
    /// Nose tip, face frame, crop (per frame).
    Localize,
    /// Heightmap, encoder, rigid alignment (per frame).
    Initialize,
    /// Alternation of geometric refinement and model projection.
    Fit,
    /// Final refinement and displacement compression.
    Refine,
    /// Building the per-frame meshes in the scans' frames.
    Output,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Load => "load",
            Stage::Localize => "localize",
            Stage::Initialize => "initialize",
            Stage::Fit => "fit",
            Stage::Refine => "refine",
            Stage::Output => "output",
        }
    }
}

/// One progress report.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgressEvent {
    /// Overall fraction done, 0..=1, non-decreasing.
    pub fraction: f32,
    pub stage: Stage,
    /// The frame the event is about, if any.
    pub frame: Option<usize>,
    /// A short human-readable line ("frame 7: localised, 92 % matched").
    pub message: String,
}

/// Where events go and how the caller stops a registration. `on_event` may be called from
/// worker threads.
pub struct Progress<'a> {
    pub on_event: &'a (dyn Fn(&ProgressEvent) + Sync),
    pub cancel: &'a AtomicBool,
}

impl Progress<'_> {
    pub(crate) fn emit(&self, fraction: f32, stage: Stage, frame: Option<usize>, message: String) {
        (self.on_event)(&ProgressEvent {
            fraction: fraction.clamp(0.0, 1.0),
            stage,
            frame,
            message,
        });
    }

    pub(crate) fn check(&self) -> Result<(), crate::RegisterError> {
        if self.cancel.load(Ordering::Relaxed) {
            Err(crate::RegisterError::Cancelled)
        } else {
            Ok(())
        }
    }
}

/// A [`Progress`] that ignores events and never cancels (tests, benchmarks).
pub fn silent<R>(f: impl FnOnce(&Progress<'_>) -> R) -> R {
    let cancel = AtomicBool::new(false);
    let sink = |_: &ProgressEvent| {};
    f(&Progress {
        on_event: &sink,
        cancel: &cancel,
    })
}
