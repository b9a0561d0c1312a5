//! Messages over the views and above the panels: the error toasts and the bar that
//! offers to restore an autosave.
//!
//! Changes the editor only through commands (and dismissing its errors).

use egui::{Color32, CornerRadius, RichText, Stroke, Vec2};

use super::MienApp;

impl MienApp {
    pub(super) fn error_toasts(&mut self, ctx: &egui::Context, rect: egui::Rect) {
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

    /// Offers the autosave of a run that did not exit cleanly.
    pub(super) fn restore_bar(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let Some(recovered) = self.files.recovered.clone() else {
            return;
        };
        let age = recovered
            .session
            .saved_at
            .and_then(|t| {
                let now = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .ok()?
                    .as_secs();
                Some(now.saturating_sub(t))
            })
            .map(|s| match s {
                0..=119 => format!("{s} s ago"),
                120..=7199 => format!("{} min ago", s / 60),
                _ => format!("{} h ago", s / 3600),
            })
            .unwrap_or_else(|| "earlier".to_owned());
        ui.horizontal(|ui| {
            ui.label(
                RichText::new(format!(
                    "mien did not exit cleanly: unsaved work on model {} (autosaved {age}) can be restored.",
                    recovered.session.model
                ))
                .color(Color32::from_rgb(230, 220, 170)),
            );
            if ui.button("Restore").clicked() {
                let label = "restore the autosaved session".to_owned();
                if self.apply_session_file(&ctx, recovered.session.clone(), &label) {
                    self.discard_recovered();
                }
            }
            if ui
                .button("Discard")
                .on_hover_text(format!("Delete {}", recovered.path.display()))
                .clicked()
            {
                self.discard_recovered();
            }
        });
    }

    fn discard_recovered(&mut self) {
        if let Some(r) = self.files.recovered.take()
            && let Err(e) = std::fs::remove_file(&r.path)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            self.editor.report_error(&anyhow::anyhow!(
                "could not delete {}: {e}",
                r.path.display()
            ));
        }
    }
}
