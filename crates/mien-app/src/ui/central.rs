//! The central area: one or two viewports depending on the face layout (side by side
//! with a shared camera, B overlaid on A, or the active face only), the face labels
//! (click a view to edit its face), the difference heatmap's legend, the loading badge,
//! the drop hint and the error toasts.
//!
//! Changes the editor only through commands (clicking a view selects its face).

use egui::{Color32, CornerRadius, Rect, RichText, Stroke, Vec2};

use super::MienApp;
use crate::editor::commands::{Command, ViewSettings};
use crate::editor::faces::{FaceLayout, face_label};
use crate::editor::registration::SCAN_DISTANCE_RANGE_MM;
use crate::model::host::ModelHost;
use crate::ui::panels::{accent, badge_frame};
use crate::ui::viewport::{
    Scene, SlotPositions, SlotScalars, SlotScene, Viewport, ViewportOptions, ViewportReport,
};

/// Size of the legend's colour bar, in points.
pub const LEGEND_SIZE: Vec2 = Vec2::new(200.0, 12.0);
/// Size of the legend box (title, bar, range labels), in points.
pub const LEGEND_BOX: Vec2 = Vec2::new(224.0, 62.0);
/// Gap between the legend box and the right and bottom edges of the view, in points.
pub const LEGEND_OFFSET: Vec2 = Vec2::new(14.0, 14.0);

/// What one pane shows.
struct Pane<'a> {
    rect: Rect,
    scene: Scene<'a>,
    /// The face slot whose label the pane carries (model mode).
    face: Option<usize>,
}

/// The scene content of face slot `face`.
fn face_scene<'a>(
    editor: &'a crate::editor::commands::Editor,
    host: &'a ModelHost,
    face: usize,
    heat: bool,
) -> SlotScene<'a> {
    let Some(f) = editor.model.as_ref().and_then(|m| m.face(face)) else {
        return SlotScene::default();
    };
    SlotScene {
        entry: Some(&f.entry),
        positions: host.frame(face).map(|fr| SlotPositions {
            generation: fr.generation,
            positions: &fr.positions,
            normals: &fr.normals,
        }),
        scalars: if heat {
            host.current_difference().map(|d| SlotScalars {
                version: d.version,
                values: &d.values,
                range: &d.range,
            })
        } else {
            None
        },
        normal_map: f.normal_map.as_ref(),
    }
}

impl MienApp {
    pub(super) fn central_panel(&mut self, ui: &mut egui::Ui, frame: &eframe::Frame) {
        let ctx = ui.ctx().clone();
        let rect = ui.available_rect_before_wrap();
        let model_mode = self.editor.primary_is_model();
        let heat = model_mode && self.editor.view.show_difference;
        if heat {
            self.host.update_difference();
        }
        let layout = self.editor.view.layout;
        if model_mode && layout == FaceLayout::Overlay {
            self.host.update_overlay(1);
        }
        if let Some(camera) = self.views.pending_camera.take() {
            for v in [&mut self.views.viewport, &mut self.views.viewport_b]
                .into_iter()
                .flatten()
            {
                v.set_camera(camera);
            }
        }

        match (self.views.viewport.is_some(), frame.wgpu_render_state()) {
            (true, Some(rs)) => {
                // Build the panes.
                let editor = &self.editor;
                let host = &self.host;
                let mut panes: Vec<Pane<'_>> = Vec::new();
                let overlay_doc = SlotScene {
                    entry: editor.document.overlay.as_ref(),
                    ..SlotScene::default()
                };
                if !model_mode {
                    panes.push(Pane {
                        rect,
                        scene: registration_scene(editor, &self.views.registration_range)
                            .unwrap_or_else(|| Scene::of_document(&editor.document)),
                        face: None,
                    });
                } else {
                    let active = editor.model.as_ref().map_or(0, |m| m.active);
                    match layout {
                        FaceLayout::SideBySide => {
                            let half = rect.width() / 2.0;
                            let left =
                                Rect::from_min_size(rect.min, Vec2::new(half - 1.0, rect.height()));
                            let right = Rect::from_min_max(
                                egui::pos2(rect.min.x + half + 1.0, rect.min.y),
                                rect.max,
                            );
                            for (face, r) in [(0, left), (1, right)] {
                                panes.push(Pane {
                                    rect: r,
                                    scene: Scene {
                                        primary: face_scene(editor, host, face, heat),
                                        overlay: if face == 0 {
                                            overlay_doc
                                        } else {
                                            SlotScene::default()
                                        },
                                    },
                                    face: Some(face),
                                });
                            }
                        }
                        FaceLayout::Overlay => {
                            let mut overlay = face_scene(editor, host, 1, false);
                            overlay.positions = host.current_overlay().map(|fr| SlotPositions {
                                generation: fr.generation,
                                positions: &fr.positions,
                                normals: &fr.normals,
                            });
                            panes.push(Pane {
                                rect,
                                scene: Scene {
                                    primary: face_scene(editor, host, 0, heat),
                                    overlay,
                                },
                                face: None,
                            });
                        }
                        FaceLayout::Single => panes.push(Pane {
                            rect,
                            scene: Scene {
                                primary: face_scene(editor, host, active, heat),
                                overlay: overlay_doc,
                            },
                            face: Some(active),
                        }),
                    }
                }
                if panes.len() > 1 && self.views.viewport_b.is_none() {
                    match Viewport::new(rs, &ViewportOptions::default()) {
                        Ok(mut v) => {
                            if let Some(a) = &self.views.viewport {
                                v.set_camera(*a.camera());
                                if a.frame_all_pending() {
                                    v.request_frame_all();
                                }
                            }
                            self.views.viewport_b = Some(v);
                        }
                        Err(e) => log::error!("second viewport: {e:#}"),
                    }
                }
                let mut view = self.editor.view.clone();
                if model_mode && layout == FaceLayout::Overlay {
                    view.show_overlay = true;
                }
                let mut reports: Vec<(Option<usize>, anyhow::Result<ViewportReport>)> = Vec::new();
                let mut shown = [None, None];
                for (i, pane) in panes.iter().enumerate() {
                    let viewport = if i == 0 {
                        self.views.viewport.as_mut()
                    } else {
                        // Shares the camera of the first view.
                        if let (Some(a), Some(b)) =
                            (&self.views.viewport, &mut self.views.viewport_b)
                        {
                            b.set_camera(*a.camera());
                        }
                        self.views.viewport_b.as_mut()
                    };
                    let Some(viewport) = viewport else { continue };
                    let before = *viewport.camera();
                    let mut child = ui.new_child(
                        egui::UiBuilder::new()
                            .max_rect(pane.rect)
                            .layout(egui::Layout::top_down(egui::Align::Min)),
                    );
                    let report = viewport.show(&mut child, rs, &pane.scene, &view_for(&view, i));
                    shown[i] = pane.scene.primary.entry.map(|e| e.id);
                    let moved = *viewport.camera() != before;
                    if i == 1
                        && moved
                        && let (Some(a), Some(b)) =
                            (&mut self.views.viewport, &self.views.viewport_b)
                    {
                        a.set_camera(*b.camera());
                    }
                    reports.push((pane.face, report));
                }
                let pane_info: Vec<(Rect, Option<usize>)> =
                    panes.iter().map(|p| (p.rect, p.face)).collect();
                drop(panes);
                self.views.shown = shown;
                for (face, report) in reports {
                    match report {
                        Ok(r) => {
                            if r.updated {
                                self.views.last_content_update = self.clock.frames;
                            }
                            if r.clicked
                                && let Some(face) = face
                            {
                                self.command(&ctx, Command::SetActiveFace(face));
                            }
                        }
                        Err(e) => {
                            // Show the failure once per distinct message.
                            let message = format!("{e:#}");
                            if !self.editor.errors.iter().any(|r| r.message() == message) {
                                self.editor.report_error(&e);
                            }
                        }
                    }
                }
                if model_mode {
                    self.face_labels(ui, &pane_info, layout);
                    if heat && let Some(d) = self.host.current_difference() {
                        let (max, mean) = (d.range.max, d.mean_mm);
                        self.legend(
                            ui,
                            rect,
                            &format!("A ↔ B difference (mm), mean {mean:.2}"),
                            max,
                        );
                    }
                } else if self.editor.showing_registration() {
                    self.registration_label(ui, rect);
                    if self.editor.view.registration_heatmap
                        && let Some(r) = &self.editor.registration
                        && let Some(f) = r.frame(self.editor.registration_frame)
                        && !f.scan_distance_mm.is_empty()
                    {
                        let median = r
                            .result(self.editor.registration_frame)
                            .and_then(crate::editor::registration::median_scan_distance_mm);
                        let title = match median {
                            Some(m) => format!("scan distance (mm), median {m:.2}"),
                            None => "scan distance (mm)".to_owned(),
                        };
                        self.legend(ui, rect, &title, SCAN_DISTANCE_RANGE_MM);
                    }
                }
            }
            _ => {
                ui.centered_and_justified(|ui| {
                    ui.label(
                        RichText::new(format!(
                            "The 3D viewport is not available:\n{}",
                            self.views.viewport_error.as_deref().unwrap_or("no GPU")
                        ))
                        .color(Color32::from_rgb(230, 120, 100)),
                    );
                });
            }
        }

        // Loading indicator over the viewport.
        if let Some(label) = self.busy_label() {
            egui::Area::new(egui::Id::unique("loading_badge"))
                .order(egui::Order::Foreground)
                .fixed_pos(rect.left_top() + Vec2::new(12.0, 48.0))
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
                "Drop to open (a session, or a mesh; a second file opens as overlay)",
                egui::FontId::proportional(20.0),
                Color32::WHITE,
            );
        }

        self.error_toasts(&ctx, rect);
    }

    /// "A" / "B" badges on the panes; the active face's pane gets an accent frame.
    fn face_labels(&self, ui: &egui::Ui, panes: &[(Rect, Option<usize>)], layout: FaceLayout) {
        let Some(model) = &self.editor.model else {
            return;
        };
        let painter = ui.painter();
        let font = egui::FontId::proportional(15.0);
        for (rect, face) in panes {
            let text = match (face, layout) {
                (Some(f), _) => {
                    let active = *f == model.active;
                    if active && panes.len() > 1 {
                        painter.rect_stroke(
                            rect.shrink(1.0),
                            CornerRadius::ZERO,
                            Stroke::new(2.0, accent()),
                            egui::StrokeKind::Inside,
                        );
                    }
                    format!(
                        "Face {}{}",
                        face_label(*f),
                        if active { " · editing" } else { "" }
                    )
                }
                (None, _) => format!(
                    "Face A (solid) · Face B (blue, overlaid) · editing {}",
                    face_label(model.active)
                ),
            };
            let pos = rect.left_top() + Vec2::new(12.0, 12.0);
            let galley = painter.layout_no_wrap(text, font.clone(), Color32::WHITE);
            let bg = Rect::from_min_size(pos, galley.size()).expand2(Vec2::new(8.0, 4.0));
            painter.rect_filled(bg, CornerRadius::same(5), Color32::from_black_alpha(170));
            painter.galley(pos, galley, Color32::WHITE);
        }
    }

    /// "Registration · frame 7 / 40 · …" over the registration view.
    fn registration_label(&self, ui: &egui::Ui, rect: Rect) {
        let Some(r) = &self.editor.registration else {
            return;
        };
        let t = self.editor.registration_frame;
        let (Some(f), Some(result)) = (r.frame(t), r.result(t)) else {
            return;
        };
        let status = match result.quality.status {
            mien_register::FrameStatus::Ok => "registered".to_owned(),
            mien_register::FrameStatus::Interpolated => "interpolated (its scan failed)".to_owned(),
        };
        let text = format!(
            "Registration · {} · frame {} / {} · {status}{}",
            result.name,
            t + 1,
            r.frames.len(),
            if f.scan.is_some() {
                " · scan translucent"
            } else {
                ""
            }
        );
        let painter = ui.painter();
        let pos = rect.left_top() + Vec2::new(12.0, 12.0);
        let galley = painter.layout_no_wrap(text, egui::FontId::proportional(15.0), Color32::WHITE);
        let bg = Rect::from_min_size(pos, galley.size()).expand2(Vec2::new(8.0, 4.0));
        painter.rect_filled(bg, CornerRadius::same(5), Color32::from_black_alpha(170));
        painter.galley(pos, galley, Color32::WHITE);
    }

    /// The heatmap's colour bar from 0 to `max_mm`, with `title`, bottom right of the view.
    fn legend(&mut self, ui: &egui::Ui, rect: Rect, title: &str, max_mm: f32) {
        let texture = self.views.legend.get_or_insert_with(|| {
            let img = mien_render::legend_image(256, 1);
            let color = egui::ColorImage::from_rgba_unmultiplied([256, 1], img.as_raw());
            ui.ctx()
                .load_texture("heatmap_legend", color, egui::TextureOptions::LINEAR)
        });
        let painter = ui.painter();
        let bg = Rect::from_min_size(rect.right_bottom() - LEGEND_BOX - LEGEND_OFFSET, LEGEND_BOX);
        painter.rect_filled(bg, CornerRadius::same(6), Color32::from_black_alpha(190));
        painter.text(
            bg.left_top() + Vec2::new(12.0, 8.0),
            egui::Align2::LEFT_TOP,
            title,
            egui::FontId::proportional(12.0),
            Color32::from_gray(230),
        );
        let bar = Rect::from_min_size(bg.left_top() + Vec2::new(12.0, 26.0), LEGEND_SIZE);
        painter.image(
            texture.id(),
            bar,
            Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            Color32::WHITE,
        );
        let font = egui::FontId::proportional(11.0);
        painter.text(
            bar.left_bottom() + Vec2::new(0.0, 3.0),
            egui::Align2::LEFT_TOP,
            "0",
            font.clone(),
            Color32::from_gray(210),
        );
        painter.text(
            bar.right_bottom() + Vec2::new(0.0, 3.0),
            egui::Align2::RIGHT_TOP,
            format!("{max_mm:.2}"),
            font,
            Color32::from_gray(210),
        );
    }
}

/// The registration's frame over its scan, when the editor shows it: the registered
/// face (template topology, heatmap of its scan distance) with the scan as the overlay.
fn registration_scene<'a>(
    editor: &'a crate::editor::commands::Editor,
    range: &'a mien_render::ScalarRange,
) -> Option<Scene<'a>> {
    if !editor.showing_registration() {
        return None;
    }
    let r = editor.registration.as_ref()?;
    let t = editor
        .registration_frame
        .min(r.frames.len().checked_sub(1)?);
    let f = r.frame(t)?;
    // Unique per (registration, frame): the viewport re-sends only on a change.
    let version = r.id.wrapping_mul(1_000_003).wrapping_add(t as u64 + 1);
    Some(Scene {
        primary: SlotScene {
            entry: Some(&r.entry),
            positions: Some(SlotPositions {
                generation: version,
                positions: &f.positions,
                normals: &f.normals,
            }),
            scalars: (editor.view.registration_heatmap && !f.scan_distance_mm.is_empty())
                .then_some(SlotScalars {
                    version,
                    values: &f.scan_distance_mm,
                    range,
                }),
            normal_map: None,
        },
        overlay: SlotScene {
            entry: f.scan.as_ref(),
            ..SlotScene::default()
        },
    })
}

/// The view settings of pane `i` (the document overlay only shows in the first).
fn view_for(view: &ViewSettings, i: usize) -> ViewSettings {
    let mut v = view.clone();
    if i > 0 {
        v.show_overlay = false;
    }
    v
}
