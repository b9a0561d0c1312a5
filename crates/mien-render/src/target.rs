//! Offscreen render target: MSAA colour, depth and the single-sample resolve texture.
//!
//! Sizes are in physical pixels (clamped to `1..=max_texture_dimension_2d`). The resolve
//! texture has the renderer's colour format and usage
//! `RENDER_ATTACHMENT | TEXTURE_BINDING | COPY_SRC`, so the app can sample it (e.g.
//! register it with egui) and tests can read it back. With `sample_count == 1` there is
//! no MSAA texture and the pass draws straight into the resolve texture. Depth is
//! `Depth32Float`, cleared to 1 (far) every frame.

use std::sync::OnceLock;

use crate::RendererOptions;
use crate::pipeline_mesh::DEPTH_FORMAT;

/// Where [`crate::Renderer::render`] draws.
pub struct RenderTarget {
    width: u32,
    height: u32,
    options: RendererOptions,
    msaa_view: Option<wgpu::TextureView>,
    depth_view: wgpu::TextureView,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    /// Staging buffer for readback, created on first use and reused afterwards.
    readback: OnceLock<wgpu::Buffer>,
}

impl std::fmt::Debug for RenderTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RenderTarget")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}

impl RenderTarget {
    pub fn new(device: &wgpu::Device, width: u32, height: u32, options: &RendererOptions) -> Self {
        let max = device.limits().max_texture_dimension_2d;
        let (width, height) = (width.clamp(1, max), height.clamp(1, max));
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = texture(
            "mien target colour",
            options.color_format,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
        );
        let msaa_view = (options.sample_count > 1).then(|| {
            texture(
                "mien target msaa colour",
                options.color_format,
                options.sample_count,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
            .create_view(&wgpu::TextureViewDescriptor::default())
        });
        let depth_view = texture(
            "mien target depth",
            DEPTH_FORMAT,
            options.sample_count,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&wgpu::TextureViewDescriptor::default());
        let color_view = color.create_view(&wgpu::TextureViewDescriptor::default());
        Self {
            width,
            height,
            options: *options,
            msaa_view,
            depth_view,
            color,
            color_view,
            readback: OnceLock::new(),
        }
    }

    /// (width, height) in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The resolved single-sample colour texture.
    pub fn color_texture(&self) -> &wgpu::Texture {
        &self.color
    }

    /// A view of [`Self::color_texture`].
    pub fn color_view(&self) -> &wgpu::TextureView {
        &self.color_view
    }

    /// The options the target was created with.
    pub fn options(&self) -> &RendererOptions {
        &self.options
    }

    /// Width / height.
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height as f32
    }

    /// (attachment view, resolve view) for the colour attachment.
    pub(crate) fn color_attachment(&self) -> (&wgpu::TextureView, Option<&wgpu::TextureView>) {
        match &self.msaa_view {
            Some(msaa) => (msaa, Some(&self.color_view)),
            None => (&self.color_view, None),
        }
    }

    pub(crate) fn depth_view(&self) -> &wgpu::TextureView {
        &self.depth_view
    }

    /// The reusable readback buffer of `size` bytes.
    pub(crate) fn readback_buffer(&self, device: &wgpu::Device, size: u64) -> &wgpu::Buffer {
        self.readback.get_or_init(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("mien target readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })
    }
}
