//! Copying a [`RenderTarget`]'s resolved colour texture back to an [`image::RgbaImage`].
//!
//! Rows of a texture-to-buffer copy are padded to `COPY_BYTES_PER_ROW_ALIGNMENT` (256
//! bytes); the padding is stripped here. The image holds the stored bytes: for sRGB
//! formats that is sRGB-encoded colour, exactly what a screen shows; BGRA formats are
//! swizzled to RGBA. This blocks until the GPU has finished (`device.poll(wait)`).

use image::RgbaImage;

use crate::{RenderError, RenderTarget};

/// Bytes per row of a copy, padded to wgpu's alignment.
pub(crate) fn padded_bytes_per_row(width: u32) -> u32 {
    (4 * width).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
}

/// Removes row padding (and swizzles BGRA → RGBA if asked) into a tight RGBA buffer.
pub(crate) fn unpad_rows(padded: &[u8], width: u32, height: u32, bgra: bool) -> Vec<u8> {
    let row = 4 * width as usize;
    let stride = padded_bytes_per_row(width) as usize;
    let mut out = Vec::with_capacity(row * height as usize);
    for y in 0..height as usize {
        let start = y * stride;
        out.extend_from_slice(&padded[start..start + row]);
    }
    if bgra {
        for px in out.chunks_exact_mut(4) {
            px.swap(0, 2);
        }
    }
    out
}

/// Reads the resolved colour of `target` into an RGBA8 image. Supports the 8-bit RGBA
/// and BGRA formats (linear or sRGB); other formats give [`RenderError::Readback`].
pub fn read_target_to_image(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    target: &RenderTarget,
) -> Result<RgbaImage, RenderError> {
    use wgpu::TextureFormat as F;
    let format = target.options().color_format;
    let bgra = match format {
        F::Rgba8Unorm | F::Rgba8UnormSrgb => false,
        F::Bgra8Unorm | F::Bgra8UnormSrgb => true,
        other => {
            return Err(RenderError::Readback(format!(
                "unsupported colour format {other:?}"
            )));
        }
    };
    let (width, height) = target.size();
    let stride = padded_bytes_per_row(width);
    let size = u64::from(stride) * u64::from(height);
    let buffer = target.readback_buffer(device, size);

    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("mien readback"),
    });
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: target.color_texture(),
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(stride),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
    let submission = queue.submit(Some(encoder.finish()));

    let (tx, rx) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |result| {
        // The receiver only disappears if this function already returned.
        let _ = tx.send(result);
    });
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(submission),
            timeout: None,
        })
        .map_err(|e| RenderError::Readback(format!("waiting for the GPU: {e}")))?;
    rx.recv()
        .map_err(|_| RenderError::Readback("the map callback never ran".into()))?
        .map_err(|e| RenderError::Readback(format!("mapping the buffer: {e}")))?;

    let pixels = {
        let view = buffer
            .get_mapped_range(..)
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        unpad_rows(&view, width, height, bgra)
    };
    buffer.unmap();
    RgbaImage::from_raw(width, height, pixels)
        .ok_or_else(|| RenderError::Readback("pixel buffer has the wrong size".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padding_and_swizzle() {
        assert_eq!(padded_bytes_per_row(1), 256);
        assert_eq!(padded_bytes_per_row(64), 256);
        assert_eq!(padded_bytes_per_row(65), 512);
        let (w, h) = (3u32, 2u32);
        let stride = padded_bytes_per_row(w) as usize;
        let mut padded = vec![0xEEu8; stride * h as usize];
        for y in 0..h as usize {
            for x in 0..w as usize {
                padded[y * stride + 4 * x..][..4].copy_from_slice(&[x as u8, y as u8, 9, 255]);
            }
        }
        let tight = unpad_rows(&padded, w, h, false);
        assert_eq!(tight.len(), 24);
        assert_eq!(&tight[4 * 4..4 * 5], &[1, 1, 9, 255]);
        let swz = unpad_rows(&padded, w, h, true);
        assert_eq!(&swz[4 * 4..4 * 5], &[9, 1, 1, 255]);
    }
}
