//! Tangent-space normal-map texture: upload with a CPU-built mip chain, plus the 1×1
//! placeholder bound when no map is set.
//!
//! Conventions: the image is linear data (`Rgba8Unorm`, not sRGB), RGB = `n · 0.5 + 0.5`
//! in the MikkTSpace tangent frame, green = +v ("OpenGL" / glTF convention). Image row 0
//! is the top of the texture, i.e. v = 1 in the mesh's bottom-left UV convention; the
//! shader samples at `(u, 1 - v)`. Wrapping is `Repeat`, filtering trilinear.

use image::RgbaImage;

use crate::RenderError;

/// The texture bind group (group 2) for a normal map.
pub(crate) struct NormalMapTexture {
    pub bind_group: wgpu::BindGroup,
    /// Whether this is a real map (false for the flat default).
    pub is_map: bool,
}

impl NormalMapTexture {
    /// A 1×1 texture bound while no map is set. The shader never uses its texels (the
    /// normal-map flag is off), and wgpu zero-initialises it, so it needs no upload.
    pub(crate) fn placeholder(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
    ) -> Self {
        let texture = create_texture(device, 1, 1, 1);
        Self {
            bind_group: bind_group(device, layout, sampler, &texture),
            is_map: false,
        }
    }

    /// Uploads `image` with a full mip chain.
    pub(crate) fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
        image: &RgbaImage,
    ) -> Result<Self, RenderError> {
        let (w, h) = image.dimensions();
        let max = device.limits().max_texture_dimension_2d;
        if w == 0 || h == 0 {
            return Err(RenderError::InvalidNormalMap("the image is empty".into()));
        }
        if w > max || h > max {
            return Err(RenderError::InvalidNormalMap(format!(
                "{w}×{h} exceeds the device's texture limit of {max}"
            )));
        }
        Ok(Self::upload(device, queue, layout, sampler, image))
    }

    fn upload(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
        image: &RgbaImage,
    ) -> Self {
        let (w, h) = image.dimensions();
        let mip_level_count = 32 - w.max(h).leading_zeros();
        let texture = create_texture(device, w, h, mip_level_count);
        let mut level_image = image.clone();
        for level in 0..mip_level_count {
            let (lw, lh) = level_image.dimensions();
            queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &texture,
                    mip_level: level,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                level_image.as_raw(),
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(4 * lw),
                    rows_per_image: Some(lh),
                },
                wgpu::Extent3d {
                    width: lw,
                    height: lh,
                    depth_or_array_layers: 1,
                },
            );
            if level + 1 < mip_level_count {
                level_image = downsample_normals(&level_image);
            }
        }
        Self {
            bind_group: bind_group(device, layout, sampler, &texture),
            is_map: true,
        }
    }
}

fn create_texture(
    device: &wgpu::Device,
    width: u32,
    height: u32,
    mip_level_count: u32,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some("mien normal map"),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    })
}

fn bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    sampler: &wgpu::Sampler,
    texture: &wgpu::Texture,
) -> wgpu::BindGroup {
    let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("mien normal map"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&view),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
        ],
    })
}

/// The sampler shared by every normal map.
pub(crate) fn create_sampler(device: &wgpu::Device) -> wgpu::Sampler {
    device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("mien normal map"),
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        address_mode_w: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Linear,
        ..Default::default()
    })
}

/// Halves the image (2×2 box filter, odd edges clamped), averaging decoded normals and
/// renormalising them so mips stay unit length.
fn downsample_normals(src: &RgbaImage) -> RgbaImage {
    let (w, h) = src.dimensions();
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    RgbaImage::from_fn(nw, nh, |x, y| {
        let mut n = [0.0f32; 3];
        let mut a = 0.0f32;
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let p = src
                .get_pixel((2 * x + dx).min(w - 1), (2 * y + dy).min(h - 1))
                .0;
            for c in 0..3 {
                n[c] += p[c] as f32 / 127.5 - 1.0;
            }
            a += p[3] as f32;
        }
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let n = if len > 1e-6 {
            n.map(|c| c / len)
        } else {
            [0.0, 0.0, 1.0]
        };
        let enc = |c: f32| ((c * 0.5 + 0.5) * 255.0).round().clamp(0.0, 255.0) as u8;
        image::Rgba([enc(n[0]), enc(n[1]), enc(n[2]), (a / 4.0).round() as u8])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsample_keeps_flat_maps_flat_and_renormalises() {
        let flat = RgbaImage::from_pixel(4, 3, image::Rgba([128, 128, 255, 255]));
        let half = downsample_normals(&flat);
        assert_eq!(half.dimensions(), (2, 1));
        assert!(half.pixels().all(|p| p.0 == [128, 128, 255, 255]));
        // Opposite tilts average to +z.
        let mut img = RgbaImage::from_pixel(2, 1, image::Rgba([218, 128, 218, 255]));
        img.put_pixel(1, 0, image::Rgba([38, 128, 218, 255]));
        let p = downsample_normals(&img).get_pixel(0, 0).0;
        assert!(p[0].abs_diff(128) <= 1 && p[2] >= 254, "{p:?}");
    }
}
