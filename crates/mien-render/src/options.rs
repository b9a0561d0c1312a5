//! Renderer construction options shared by [`crate::Renderer`] and [`crate::RenderTarget`].
//!
//! A renderer's pipelines are built for one colour format and its sample count, plus
//! single-sample pipelines when that count is not 1: a renderer draws into targets of its
//! own options and into 1× targets of the same format (the app's interactive preview, a
//! cheap frame while something is being dragged). Any other target is a
//! [`crate::RenderError::TargetMismatch`].

/// Colour format and MSAA sample count of the pipelines and targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RendererOptions {
    /// Format of the resolved colour texture. sRGB formats get linear values from the
    /// shader (the hardware encodes), the `Unorm` formats get sRGB-encoded values, so the
    /// stored bytes look the same either way.
    pub color_format: wgpu::TextureFormat,
    /// MSAA samples: 1 (no MSAA) or 4. A 4× renderer also draws into 1× targets.
    pub sample_count: u32,
}

impl Default for RendererOptions {
    fn default() -> Self {
        Self {
            color_format: wgpu::TextureFormat::Rgba8UnormSrgb,
            sample_count: 4,
        }
    }
}

impl RendererOptions {
    /// Whether the shader must encode linear colour to sRGB itself (non-sRGB formats).
    pub(crate) fn shader_encodes_srgb(&self) -> bool {
        !self.color_format.is_srgb()
    }
}
