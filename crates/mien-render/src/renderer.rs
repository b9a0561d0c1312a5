//! The mesh renderer: two mesh slots, a normal map, and one render pass per frame.
//!
//! Frame path (`render`): three `queue.write_buffer` calls (frame uniform, two slot
//! uniforms), one command encoder, one render pass (an indexed draw per mesh; the
//! wireframe primary is drawn non-indexed for its barycentrics), one submit. Buffers, bind groups and
//! pipelines are created only in `new`, `set_mesh` and `set_normal_map`, so the frame
//! path allocates no GPU resources. Colours in [`SceneStyle`] are linear; they are
//! encoded for the target format (hardware sRGB or shader encode). Conventions of the
//! matrices and spaces are those of [`crate::OrbitCamera`].

use glam::Vec3;
use mien_mesh::TriangleMesh;

use crate::gpu_mesh::GpuMesh;
use crate::normal_map::{NormalMapTexture, create_sampler};
use crate::pipeline_mesh::MeshPipelines;
use crate::uniforms::{FrameUniforms, LightUniform, SlotUniforms, flags};
use crate::{
    OrbitCamera, RenderError, RenderTarget, RendererOptions, ScalarRange, SceneStyle,
    WireframeStyle,
};

/// Brightness factor of back faces (two-sided lighting for open scans).
const BACK_FACE_BRIGHTNESS: f32 = 0.55;
/// Default albedo of the overlay mesh, linear RGB: a cool blue that reads against the
/// warm grey primary.
const DEFAULT_OVERLAY_COLOR: [f32; 3] = [0.25, 0.45, 0.9];

/// Which mesh a call refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeshSlot {
    /// The opaque mesh (the model or the scan being edited).
    Primary,
    /// A second mesh drawn semi-transparent over the primary (scan vs registration).
    Overlay,
}

/// Whether the normal map is applied to the primary mesh, and if not, why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NormalMapStatus {
    /// No normal map is set.
    NoMap,
    /// A map is set but there is no primary mesh.
    NoMesh,
    /// The primary mesh has no UVs: the map is skipped.
    MissingUvs,
    /// The map is applied; `computed_tangents` when the mesh had no tangents and they
    /// were computed by the renderer.
    Active { computed_tangents: bool },
}

/// A linear RGBA colour clamped to `0..=1`, non-finite channels 0 (alpha 1).
fn sanitize_color(c: [f32; 4]) -> [f32; 4] {
    let ch = |v: f32, fallback: f32| {
        if v.is_finite() {
            v.clamp(0.0, 1.0)
        } else {
            fallback
        }
    };
    [ch(c[0], 0.0), ch(c[1], 0.0), ch(c[2], 0.0), ch(c[3], 1.0)]
}

/// Whether a draw goes through the index buffer or pulls 3 vertices per triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Indexed {
    Yes,
    No,
}

/// Draws up to two meshes into a [`RenderTarget`].
pub struct Renderer {
    options: RendererOptions,
    pipelines: MeshPipelines,
    frame_uniform: wgpu::Buffer,
    frame_bind_group: wgpu::BindGroup,
    sampler: wgpu::Sampler,
    normal_map: NormalMapTexture,
    primary: Option<GpuMesh>,
    overlay: Option<GpuMesh>,
    wireframe: WireframeStyle,
    overlay_color: [f32; 3],
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("options", &self.options)
            .field(
                "primary_vertices",
                &self.primary.as_ref().map(GpuMesh::vertex_count),
            )
            .field(
                "overlay_vertices",
                &self.overlay.as_ref().map(GpuMesh::vertex_count),
            )
            .finish_non_exhaustive()
    }
}

impl Renderer {
    /// Builds the pipelines for `options` (colour format, MSAA sample count), and the
    /// single-sample pipelines of the same format when `options.sample_count` is not 1.
    pub fn new(device: &wgpu::Device, options: &RendererOptions) -> Result<Self, RenderError> {
        // Capture validation errors of pipeline creation (e.g. an unsupported format)
        // instead of letting them reach the uncaptured-error handler.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipelines = MeshPipelines::new(device, options)?;
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(err.to_string()));
        }
        let frame_uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("mien frame uniform"),
            size: size_of::<FrameUniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let frame_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("mien frame"),
            layout: &pipelines.frame_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: frame_uniform.as_entire_binding(),
            }],
        });
        let sampler = create_sampler(device);
        let normal_map = NormalMapTexture::placeholder(device, &pipelines.texture_layout, &sampler);
        Ok(Self {
            options: *options,
            pipelines,
            frame_uniform,
            frame_bind_group,
            sampler,
            normal_map,
            primary: None,
            overlay: None,
            wireframe: WireframeStyle::default(),
            overlay_color: DEFAULT_OVERLAY_COLOR,
        })
    }

    /// The options the pipelines were built for.
    pub fn options(&self) -> &RendererOptions {
        &self.options
    }

    fn slot_mut(&mut self, slot: MeshSlot) -> &mut Option<GpuMesh> {
        match slot {
            MeshSlot::Primary => &mut self.primary,
            MeshSlot::Overlay => &mut self.overlay,
        }
    }

    fn slot_ref(&self, slot: MeshSlot) -> Option<&GpuMesh> {
        match slot {
            MeshSlot::Primary => self.primary.as_ref(),
            MeshSlot::Overlay => self.overlay.as_ref(),
        }
    }

    /// Uploads `mesh` into `slot` (validated; normals computed if missing, tangents
    /// computed if missing and UVs exist), or clears the slot with `None`. Buffers of the
    /// previous mesh are reused when large enough. Scalars of the slot are reset.
    pub fn set_mesh(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        slot: MeshSlot,
        mesh: Option<&TriangleMesh>,
    ) -> Result<(), RenderError> {
        let Some(mesh) = mesh else {
            *self.slot_mut(slot) = None;
            return Ok(());
        };
        let previous = self.slot_mut(slot).take();
        let scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let uploaded = GpuMesh::upload(device, queue, &self.pipelines.slot_layout, previous, mesh);
        let oom = pollster::block_on(scope.pop());
        let uploaded = uploaded?;
        if let Some(err) = oom {
            return Err(RenderError::Gpu(err.to_string()));
        }
        *self.slot_mut(slot) = Some(uploaded);
        Ok(())
    }

    /// Number of vertices in `slot` (0 when empty).
    pub fn vertex_count(&self, slot: MeshSlot) -> usize {
        self.slot_ref(slot).map_or(0, GpuMesh::vertex_count)
    }

    /// Fast path for slider moves: rewrites positions (and normals) of the mesh in
    /// `slot` in place. `positions.len()` must equal the vertex count; `normals` must
    /// too, or be empty to recompute area-weighted normals on the CPU. Topology, UVs and
    /// tangents are kept (tangents are re-orthogonalised against the new normals in the
    /// shader).
    pub fn update_positions(
        &mut self,
        queue: &wgpu::Queue,
        slot: MeshSlot,
        positions: &[Vec3],
        normals: &[Vec3],
    ) -> Result<(), RenderError> {
        self.slot_mut(slot)
            .as_mut()
            .ok_or(RenderError::EmptySlot(slot))?
            .write_positions(queue, positions, normals)
    }

    /// Per-vertex scalars shown through the colour map when `SceneStyle::show_scalars`,
    /// with the range mapped onto it; `None` to disable. Values outside the range clamp;
    /// NaN values show grey.
    pub fn set_scalars(
        &mut self,
        queue: &wgpu::Queue,
        slot: MeshSlot,
        scalars: Option<(&[f32], ScalarRange)>,
    ) -> Result<(), RenderError> {
        let mesh = self
            .slot_mut(slot)
            .as_mut()
            .ok_or(RenderError::EmptySlot(slot))?;
        match scalars {
            Some((values, range)) => mesh.write_scalars(queue, Some((values, &range))),
            None => mesh.write_scalars(queue, None),
        }
    }

    /// Sets the tangent-space normal map of the primary mesh (see `normal_map.rs` for the
    /// conventions), or removes it with `None`. The map needs UVs on the primary mesh;
    /// tangents are computed when the mesh has none. Check [`Self::normal_map_status`].
    pub fn set_normal_map(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        image: Option<&image::RgbaImage>,
    ) -> Result<(), RenderError> {
        self.normal_map = match image {
            Some(img) => NormalMapTexture::new(
                device,
                queue,
                &self.pipelines.texture_layout,
                &self.sampler,
                img,
            )?,
            None => {
                NormalMapTexture::placeholder(device, &self.pipelines.texture_layout, &self.sampler)
            }
        };
        if let NormalMapStatus::MissingUvs = self.normal_map_status() {
            log::warn!("normal map set, but the primary mesh has no UVs: the map is skipped");
        }
        Ok(())
    }

    /// Whether the normal map is applied, and why not.
    pub fn normal_map_status(&self) -> NormalMapStatus {
        if !self.normal_map.is_map {
            return NormalMapStatus::NoMap;
        }
        match &self.primary {
            None => NormalMapStatus::NoMesh,
            Some(m) if !m.has_uv() || !m.has_tangent() => NormalMapStatus::MissingUvs,
            Some(m) => NormalMapStatus::Active {
                computed_tangents: m.tangents_computed(),
            },
        }
    }

    /// Colour and width of the wireframe layer.
    pub fn set_wireframe_style(&mut self, style: WireframeStyle) {
        self.wireframe = style;
    }

    /// Albedo of the overlay mesh, linear RGB.
    pub fn set_overlay_color(&mut self, color: [f32; 3]) {
        self.overlay_color = color;
    }

    /// Draws the scene into `target`; errors (a target built with other options) are
    /// logged and the frame is skipped. See [`Self::try_render`].
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        target: &RenderTarget,
        camera: &OrbitCamera,
        style: &SceneStyle,
    ) {
        if let Err(e) = self.try_render(device, queue, target, camera, style) {
            log::error!("mien-render: frame skipped: {e}");
        }
    }

    /// Like [`Self::render`], but returns the error. Submits the work; call
    /// `device.poll` or [`crate::read_target_to_image`] to wait for it.
    pub fn try_render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        target: &RenderTarget,
        camera: &OrbitCamera,
        style: &SceneStyle,
    ) -> Result<wgpu::SubmissionIndex, RenderError> {
        let to = target.options();
        let pair = self
            .pipelines
            .for_samples(to.sample_count)
            .filter(|_| to.color_format == self.options.color_format)
            .ok_or_else(|| RenderError::TargetMismatch {
                target_format: to.color_format,
                target_samples: to.sample_count,
                renderer_format: self.options.color_format,
                renderer_samples: self.pipelines.sample_counts(),
            })?;

        queue.write_buffer(
            &self.frame_uniform,
            0,
            bytemuck::bytes_of(&self.frame_uniforms(target, camera, style)),
        );
        let draw_primary = self.primary.is_some();
        let draw_overlay = style.show_overlay && self.overlay.is_some();
        // The wireframe needs per-corner barycentrics (non-indexed vertex pulling), the
        // normal map the full-featured stages; everything else takes the lean indexed draw.
        let mut primary_draw = (&pair.opaque, Indexed::Yes);
        if let Some(m) = &self.primary {
            let u = self.slot_uniforms(m, MeshSlot::Primary, style);
            queue.write_buffer(m.uniform(), 0, bytemuck::bytes_of(&u));
            if u.flags[0] & flags::WIREFRAME != 0 {
                primary_draw = (&pair.opaque_wireframe, Indexed::No);
            } else if u.flags[0] & flags::NORMAL_MAP != 0 {
                primary_draw = (&pair.opaque_mapped, Indexed::Yes);
            }
        }
        if let (true, Some(m)) = (draw_overlay, &self.overlay) {
            let u = self.slot_uniforms(m, MeshSlot::Overlay, style);
            queue.write_buffer(m.uniform(), 0, bytemuck::bytes_of(&u));
        }

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("mien frame"),
        });
        {
            let (view, resolve_target) = target.color_attachment();
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("mien mesh pass"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(self.clear_color(style.background)),
                        // The MSAA samples are not needed after the resolve.
                        store: if resolve_target.is_some() {
                            wgpu::StoreOp::Discard
                        } else {
                            wgpu::StoreOp::Store
                        },
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: target.depth_view(),
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.frame_bind_group, &[]);
            if style.background_bottom.is_some() {
                pass.set_pipeline(&pair.background);
                pass.draw(0..3, 0..1);
            }
            pass.set_bind_group(2, &self.normal_map.bind_group, &[]);
            if let (true, Some(m)) = (draw_primary, &self.primary) {
                let (pipeline, indexed) = primary_draw;
                pass.set_pipeline(pipeline);
                pass.set_bind_group(1, m.bind_group(), &[]);
                match indexed {
                    Indexed::No => pass.draw(0..m.draw_vertex_count(), 0..1),
                    Indexed::Yes => {
                        pass.set_index_buffer(
                            m.index_buffer().slice(..),
                            wgpu::IndexFormat::Uint32,
                        );
                        pass.draw_indexed(0..m.draw_vertex_count(), 0, 0..1);
                    }
                }
            }
            if let (true, Some(m)) = (draw_overlay, &self.overlay) {
                pass.set_pipeline(&pair.overlay);
                pass.set_bind_group(1, m.bind_group(), &[]);
                pass.set_index_buffer(m.index_buffer().slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..m.draw_vertex_count(), 0, 0..1);
            }
        }
        Ok(queue.submit(Some(encoder.finish())))
    }

    /// Clear value for the attachment: linear for sRGB formats (the hardware encodes),
    /// pre-encoded otherwise.
    fn clear_color(&self, bg: [f32; 4]) -> wgpu::Color {
        let enc = |c: f32| {
            let c = if c.is_finite() {
                c.clamp(0.0, 1.0)
            } else {
                0.0
            };
            if self.options.shader_encodes_srgb() {
                crate::linear_to_srgb(c)
            } else {
                c
            }
        };
        wgpu::Color {
            r: f64::from(enc(bg[0])),
            g: f64::from(enc(bg[1])),
            b: f64::from(enc(bg[2])),
            a: f64::from(if bg[3].is_finite() {
                bg[3].clamp(0.0, 1.0)
            } else {
                1.0
            }),
        }
    }

    fn frame_uniforms(
        &self,
        target: &RenderTarget,
        camera: &OrbitCamera,
        style: &SceneStyle,
    ) -> FrameUniforms {
        let lights = style.lighting.lights().map(|l| {
            let dir = l.direction.normalize_or(Vec3::Z);
            LightUniform {
                dir_intensity: [dir.x, dir.y, dir.z, l.intensity.max(0.0)],
                color_specular: [l.color[0], l.color[1], l.color[2], l.specular.max(0.0)],
            }
        });
        let w = &self.wireframe;
        FrameUniforms {
            clip_from_world: camera.clip_from_world(target.aspect()).to_cols_array_2d(),
            view_from_world: camera.view_from_world().to_cols_array_2d(),
            lights,
            wire: [w.color[0], w.color[1], w.color[2], w.width_px.max(0.0)],
            params: [
                style.lighting.ambient.max(0.0),
                if self.options.shader_encodes_srgb() {
                    1.0
                } else {
                    0.0
                },
                BACK_FACE_BRIGHTNESS,
                normal_map_strength(style),
            ],
            bg_top: sanitize_color(style.background),
            bg_bottom: sanitize_color(style.background_bottom.unwrap_or(style.background)),
        }
    }

    fn slot_uniforms(&self, mesh: &GpuMesh, slot: MeshSlot, style: &SceneStyle) -> SlotUniforms {
        let mut bits = 0;
        if mesh.has_uv() {
            bits |= flags::HAS_UV;
        }
        if mesh.has_tangent() {
            bits |= flags::HAS_TANGENT;
        }
        let scalar = match (style.show_scalars, mesh.scalar_mapping()) {
            (true, Some(m)) => {
                bits |= flags::SCALARS;
                [m[0], m[1], m[2], 0.0]
            }
            _ => [0.0; 4],
        };
        let (rgb, alpha) = match slot {
            MeshSlot::Primary => {
                if style.wireframe {
                    bits |= flags::WIREFRAME;
                }
                if style.use_normal_map
                    && normal_map_strength(style) > 0.0
                    && matches!(self.normal_map_status(), NormalMapStatus::Active { .. })
                {
                    bits |= flags::NORMAL_MAP;
                }
                (style.base_color, 1.0)
            }
            MeshSlot::Overlay => {
                let a = if style.overlay_opacity.is_finite() {
                    style.overlay_opacity.clamp(0.0, 1.0)
                } else {
                    0.5
                };
                (self.overlay_color, a)
            }
        };
        SlotUniforms {
            color: [rgb[0], rgb[1], rgb[2], alpha],
            scalar_range: scalar,
            flags: [bits, 0, 0, 0],
        }
    }
}

/// The style's normal-map strength, `0` for negative or non-finite values (a strength of
/// `0` also leaves the map's flag off, so it renders exactly like no map).
fn normal_map_strength(style: &SceneStyle) -> f32 {
    let s = style.normal_map_strength;
    if s.is_finite() { s.max(0.0) } else { 0.0 }
}
