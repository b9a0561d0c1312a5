//! The Photo section of the side panel (issue 26): *Open image…*, the running photo's
//! stage and progress with Cancel, and the last result: the photo with its 468 landmarks
//! drawn, the camera-frame normal map the network estimated, the note about the faces
//! found, the landmark fit's RMS, the baked map's coverage, and *Apply to face A/B*
//! (undoable: codes + normal map). The normal-map view toggle and strength are in the
//! View section.
//!
//! Reads the editor; returns requests in a [`PanelOutput`].

use egui::{Color32, RichText, Stroke};

use crate::editor::commands::Editor;
use crate::editor::faces::{FACE_COUNT, face_label};
use crate::editor::photo_job::{PhotoDone, PhotoProgress};
use crate::ui::panels::{PanelOutput, PanelRequest, hint, warn_color};

/// Largest side of the images the section uploads, pixels (they are drawn small).
const MAX_TEXTURE_SIDE: u32 = 512;

/// The last result's images as egui textures.
pub struct PhotoTextures {
    pub photo: egui::TextureHandle,
    pub normals: egui::TextureHandle,
}

impl PhotoTextures {
    /// Uploads the photo and the camera-frame normal map of `done` (downscaled).
    pub fn new(ctx: &egui::Context, done: &PhotoDone) -> Self {
        let photo = &done.face.photo.rgb;
        let photo = color_image(photo.width(), photo.height(), |x, y| {
            let p = photo.get_pixel(x, y).0;
            Color32::from_rgb(p[0], p[1], p[2])
        });
        let n = &done.face.normals.normals;
        let normals = color_image(n.width, n.height, |x, y| {
            let i = y as usize * n.width as usize + x as usize;
            match (n.mask.get(i), n.normals.get(i)) {
                (Some(true), Some(v)) => {
                    let c = |c: f32| ((c.clamp(-1.0, 1.0) + 1.0) * 127.5).round() as u8;
                    Color32::from_rgb(c(v[0]), c(v[1]), c(v[2]))
                }
                _ => Color32::from_gray(24),
            }
        });
        Self {
            photo: ctx.load_texture("photo", photo, egui::TextureOptions::LINEAR),
            normals: ctx.load_texture("photo-normals", normals, egui::TextureOptions::LINEAR),
        }
    }
}

/// A `width × height` image sampled from `pixel`, at most [`MAX_TEXTURE_SIDE`] wide or
/// high (nearest-neighbour downscale).
fn color_image(width: u32, height: u32, pixel: impl Fn(u32, u32) -> Color32) -> egui::ColorImage {
    let scale = (width.max(height) as f32 / MAX_TEXTURE_SIDE as f32).max(1.0);
    let w = ((width as f32 / scale).round() as u32).max(1);
    let h = ((height as f32 / scale).round() as u32).max(1);
    let mut pixels = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let sx = ((x as f32 + 0.5) * scale) as u32;
            let sy = ((y as f32 + 0.5) * scale) as u32;
            pixels.push(pixel(
                sx.min(width.saturating_sub(1)),
                sy.min(height.saturating_sub(1)),
            ));
        }
    }
    egui::ColorImage::new([w as usize, h as usize], pixels)
}

/// A running photo as the section shows it.
pub struct PhotoJobView<'a> {
    pub label: &'a str,
    pub progress: PhotoProgress,
    pub cancelling: bool,
}

/// What the section reads.
pub struct PhotoPanelInput<'a> {
    pub editor: &'a Editor,
    pub job: Option<PhotoJobView<'a>>,
    pub last: Option<&'a PhotoDone>,
}

pub fn photo_panel(
    ui: &mut egui::Ui,
    input: &PhotoPanelInput<'_>,
    textures: &mut Option<PhotoTextures>,
    out: &mut PanelOutput,
) {
    ui.horizontal(|ui| {
        if ui
            .add_enabled(input.job.is_none(), egui::Button::new("Open image…"))
            .on_hover_text(
                "Fit the open model to a face photo and bake its normals into a normal map \
                 (or drop an image on the window)",
            )
            .clicked()
        {
            out.requests.push(PanelRequest::PickImage);
        }
    });
    if let Some(job) = &input.job {
        ui.horizontal(|ui| {
            ui.add(egui::Spinner::new().size(12.0));
            // Truncated: a long stage name must not widen the side panel.
            let text = format!(
                "{}: {}",
                job.label,
                if job.progress.stage.is_empty() {
                    "starting"
                } else {
                    &job.progress.stage
                }
            );
            ui.add(egui::Label::new(text.as_str()).truncate())
                .on_hover_text(text);
        });
        ui.add(egui::ProgressBar::new(job.progress.fraction).show_percentage());
        if ui
            .add_enabled(!job.cancelling, egui::Button::new("Cancel"))
            .clicked()
        {
            out.requests.push(PanelRequest::CancelPhoto);
        }
    }
    let Some(done) = input.last else {
        if input.job.is_none() {
            hint(
                ui,
                "Drop a face photo (PNG, JPEG, …) on the window: the model is fitted to its \
                 landmarks and the photo's detail becomes the face's normal map (thesis ch. 6).",
            );
        }
        return;
    };
    let textures = textures.get_or_insert_with(|| PhotoTextures::new(ui.ctx(), done));
    ui.add_space(4.0);
    ui.label(RichText::new(&done.fit.name).strong());
    // Two images side by side in exactly the width there is (anything wider would grow
    // the side panel a little every frame).
    let gap = ui.spacing().item_spacing.x;
    let width = ((ui.available_width() - gap) / 2.0 - 1.0).floor().max(40.0);
    ui.horizontal(|ui| {
        photo_with_landmarks(ui, done, &textures.photo, width);
        let size = textures.normals.size_vec2();
        let height = width * size.y / size.x.max(1.0);
        let size = egui::vec2(width, height);
        ui.add(egui::Image::new((textures.normals.id(), size)).fit_to_exact_size(size))
            .on_hover_text("Camera-frame normals estimated from the photo");
    });
    if let Some(message) = &done.face.message {
        ui.label(RichText::new(message).small().color(warn_color()));
    }
    egui::Grid::new("photo_result")
        .num_columns(2)
        .spacing([12.0, 2.0])
        .show(ui, |ui| {
            ui.label(RichText::new("Landmark RMS").weak());
            ui.label(format!("{:.2} px", done.fit.rms_px));
            ui.end_row();
            ui.label(RichText::new("Coverage").weak());
            ui.label(format!(
                "{:.1} % of the UV map",
                100.0 * done.fit.layer.coverage()
            ))
            .on_hover_text("Texels of the baked normal map that carry detail from the photo");
            ui.end_row();
            ui.label(RichText::new("Time").weak());
            ui.label(format!("{:.1} s", done.elapsed.as_secs_f32()));
            ui.end_row();
        });
    let usable = input
        .editor
        .model
        .as_ref()
        .is_some_and(|m| m.info.id == done.fit.model_id);
    ui.horizontal(|ui| {
        for face in 0..FACE_COUNT {
            if ui
                .add_enabled(
                    usable,
                    egui::Button::new(format!("Apply to face {}", face_label(face))),
                )
                .on_hover_text("The fitted codes and the normal map into this face (undoable)")
                .on_disabled_hover_text(format!("The photo was fitted with {}", done.fit.model_id))
                .clicked()
            {
                out.requests.push(PanelRequest::ApplyPhoto(face));
            }
        }
    });
}

/// The photo at `width` points with its 468 landmarks as dots.
fn photo_with_landmarks(
    ui: &mut egui::Ui,
    done: &PhotoDone,
    texture: &egui::TextureHandle,
    width: f32,
) {
    let (w, h) = done.face.photo.rgb.dimensions();
    let height = width * h as f32 / (w as f32).max(1.0);
    let response = ui
        .add(
            egui::Image::new((texture.id(), egui::vec2(width, height)))
                .fit_to_exact_size(egui::vec2(width, height)),
        )
        .on_hover_text("The photo and the 468 landmarks the model was fitted to");
    let rect = response.rect;
    let scale = rect.width() / (w as f32).max(1.0);
    let painter = ui.painter_at(rect);
    let stroke = Stroke::NONE;
    for p in &done.face.normals.face.landmarks.points {
        painter.circle(
            rect.min + egui::vec2(p.x * scale, p.y * scale),
            0.9,
            Color32::from_rgb(120, 230, 140),
            stroke,
        );
    }
}
