//! The 3D viewport widget.
//!
//! Renders the document's meshes with `mien-render` into its own [`RenderTarget`], sized
//! to the widget in physical pixels (points × pixels-per-point), registers the resolved
//! colour texture with egui-wgpu as a native texture and paints it as an image. The
//! target is recreated (and the texture re-registered under the same id) whenever the
//! widget's pixel size changes.
//!
//! While the user drags (a slider, the camera) the viewport draws into a second,
//! single-sample target at a fraction of the resolution and shows that one; once the
//! interaction has settled it draws the full-quality frame ([`crate::ui::preview`]).
//!
//! The primary slot's normal-map layer (a face's photo detail) is uploaded with
//! `Renderer::set_normal_map` when it changes (and cleared for a mesh without one); the
//! view settings turn it on and off and set its strength.
//!
//! Navigation: left drag orbits, right or middle drag (or shift + left drag) pans, the
//! wheel or a pinch zooms, double-click frames the mesh.

use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use eframe::wgpu;
use egui::{Color32, CursorIcon, PointerButton, Rect, Sense, Vec2};
use glam::Vec3;
use mien_render::{
    MeshSlot, OrbitCamera, RenderTarget, Renderer, RendererOptions, ScalarRange, SceneStyle,
};

use crate::editor::commands::ViewSettings;
use crate::editor::document::{Document, MeshEntry, Slot};
use crate::editor::normal_map_layer::NormalMapLayer;
use crate::ui::preview::{FrameQuality, PreviewOptions, PreviewScheduler};

/// Decoded positions (and normals) to show in a slot instead of the entry's own, with
/// the model generation they came from (re-sent only when it changes).
#[derive(Debug, Clone, Copy)]
pub struct SlotPositions<'a> {
    pub generation: u64,
    pub positions: &'a [Vec3],
    pub normals: &'a [Vec3],
}

/// Per-vertex scalars (heatmap) of a slot, re-sent only when `version` changes.
#[derive(Debug, Clone, Copy)]
pub struct SlotScalars<'a> {
    pub version: u64,
    pub values: &'a [f32],
    pub range: &'a ScalarRange,
}

/// What one mesh slot of the viewport shows.
#[derive(Debug, Clone, Copy, Default)]
pub struct SlotScene<'a> {
    pub entry: Option<&'a Arc<MeshEntry>>,
    pub positions: Option<SlotPositions<'a>>,
    pub scalars: Option<SlotScalars<'a>>,
    /// The tangent-space normal map drawn on the mesh (primary slot only).
    pub normal_map: Option<&'a Arc<NormalMapLayer>>,
}

/// What the viewport shows this frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct Scene<'a> {
    pub primary: SlotScene<'a>,
    pub overlay: SlotScene<'a>,
}

impl<'a> Scene<'a> {
    /// The document's meshes as they are (no decoded positions, no scalars).
    pub fn of_document(document: &'a Document) -> Self {
        Self {
            primary: SlotScene {
                entry: document.primary.as_ref(),
                ..SlotScene::default()
            },
            overlay: SlotScene {
                entry: document.overlay.as_ref(),
                ..SlotScene::default()
            },
        }
    }

    fn slot(&self, slot: Slot) -> &SlotScene<'a> {
        match slot {
            Slot::Primary => &self.primary,
            Slot::Overlay => &self.overlay,
        }
    }
}

/// What happened in the viewport this frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ViewportReport {
    pub interaction: ViewportInteraction,
    /// New positions or scalars went to the GPU this frame.
    pub updated: bool,
    /// The user clicked into the viewport (without dragging).
    pub clicked: bool,
}

/// Options of the viewport.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewportOptions {
    /// MSAA samples (1 or 4).
    pub sample_count: u32,
    /// Radians of orbit per point of drag.
    pub orbit_speed: f32,
    /// Zoom factor exponent per point of wheel scroll.
    pub wheel_zoom_speed: f32,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f32,
    /// Background gradient behind the meshes.
    pub background: BackgroundGradient,
    /// The cheap frame drawn while a slider or the camera is dragged.
    pub preview: PreviewOptions,
}

/// A vertical background gradient (sRGB colours).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackgroundGradient {
    pub top: Color32,
    pub bottom: Color32,
}

impl Default for BackgroundGradient {
    fn default() -> Self {
        Self {
            top: Color32::from_rgb(58, 62, 70),
            bottom: Color32::from_rgb(22, 23, 27),
        }
    }
}

fn paint_gradient(painter: &egui::Painter, rect: Rect, gradient: &BackgroundGradient) {
    let mut mesh = egui::Mesh::default();
    mesh.colored_vertex(rect.left_top(), gradient.top);
    mesh.colored_vertex(rect.right_top(), gradient.top);
    mesh.colored_vertex(rect.right_bottom(), gradient.bottom);
    mesh.colored_vertex(rect.left_bottom(), gradient.bottom);
    mesh.add_triangle(0, 1, 2);
    mesh.add_triangle(0, 2, 3);
    painter.add(egui::Shape::mesh(mesh));
}

impl Default for ViewportOptions {
    fn default() -> Self {
        Self {
            sample_count: 4,
            orbit_speed: 0.008,
            wheel_zoom_speed: 0.0025,
            fov_y_deg: 30.0,
            background: BackgroundGradient::default(),
            preview: PreviewOptions::default(),
        }
    }
}

/// The texture format egui-wgpu expects for native textures (it samples raw bytes as
/// sRGB-encoded values); mien-render writes sRGB-encoded values into `Unorm` targets.
const VIEWPORT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// What the user did in the viewport this frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ViewportInteraction {
    pub orbiting: bool,
    pub panning: bool,
}

/// A render target and the egui texture id it is registered under.
#[derive(Default)]
struct ShownTarget {
    target: Option<RenderTarget>,
    texture_id: Option<egui::TextureId>,
}

impl ShownTarget {
    /// Makes sure the target has `width × height` pixels and `options`, and is
    /// registered with egui (re-registered under the same id when recreated).
    fn ensure(
        &mut self,
        rs: &egui_wgpu::RenderState,
        (width, height): (u32, u32),
        options: &RendererOptions,
    ) -> Option<egui::TextureId> {
        let up_to_date = self
            .target
            .as_ref()
            .is_some_and(|t| t.size() == (width, height) && t.options() == options);
        if !up_to_date {
            let target = RenderTarget::new(&rs.device, width, height, options);
            let mut egui_renderer = rs.renderer.write();
            match self.texture_id {
                Some(id) => egui_renderer.update_egui_texture_from_wgpu_texture(
                    &rs.device,
                    target.color_view(),
                    wgpu::FilterMode::Linear,
                    id,
                ),
                None => {
                    self.texture_id = Some(egui_renderer.register_native_texture(
                        &rs.device,
                        target.color_view(),
                        wgpu::FilterMode::Linear,
                    ));
                }
            }
            self.target = Some(target);
        }
        self.texture_id
    }
}

/// The 3D viewport: renderer, render targets (full quality and preview), camera.
pub struct Viewport {
    options: ViewportOptions,
    renderer: Renderer,
    renderer_options: RendererOptions,
    full: ShownTarget,
    preview: ShownTarget,
    scheduler: PreviewScheduler,
    /// The key of the previous frame, whatever its quality (change detection).
    previous_key: Option<RenderKey>,
    /// What the preview target currently shows (its `size` is the full frame's).
    last_preview: Option<RenderKey>,
    /// Which target the last frame showed.
    shown: FrameQuality,
    camera: OrbitCamera,
    /// Ids of the document entries uploaded to the GPU, per slot.
    uploaded: [Option<u64>; 2],
    frame_all_pending: bool,
    /// (primary entry id, frames drawn with it), for `--screenshot`.
    drawn: (Option<u64>, u32),
    /// What the full-quality target currently shows.
    last_render: Option<RenderKey>,
    /// Bumped by every in-place position or scalar update (and normal-map change).
    content_version: u64,
    /// The normal-map layer on the GPU (compared by identity).
    normal_map: Option<Arc<NormalMapLayer>>,
    /// Model generation of the positions on the GPU, per slot (0: the entry's own).
    positions_generation: [u64; 2],
    /// Version of the scalars on the GPU, per slot (`None`: no scalars).
    scalars_version: [Option<u64>; 2],
}

/// Everything a rendered frame depends on; equal keys give equal pictures.
#[derive(Debug, Clone, PartialEq)]
struct RenderKey {
    camera: OrbitCamera,
    style: SceneStyle,
    meshes: [Option<u64>; 2],
    size: (u32, u32),
    /// Bumped by every in-place position or scalar update.
    content_version: u64,
}

impl std::fmt::Debug for Viewport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewport")
            .field("camera", &self.camera)
            .field("target", &self.full.target.as_ref().map(RenderTarget::size))
            .field("shown", &self.shown)
            .finish_non_exhaustive()
    }
}

fn slot_index(slot: Slot) -> usize {
    match slot {
        Slot::Primary => 0,
        Slot::Overlay => 1,
    }
}

fn render_slot(slot: Slot) -> MeshSlot {
    match slot {
        Slot::Primary => MeshSlot::Primary,
        Slot::Overlay => MeshSlot::Overlay,
    }
}

impl Viewport {
    /// Builds the renderer on eframe's device.
    pub fn new(rs: &egui_wgpu::RenderState, options: &ViewportOptions) -> anyhow::Result<Self> {
        let renderer_options = RendererOptions {
            color_format: VIEWPORT_FORMAT,
            sample_count: options.sample_count,
        };
        let renderer = Renderer::new(&rs.device, &renderer_options)
            .context("could not build the 3D renderer")?;
        let camera = OrbitCamera {
            fov_y: options.fov_y_deg.to_radians(),
            ..OrbitCamera::default()
        };
        Ok(Self {
            options: options.clone(),
            renderer,
            renderer_options,
            full: ShownTarget::default(),
            preview: ShownTarget::default(),
            scheduler: PreviewScheduler::default(),
            previous_key: None,
            last_preview: None,
            shown: FrameQuality::Full,
            camera,
            uploaded: [None, None],
            frame_all_pending: true,
            drawn: (None, 0),
            last_render: None,
            content_version: 0,
            normal_map: None,
            positions_generation: [0, 0],
            scalars_version: [None, None],
        })
    }

    /// Frames the primary mesh on the next draw.
    pub fn request_frame_all(&mut self) {
        self.frame_all_pending = true;
    }

    pub fn front_view(&mut self) {
        self.camera.front_view();
    }

    pub fn side_view(&mut self) {
        self.camera.side_view();
    }

    pub fn camera(&self) -> &OrbitCamera {
        &self.camera
    }

    /// Moves the camera (session restore, camera shared between side-by-side views).
    pub fn set_camera(&mut self, camera: OrbitCamera) {
        self.camera = camera;
        self.frame_all_pending = false;
    }

    /// Which target the last frame showed (the preview while something is dragged).
    pub fn shown_quality(&self) -> FrameQuality {
        self.shown
    }

    /// Whether the next draw frames the mesh.
    pub fn frame_all_pending(&self) -> bool {
        self.frame_all_pending
    }

    /// Model generation of the positions shown in `slot` (0: the entry's own).
    pub fn positions_generation(&self, slot: Slot) -> u64 {
        self.positions_generation[slot_index(slot)]
    }

    /// How many frames have been drawn showing the primary entry `entry_id`.
    pub fn frames_drawn_with(&self, entry_id: u64) -> u32 {
        match self.drawn {
            (Some(id), n) if id == entry_id => n,
            _ => 0,
        }
    }

    /// Lays out the viewport over all available space, handles navigation, uploads what
    /// changed, renders and paints. Errors (GPU upload failures) are returned for the app
    /// to report; the viewport still paints what it has.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        rs: &egui_wgpu::RenderState,
        scene: &Scene<'_>,
        view: &ViewSettings,
    ) -> anyhow::Result<ViewportReport> {
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        let interaction = self.handle_input(ui, &response, rect);
        let mut report = ViewportReport {
            interaction,
            updated: false,
            clicked: response.clicked(),
        };

        let upload = self.sync_meshes(rs, scene);
        let content = self
            .sync_content(rs, scene)
            .and_then(|updated| Ok(self.sync_normal_map(rs, scene)? || updated));
        report.updated = matches!(content, Ok(true));

        if self.frame_all_pending {
            if let Some(bounds) = scene.primary.entry.and_then(|e| e.bounds) {
                self.camera.frame(&bounds);
            }
            self.frame_all_pending = false;
        }

        let ppp = ui.ctx().pixels_per_point();
        let width = (rect.width() * ppp).round().max(1.0) as u32;
        let height = (rect.height() * ppp).round().max(1.0) as u32;
        let full_size = (width, height);
        let full_texture = self.full.ensure(rs, full_size, &self.renderer_options);

        let style = SceneStyle {
            wireframe: view.wireframe,
            show_overlay: view.show_overlay,
            overlay_opacity: view.overlay_opacity,
            show_scalars: self.scalars_version.iter().any(Option::is_some),
            use_normal_map: view.normal_map,
            normal_map_strength: view.normal_map_strength,
            // The renderer draws the gradient in its own pass, so egui paints one opaque
            // image over the widget instead of a gradient plus a blended image (on a
            // software rasterizer every full-widget layer egui paints costs a frame's
            // worth of fill).
            background: egui::Rgba::from(self.options.background.top).to_array(),
            background_bottom: Some(egui::Rgba::from(self.options.background.bottom).to_array()),
            ..SceneStyle::default()
        };
        // Redraw only when something visible changed: a heavy scan on a software
        // rasterizer then costs nothing while the user works in the panels.
        let key = RenderKey {
            camera: self.camera,
            style,
            meshes: self.uploaded,
            size: full_size,
            content_version: self.content_version,
        };
        let changed = self.previous_key.as_ref() != Some(&key);
        self.previous_key = Some(key.clone());
        let interacting = ui.input(|i| {
            i.pointer.any_down() || i.smooth_scroll_delta != Vec2::ZERO || i.zoom_delta() != 1.0
        });
        let decision =
            self.scheduler
                .decide(&self.options.preview, Instant::now(), changed, interacting);
        if let Some(after) = decision.repaint_after {
            ui.ctx().request_repaint_after(after);
        }

        let mut texture_id = full_texture;
        let mut quality = FrameQuality::Full;
        if decision.quality == FrameQuality::Preview {
            let preview_options = RendererOptions {
                sample_count: 1,
                ..self.renderer_options
            };
            let size = self.options.preview.preview_size(full_size);
            if let (Some(id), Some(target)) = (
                self.preview.ensure(rs, size, &preview_options),
                self.preview.target.as_ref(),
            ) {
                if self.last_preview.as_ref() != Some(&key) {
                    match self.renderer.try_render(
                        &rs.device,
                        &rs.queue,
                        target,
                        &self.camera,
                        &key.style,
                    ) {
                        Ok(_) => self.last_preview = Some(key.clone()),
                        Err(e) => log::error!("viewport preview skipped: {e}"),
                    }
                }
                if self.last_preview.as_ref() == Some(&key) {
                    texture_id = Some(id);
                    quality = FrameQuality::Preview;
                }
            }
        }
        if quality == FrameQuality::Full
            && let Some(target) = self.full.target.as_ref()
            && self.last_render.as_ref() != Some(&key)
        {
            match self
                .renderer
                .try_render(&rs.device, &rs.queue, target, &self.camera, &key.style)
            {
                Ok(_) => self.last_render = Some(key),
                Err(e) => log::error!("viewport frame skipped: {e}"),
            }
        }
        self.shown = quality;

        let painter = ui.painter_at(rect);
        if texture_id.is_none() {
            // No GPU frame to show: paint the gradient with egui.
            paint_gradient(&painter, rect, &self.options.background);
        }
        if let Some(id) = texture_id {
            let uv = Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
            painter.image(id, rect, uv, Color32::WHITE);
        }
        if scene.primary.entry.is_none() {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Drop a mesh here or use File › Open",
                egui::FontId::proportional(18.0),
                Color32::from_gray(140),
            );
        }
        self.paint_axis_gizmo(&painter, rect);

        let primary_id = scene.primary.entry.map(|e| e.id);
        if self.drawn.0 == primary_id && self.uploaded[0] == primary_id {
            self.drawn.1 = self.drawn.1.saturating_add(1);
        } else {
            self.drawn = (primary_id, u32::from(self.uploaded[0] == primary_id));
        }

        upload.and(content).map(|_| report)
    }

    /// Sends decoded positions and scalars whose generation/version changed. Returns
    /// whether anything was sent.
    fn sync_content(
        &mut self,
        rs: &egui_wgpu::RenderState,
        scene: &Scene<'_>,
    ) -> anyhow::Result<bool> {
        let mut updated = false;
        let mut result = Ok(());
        for slot in [Slot::Primary, Slot::Overlay] {
            let i = slot_index(slot);
            let content = scene.slot(slot);
            if self.uploaded[i].is_none() || self.uploaded[i] != content.entry.map(|e| e.id) {
                continue;
            }
            if let Some(p) = content.positions
                && p.generation != self.positions_generation[i]
            {
                self.positions_generation[i] = p.generation;
                match self.renderer.update_positions(
                    &rs.queue,
                    render_slot(slot),
                    p.positions,
                    p.normals,
                ) {
                    Ok(()) => updated = true,
                    Err(e) => {
                        if result.is_ok() {
                            result = Err(anyhow::Error::new(e)
                                .context("Could not update the model face on the GPU"));
                        }
                    }
                }
            }
            let wanted = content.scalars.map(|s| s.version);
            if wanted != self.scalars_version[i] {
                self.scalars_version[i] = wanted;
                let scalars = content.scalars.map(|s| (s.values, s.range.clone()));
                match self
                    .renderer
                    .set_scalars(&rs.queue, render_slot(slot), scalars)
                {
                    Ok(()) => updated = true,
                    Err(e) => {
                        self.scalars_version[i] = None;
                        if result.is_ok() {
                            result = Err(anyhow::Error::new(e)
                                .context("Could not show the difference heatmap"));
                        }
                    }
                }
            }
        }
        if updated {
            self.content_version += 1;
        }
        result.map(|()| updated)
    }

    /// Uploads the primary slot's normal map when it changed (or clears it). Returns
    /// whether anything was sent.
    fn sync_normal_map(
        &mut self,
        rs: &egui_wgpu::RenderState,
        scene: &Scene<'_>,
    ) -> anyhow::Result<bool> {
        let wanted = scene.primary.normal_map;
        let same = match (&self.normal_map, wanted) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        };
        if same {
            return Ok(false);
        }
        // Marked as handled even on failure, so a bad map is reported once.
        self.normal_map = wanted.cloned();
        self.content_version += 1;
        let image = wanted.map(|layer| layer.map.to_rgba8());
        self.renderer
            .set_normal_map(&rs.device, &rs.queue, image.as_ref())
            .with_context(|| {
                format!(
                    "Could not upload the normal map {} to the GPU",
                    wanted.map_or("", |l| l.name.as_str())
                )
            })?;
        Ok(true)
    }

    /// Uploads meshes whose entry changed since the last frame.
    fn sync_meshes(
        &mut self,
        rs: &egui_wgpu::RenderState,
        scene: &Scene<'_>,
    ) -> anyhow::Result<()> {
        let mut result = Ok(());
        for slot in [Slot::Primary, Slot::Overlay] {
            let entry = scene.slot(slot).entry;
            let id = entry.map(|e| e.id);
            let i = slot_index(slot);
            if self.uploaded[i] == id {
                continue;
            }
            // Mark as handled even on failure, so a bad mesh is reported once.
            self.uploaded[i] = id;
            self.positions_generation[i] = 0;
            self.scalars_version[i] = None;
            if let Err(e) = self.renderer.set_mesh(
                &rs.device,
                &rs.queue,
                render_slot(slot),
                entry.map(|e| e.mesh.as_ref()),
            ) {
                let name = entry.map(|e| e.name.as_str()).unwrap_or("mesh");
                if result.is_ok() {
                    result = Err(anyhow::Error::new(e)
                        .context(format!("Could not upload {name} to the GPU")));
                }
            }
        }
        result
    }

    fn handle_input(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        rect: Rect,
    ) -> ViewportInteraction {
        let mut interaction = ViewportInteraction::default();
        let ppp = ui.ctx().pixels_per_point();
        let shift = ui.input(|i| i.modifiers.shift);
        let delta = response.drag_delta();

        let panning = response.dragged_by(PointerButton::Secondary)
            || response.dragged_by(PointerButton::Middle)
            || (shift && response.dragged_by(PointerButton::Primary));
        let orbiting = !panning && response.dragged_by(PointerButton::Primary);

        if panning && delta != Vec2::ZERO {
            self.camera
                .pan(delta.x * ppp, delta.y * ppp, rect.height() * ppp);
            interaction.panning = true;
        } else if orbiting && delta != Vec2::ZERO {
            // Grab-and-turn: dragging right turns the face to its left (camera yaw −).
            self.camera.orbit(
                -delta.x * self.options.orbit_speed,
                delta.y * self.options.orbit_speed,
            );
            interaction.orbiting = true;
        }
        if panning {
            ui.ctx().set_cursor_icon(CursorIcon::Move);
        } else if orbiting {
            ui.ctx().set_cursor_icon(CursorIcon::Grabbing);
        }

        if response.double_clicked() {
            self.frame_all_pending = true;
        }

        if response.hovered() {
            let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            let mut factor = zoom;
            if scroll != 0.0 {
                factor *= (scroll * self.options.wheel_zoom_speed).exp();
            }
            if factor != 1.0 && factor.is_finite() && factor > 0.0 {
                self.camera.zoom(factor);
            }
        }
        interaction
    }

    /// A small orientation gizmo (x red, y green, z blue) in the bottom-left corner.
    fn paint_axis_gizmo(&self, painter: &egui::Painter, rect: Rect) {
        let view = self.camera.view_from_world();
        let origin = axis_gizmo_rect(rect).center();
        let len = AXIS_GIZMO_LENGTH;
        let axes = [
            (glam::Vec3::X, Color32::from_rgb(230, 90, 80), "x"),
            (glam::Vec3::Y, Color32::from_rgb(120, 200, 90), "y"),
            (glam::Vec3::Z, Color32::from_rgb(90, 140, 240), "z"),
        ];
        // Draw the axes pointing away from the viewer first.
        let mut projected: Vec<(f32, Vec2, Color32, &str)> = axes
            .iter()
            .map(|(axis, color, label)| {
                let v = view.transform_vector3(*axis);
                (v.z, Vec2::new(v.x, -v.y) * len, *color, *label)
            })
            .collect();
        projected.sort_by(|a, b| a.0.total_cmp(&b.0));
        painter.circle_filled(origin, len + 8.0, Color32::from_black_alpha(70));
        for (_, d, color, label) in projected {
            let tip = origin + d;
            painter.line_segment([origin, tip], egui::Stroke::new(2.0, color));
            painter.text(
                origin + d * 1.3,
                egui::Align2::CENTER_CENTER,
                label,
                egui::FontId::proportional(11.0),
                color,
            );
        }
    }
}

/// Length of the axis gizmo's arrows, in points.
const AXIS_GIZMO_LENGTH: f32 = 22.0;

/// Where the axis gizmo (its disc and labels) sits in a view of rect `view`: the
/// bottom-left corner. Other overlays keep out of it.
pub fn axis_gizmo_rect(view: Rect) -> Rect {
    let origin = view.left_bottom() + Vec2::new(34.0, -34.0);
    // The disc is 8 points wider than the arrows; the labels sit at 1.3 × their length.
    let radius = (AXIS_GIZMO_LENGTH + 8.0).max(AXIS_GIZMO_LENGTH * 1.3 + 6.0);
    Rect::from_center_size(origin, Vec2::splat(2.0 * radius))
}
