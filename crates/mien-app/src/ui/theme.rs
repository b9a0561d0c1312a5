//! The look of the window: dark theme, blue accent, fonts.
//!
//! Must not depend on the editor.

use egui::{Color32, Stroke, Vec2};

/// Dark theme with a blue accent; the monospace font (Hack) backs up the proportional
/// one for symbols it lacks (arrows, box drawing, warning sign).
pub(super) fn apply_theme(ctx: &egui::Context) {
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
        v.selection.bg_fill = crate::ui::panels::accent().gamma_multiply(0.6);
        v.selection.stroke = Stroke::new(1.0, crate::ui::panels::accent());
        v.hyperlink_color = crate::ui::panels::accent();
        v.widgets.noninteractive.bg_stroke = Stroke::new(1.0, Color32::from_gray(52));
        style.spacing.item_spacing = Vec2::new(8.0, 5.0);
        style.spacing.button_padding = Vec2::new(8.0, 3.0);
    });
}
