//! Per-frame timing log of the window, for the end-to-end slider benchmark
//! (`scripts/bench_window_drag.py`): set `MIEN_FRAME_LOG=<file>` and the app appends one
//! JSON object per frame (JSON lines), written at the end of the frame:
//!
//! ```json
//! {"frame": 812, "t_ms": 20431.7, "requested": 57, "shown": 56, "quality": "preview",
//!  "pointer_down": true, "sliders": [{"face": 0, "factor": "expression", "rect": [12.0, 300.0, 190.0, 318.0]}]}
//! ```
//!
//! - `t_ms`: when the frame started, ms since the log was opened (monotonic clock);
//! - `requested`: newest decode generation requested for face A (0: none yet);
//! - `shown`: generation of the face-A positions the main viewport drew this frame;
//! - `quality`: `"full"` or `"preview"` ([`crate::ui::preview`]);
//! - `pointer_down`: a pointer button was held;
//! - `cpu_ms`: CPU time of the previous frame's update as eframe measured it;
//! - `sliders`: where the Model panel last laid out the component-0 slider of each
//!   factor (points), so a driver can find a slider to drag.
//!
//! A slider move handled in frame k (its pointer event arrives at the start of k, the
//! request goes out during k) is on screen once the first frame j with `shown ≥ requested_k`
//! has been painted and presented, i.e. when frame j + 1 starts: latency ≈
//! `t_{j+1} − t_k`. The frame time is `t_{k+1} − t_k`. Without the variable nothing is
//! written and the log costs nothing.
//!
//! Must not change what the app does; a write error is logged, never fatal.

use std::fs::File;
use std::io::{LineWriter, Write as _};
use std::path::Path;
use std::time::Instant;

use serde::Serialize;

/// The environment variable naming the log file.
pub const FRAME_LOG_VAR: &str = "MIEN_FRAME_LOG";

/// One frame of the log.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrameRecord<'a> {
    pub frame: u64,
    pub t_ms: f64,
    pub requested: u64,
    pub shown: u64,
    pub quality: &'static str,
    pub pointer_down: bool,
    /// CPU time of the previous frame's app update as eframe measured it (ms), if any.
    pub cpu_ms: Option<f32>,
    pub sliders: &'a [crate::ui::panels::SliderPlace],
}

/// An open frame log.
#[derive(Debug)]
pub struct FrameLog {
    out: LineWriter<File>,
    opened: Instant,
}

impl FrameLog {
    /// The log named by [`FRAME_LOG_VAR`], if set; a file that cannot be created is
    /// logged as a warning and disables the log.
    pub fn from_env() -> Option<Self> {
        let path = std::env::var_os(FRAME_LOG_VAR).filter(|v| !v.is_empty())?;
        match Self::create(Path::new(&path)) {
            Ok(log) => Some(log),
            Err(e) => {
                log::warn!(
                    "{FRAME_LOG_VAR}: cannot write {}: {e}",
                    Path::new(&path).display()
                );
                None
            }
        }
    }

    /// Creates (truncates) the log file at `path`.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(Self {
            out: LineWriter::new(File::create(path)?),
            opened: Instant::now(),
        })
    }

    /// ms between the log's opening and `at`.
    pub fn ms_since_open(&self, at: Instant) -> f64 {
        at.saturating_duration_since(self.opened).as_secs_f64() * 1e3
    }

    /// Appends one record; a write error stops nothing (the log is a measurement aid).
    pub fn record(&mut self, record: &FrameRecord<'_>) {
        let line = match serde_json::to_string(record) {
            Ok(l) => l,
            Err(e) => {
                log::warn!("frame log: {e}");
                return;
            }
        };
        if let Err(e) = writeln!(self.out, "{line}") {
            log::warn!("frame log: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_json_lines() {
        let dir = std::env::temp_dir().join(format!("mien-frame-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("frames.jsonl");
        {
            let mut log = FrameLog::create(&path).expect("log");
            for frame in 0..3 {
                log.record(&FrameRecord {
                    frame,
                    t_ms: log.ms_since_open(Instant::now()),
                    requested: frame * 2,
                    shown: frame,
                    quality: "preview",
                    pointer_down: frame == 1,
                    cpu_ms: None,
                    sliders: &[],
                });
            }
        }
        let text = std::fs::read_to_string(&path).expect("read");
        let rows: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).expect("json line"))
            .collect();
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[2]["requested"], 4);
        assert_eq!(rows[1]["pointer_down"], true);
        assert!(rows[2]["t_ms"].as_f64().expect("t") >= rows[0]["t_ms"].as_f64().expect("t"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
