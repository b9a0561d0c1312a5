//! A tangent-space normal map in the face template's UV, as baked from a photo
//! ([`crate::bake_tangent_space`]) and drawn by the renderer and written into the GLB.
//!
//! Convention (`docs/face-normals.md`, "UV normal map"): MikkTSpace tangent frame of the
//! mesh, x along +u, y along +v (green up, the glTF / "OpenGL" convention), z along the
//! surface normal; RGB = `(n + 1) / 2`, 16 bits per channel; row 0 is the top of the image,
//! i.e. v = 1 in the mesh's bottom-left UV convention (as `mien-render`'s shader samples
//! it). Texels without photo detail hold the flat normal (0, 0, 1).

use std::path::Path;

use image::{ImageBuffer, Rgb, RgbaImage};

use crate::PhotoError;
use crate::normal_map_png::{decode_component, encode_component, write_png_atomically};

/// Largest side accepted when reading a map back.
pub const MAX_UV_MAP_SIDE: u32 = 8192;

/// A baked tangent-space normal map (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct UvNormalMap {
    pub width: u32,
    pub height: u32,
    /// `width × height × 3` codes, row-major from the top row.
    pub rgb16: Vec<u16>,
    /// `width × height`: the texel carries detail from the photo.
    pub covered: Vec<bool>,
}

impl UvNormalMap {
    /// A map of flat normals (no detail anywhere).
    pub fn flat(width: u32, height: u32) -> UvNormalMap {
        let n = width as usize * height as usize;
        let flat = [
            encode_component(0.0),
            encode_component(0.0),
            encode_component(1.0),
        ];
        UvNormalMap {
            width,
            height,
            rgb16: flat.iter().copied().cycle().take(3 * n).collect(),
            covered: vec![false; n],
        }
    }

    /// Sets texel `(x, y)` (row `y` from the top) to the unit tangent-space normal `n`.
    pub fn set(&mut self, x: u32, y: u32, n: glam::Vec3, covered: bool) {
        let i = y as usize * self.width as usize + x as usize;
        if let Some(texel) = self.rgb16.get_mut(3 * i..3 * i + 3) {
            texel[0] = encode_component(n.x);
            texel[1] = encode_component(n.y);
            texel[2] = encode_component(n.z);
            self.covered[i] = covered;
        }
    }

    /// The unit tangent-space normal of texel `(x, y)`.
    pub fn normal(&self, x: u32, y: u32) -> Option<glam::Vec3> {
        let i = y as usize * self.width as usize + x as usize;
        self.rgb16.get(3 * i..3 * i + 3).map(|c| {
            glam::Vec3::new(
                decode_component(c[0]),
                decode_component(c[1]),
                decode_component(c[2]),
            )
            .normalize_or_zero()
        })
    }

    /// Fraction of texels that carry photo detail.
    pub fn coverage(&self) -> f32 {
        let n = self.covered.len().max(1);
        self.covered.iter().filter(|&&c| c).count() as f32 / n as f32
    }

    /// 8-bit RGBA (alpha 255), as the renderer uploads it.
    pub fn to_rgba8(&self) -> RgbaImage {
        let mut data = Vec::with_capacity(self.covered.len() * 4);
        for c in self.rgb16.chunks_exact(3) {
            data.extend(c.iter().map(|&v| to_u8(v)));
            data.push(255);
        }
        RgbaImage::from_raw(self.width, self.height, data)
            .unwrap_or_else(|| RgbaImage::new(self.width, self.height))
    }

    /// The 16-bit RGB PNG file's bytes.
    pub fn to_png16(&self) -> Result<Vec<u8>, PhotoError> {
        let image: ImageBuffer<Rgb<u16>, Vec<u16>> =
            ImageBuffer::from_raw(self.width, self.height, self.rgb16.clone())
                .ok_or_else(|| size_error(self))?;
        encode(|w| image.write_with_encoder(image::codecs::png::PngEncoder::new(w)))
    }

    /// An 8-bit RGB PNG file's bytes (for glTF, whose viewers all read 8-bit PNG).
    pub fn to_png8(&self) -> Result<Vec<u8>, PhotoError> {
        let data: Vec<u8> = self.rgb16.iter().map(|&v| to_u8(v)).collect();
        let image: ImageBuffer<Rgb<u8>, Vec<u8>> =
            ImageBuffer::from_raw(self.width, self.height, data).ok_or_else(|| size_error(self))?;
        encode(|w| image.write_with_encoder(image::codecs::png::PngEncoder::new(w)))
    }

    /// Reads a map from PNG bytes (8- or 16-bit, RGB or RGBA; alpha ignored). Every texel
    /// that is not the flat normal counts as covered. `what` names the source in errors.
    pub fn from_png(bytes: &[u8], what: &str) -> Result<UvNormalMap, PhotoError> {
        let corrupt = |message: String| PhotoError::Corrupt {
            what: what.to_string(),
            message,
        };
        let mut reader =
            image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
        let mut limits = image::Limits::default();
        limits.max_image_width = Some(MAX_UV_MAP_SIDE);
        limits.max_image_height = Some(MAX_UV_MAP_SIDE);
        reader.limits(limits);
        let image = reader.decode().map_err(|e| corrupt(e.to_string()))?;
        let rgb16: Vec<u16> = match image {
            image::DynamicImage::ImageRgb16(_) | image::DynamicImage::ImageRgba16(_) => {
                image.to_rgb16().into_raw()
            }
            image::DynamicImage::ImageRgb8(_) | image::DynamicImage::ImageRgba8(_) => image
                .to_rgb8()
                .into_raw()
                .into_iter()
                .map(|v| u16::from(v) * 257)
                .collect(),
            other => {
                return Err(PhotoError::NotAnImage {
                    what: what.to_string(),
                    message: format!("{:?} is not an RGB normal map", other.color()),
                });
            }
        };
        let (width, height) = (image.width(), image.height());
        let flat = UvNormalMap::flat(1, 1);
        let covered = rgb16
            .chunks_exact(3)
            .map(|c| c.iter().zip(&flat.rgb16).any(|(a, b)| a.abs_diff(*b) > 257))
            .collect();
        Ok(UvNormalMap {
            width,
            height,
            rgb16,
            covered,
        })
    }

    /// Writes the 16-bit PNG at `path`, atomically.
    pub fn write_png(&self, path: &Path) -> Result<(), PhotoError> {
        let image: ImageBuffer<Rgb<u16>, Vec<u16>> =
            ImageBuffer::from_raw(self.width, self.height, self.rgb16.clone())
                .ok_or_else(|| size_error(self))?;
        write_png_atomically(path, |w| {
            image.write_with_encoder(image::codecs::png::PngEncoder::new(w))
        })
    }

    /// Reads a map written by [`UvNormalMap::write_png`].
    pub fn read_png(path: &Path) -> Result<UvNormalMap, PhotoError> {
        let bytes = std::fs::read(path).map_err(|source| PhotoError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        UvNormalMap::from_png(&bytes, &path.display().to_string())
    }
}

fn to_u8(v: u16) -> u8 {
    ((u32::from(v) * 255 + 32767) / 65535) as u8
}

fn size_error(map: &UvNormalMap) -> PhotoError {
    PhotoError::Bake(format!(
        "{} codes for a {} × {} map",
        map.rgb16.len(),
        map.width,
        map.height
    ))
}

fn encode(
    write: impl FnOnce(&mut std::io::Cursor<Vec<u8>>) -> image::ImageResult<()>,
) -> Result<Vec<u8>, PhotoError> {
    let mut out = std::io::Cursor::new(Vec::new());
    write(&mut out).map_err(|e| PhotoError::Bake(format!("PNG encoding: {e}")))?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png16_and_png8_round_trip() {
        let mut map = UvNormalMap::flat(5, 3);
        let n = glam::Vec3::new(0.3, -0.2, 0.9).normalize();
        map.set(2, 1, n, true);
        let back = UvNormalMap::from_png(&map.to_png16().unwrap(), "test").unwrap();
        assert_eq!(back, map);
        let back8 = UvNormalMap::from_png(&map.to_png8().unwrap(), "test").unwrap();
        assert_eq!(back8.covered, map.covered);
        assert!(back8.normal(2, 1).unwrap().angle_between(n) < 0.01);
        assert!((map.coverage() - 1.0 / 15.0).abs() < 1e-6);
        let rgba = map.to_rgba8();
        assert_eq!(rgba.get_pixel(0, 0).0, [128, 128, 255, 255]);
    }

    #[test]
    fn corrupt_bytes_are_an_error() {
        assert!(UvNormalMap::from_png(b"\x89PNG\r\n\x1a\nnope", "x").is_err());
        assert!(UvNormalMap::from_png(b"", "x").is_err());
    }
}
