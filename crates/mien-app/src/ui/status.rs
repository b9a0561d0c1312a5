//! The status bar: mesh statistics, unit, frame time and GPU adapter, plus the number
//! formatting it uses.
//!
//! Must not change the editor: it only shows.

use std::time::Duration;

use egui::{Color32, RichText};
use glam::Vec3;

use crate::editor::document::MeshEntry;

/// `1234567` → `"1,234,567"`.
pub fn format_count(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// A box size in millimetres: `"152.3 × 210.0 × 180.2 mm"`.
pub fn format_size_mm(size: Vec3) -> String {
    let prec = |v: f32| {
        if v.abs() >= 1000.0 {
            format!("{v:.0}")
        } else {
            format!("{v:.1}")
        }
    };
    format!("{} × {} × {} mm", prec(size.x), prec(size.y), prec(size.z))
}

/// `"12.3 ms"` / `"1.24 s"`.
pub fn format_duration(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 1.0 {
        format!("{:.1} ms", s * 1000.0)
    } else {
        format!("{s:.2} s")
    }
}

/// Exponentially smoothed frame time.
#[derive(Debug, Clone, Copy)]
pub struct FrameTimer {
    smoothed_ms: Option<f32>,
    /// Weight of a new sample, in (0, 1].
    pub alpha: f32,
}

impl Default for FrameTimer {
    fn default() -> Self {
        Self {
            smoothed_ms: None,
            alpha: 0.2,
        }
    }
}

impl FrameTimer {
    pub fn add_sample(&mut self, ms: f32) {
        if !ms.is_finite() || ms < 0.0 {
            return;
        }
        self.smoothed_ms = Some(match self.smoothed_ms {
            None => ms,
            Some(prev) => prev + self.alpha * (ms - prev),
        });
    }

    pub fn smoothed_ms(&self) -> Option<f32> {
        self.smoothed_ms
    }
}

/// What the status bar shows.
#[derive(Debug, Clone, Default)]
pub struct StatusInfo<'a> {
    pub mesh: Option<&'a MeshEntry>,
    /// Spinner text while a job runs.
    pub busy: Option<String>,
    /// The latest informational message (a transfer, a save, an export).
    pub notice: Option<&'a str>,
    pub frame_ms: Option<f32>,
    pub adapter: Option<&'a str>,
}

/// Draws the status bar contents (one row).
pub fn status_bar(ui: &mut egui::Ui, info: &StatusInfo<'_>) {
    let dim = ui.visuals().weak_text_color();
    let sep = |ui: &mut egui::Ui| {
        ui.separator();
    };
    // The figures on the right first; the rest fills what is left from the left and is
    // clipped there, so a narrow window never draws one text over another.
    ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
        ui.spacing_mut().item_spacing.x = 8.0;
        if let Some(adapter) = info.adapter {
            ui.add(egui::Label::new(RichText::new(adapter).color(dim)).truncate());
            sep(ui);
        }
        let frame = info
            .frame_ms
            .map(|ms| format!("{ms:.1} ms"))
            .unwrap_or_else(|| "– ms".to_owned());
        ui.label(
            RichText::new(frame)
                .monospace()
                .color(Color32::from_gray(200)),
        )
        .on_hover_text("Frame time (CPU, smoothed)");
        ui.label(RichText::new("frame").color(dim));
        sep(ui);
        ui.with_layout(egui::Layout::left_to_right(egui::Align::Center), |ui| {
            ui.set_clip_rect(ui.clip_rect().intersect(ui.max_rect()));
            ui.spacing_mut().item_spacing.x = 8.0;
            left_part(ui, info, dim);
        });
    });
}

/// The job, notice and mesh figures of the status bar.
fn left_part(ui: &mut egui::Ui, info: &StatusInfo<'_>, dim: Color32) {
    let sep = |ui: &mut egui::Ui| {
        ui.separator();
    };
    if let Some(busy) = &info.busy {
        ui.add(egui::Spinner::new().size(12.0));
        ui.label(busy);
        sep(ui);
    } else if let Some(notice) = info.notice {
        // At most a third of the space, so the mesh figures stay visible.
        let width = (ui.available_width() / 3.0).max(80.0);
        ui.allocate_ui(egui::vec2(width, ui.available_height()), |ui| {
            ui.add(
                egui::Label::new(RichText::new(notice).color(Color32::from_rgb(150, 200, 150)))
                    .truncate(),
            )
            .on_hover_text(notice);
        });
        sep(ui);
    }
    match info.mesh {
        Some(entry) => {
            ui.label(RichText::new(&entry.name).strong());
            sep(ui);
            ui.label(format!(
                "{} vertices",
                format_count(entry.mesh.vertex_count())
            ));
            ui.label(format!(
                "{} triangles",
                format_count(entry.mesh.triangle_count())
            ));
            sep(ui);
            if let Some(b) = entry.bounds {
                ui.label(format_size_mm(b.size()));
                sep(ui);
            }
            ui.label(entry.units.describe())
                .on_hover_text("Length unit of the file; change it in the side panel");
        }
        None => {
            ui.label(RichText::new("no mesh").color(dim));
        }
    }
}
