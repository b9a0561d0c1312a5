//! Normal maps and face masks as PNG files (`docs/face-normals.md`, "Normal-map encoding").
//!
//! - Normal map: RGB, 16 bits per channel, the photo's size; channel c =
//!   `round((n_c + 1) / 2 · 65535)` of the unit normal n in the camera frame (x right,
//!   y up, z toward the viewer), rows from the top. Pixels outside the face are
//!   (0, 0, 0), which is no unit vector.
//! - Mask (`<stem>_mask.png`): 8-bit grey, 255 inside the face, 0 outside.
//!
//! Both are written atomically: the PNG goes to a hidden temporary file in the
//! destination's folder (same file system), is synced, then renamed over the
//! destination, so a reader never sees half a file and a failure leaves the old file.
//! [`read_normal_png`] decodes a normal map back (for tests and tools): 16-bit steps
//! give a direction error under 0.003°.

use std::io::Write;
use std::path::Path;

use mien_mesh::io::{AtomicWriteError, write_atomically};

use image::{ImageBuffer, Luma, Rgb};

use crate::PhotoError;

/// The 16-bit code of one normal component in [−1, 1].
pub fn encode_component(n: f32) -> u16 {
    (((n.clamp(-1.0, 1.0) + 1.0) * 0.5 * 65535.0).round()) as u16
}

/// The component a 16-bit code stands for.
pub fn decode_component(c: u16) -> f32 {
    f32::from(c) / 65535.0 * 2.0 - 1.0
}

/// Writes `width × height` normals (row-major; those with `mask` false as (0, 0, 0)) as
/// a 16-bit RGB PNG at `path`, atomically.
pub fn write_normal_png(
    path: &Path,
    width: u32,
    height: u32,
    normals: &[[f32; 3]],
    mask: &[bool],
) -> Result<(), PhotoError> {
    let n = width as usize * height as usize;
    if normals.len() != n || mask.len() != n {
        return Err(PhotoError::Write {
            path: path.to_path_buf(),
            message: format!(
                "{} normals and {} mask values for a {width} × {height} image",
                normals.len(),
                mask.len()
            ),
        });
    }
    let mut data: Vec<u16> = Vec::with_capacity(3 * n);
    for (v, &m) in normals.iter().zip(mask) {
        if m {
            data.extend(v.iter().map(|&c| encode_component(c)));
        } else {
            data.extend([0, 0, 0]);
        }
    }
    let image: ImageBuffer<Rgb<u16>, Vec<u16>> = ImageBuffer::from_raw(width, height, data)
        .ok_or_else(|| PhotoError::Write {
            path: path.to_path_buf(),
            message: "the pixel buffer does not match the size".to_string(),
        })?;
    write_png_atomically(path, |w| {
        image.write_with_encoder(image::codecs::png::PngEncoder::new(w))
    })
}

/// Writes the face mask (255 inside, 0 outside) as an 8-bit grey PNG, atomically.
pub fn write_mask_png(
    path: &Path,
    width: u32,
    height: u32,
    mask: &[bool],
) -> Result<(), PhotoError> {
    let data: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    let image: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::from_raw(width, height, data)
        .ok_or_else(|| PhotoError::Write {
            path: path.to_path_buf(),
            message: format!("{} mask values for a {width} × {height} image", mask.len()),
        })?;
    write_png_atomically(path, |w| {
        image.write_with_encoder(image::codecs::png::PngEncoder::new(w))
    })
}

/// The PNG through mien-mesh's one atomic writer (temporary file, fsync, rename): a
/// failed write leaves `path` as it was.
pub(crate) fn write_png_atomically(
    path: &Path,
    encode: impl FnOnce(&mut dyn Write) -> image::ImageResult<()>,
) -> Result<(), PhotoError> {
    write_atomically(path, encode).map_err(|e| PhotoError::Write {
        path: path.to_path_buf(),
        message: match e {
            AtomicWriteError::Io(e) => e.to_string(),
            AtomicWriteError::Content(e) => e.to_string(),
        },
    })
}

/// A normal map read back: unit normals (decoded, renormalised) and the mask of the
/// pixels that are not (0, 0, 0).
#[derive(Debug, Clone, PartialEq)]
pub struct NormalMapFile {
    pub width: u32,
    pub height: u32,
    pub normals: Vec<[f32; 3]>,
    pub mask: Vec<bool>,
    /// The raw 16-bit codes, row-major RGB.
    pub raw: Vec<u16>,
}

/// Reads a 16-bit RGB normal map written by [`write_normal_png`].
pub fn read_normal_png(path: &Path) -> Result<NormalMapFile, PhotoError> {
    let what = path.display().to_string();
    let image = image::ImageReader::open(path)
        .map_err(|source| PhotoError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .with_guessed_format()
        .map_err(|source| PhotoError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .decode()
        .map_err(|e| PhotoError::Corrupt {
            what: what.clone(),
            message: e.to_string(),
        })?;
    let color = image.color();
    let image::DynamicImage::ImageRgb16(rgb) = image else {
        return Err(PhotoError::NotAnImage {
            what,
            message: format!("{color:?} is not a 16-bit RGB normal map"),
        });
    };
    let (width, height) = rgb.dimensions();
    let raw = rgb.into_raw();
    let mut normals = Vec::with_capacity(raw.len() / 3);
    let mut mask = Vec::with_capacity(raw.len() / 3);
    for c in raw.chunks_exact(3) {
        if c == [0, 0, 0] {
            normals.push([0.0; 3]);
            mask.push(false);
        } else {
            let v = glam::Vec3::new(
                decode_component(c[0]),
                decode_component(c[1]),
                decode_component(c[2]),
            );
            normals.push(v.normalize_or_zero().to_array());
            mask.push(true);
        }
    }
    Ok(NormalMapFile {
        width,
        height,
        normals,
        mask,
        raw,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn normal_map_round_trips_within_a_hundredth_of_a_degree() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (37u32, 23u32);
        let mut normals = Vec::new();
        let mut mask = Vec::new();
        for j in 0..h {
            for i in 0..w {
                let v = Vec3::new(
                    (i as f32 * 0.37).sin(),
                    (j as f32 * 0.71).cos() - 0.3,
                    0.2 + (i + j) as f32 * 0.05,
                )
                .normalize();
                normals.push(v.to_array());
                mask.push((i + 2 * j) % 5 != 0);
            }
        }
        let path = dir.path().join("n.png");
        write_normal_png(&path, w, h, &normals, &mask).unwrap();
        let back = read_normal_png(&path).unwrap();
        assert_eq!((back.width, back.height), (w, h));
        assert_eq!(back.mask, mask);
        let mut worst = 0.0f32;
        for ((a, b), &m) in normals.iter().zip(&back.normals).zip(&mask) {
            if m {
                // atan2(|a × b|, a · b): acos of an f32 dot product near 1 is itself off
                // by ~0.02°.
                let (a, b) = (Vec3::from_array(*a), Vec3::from_array(*b));
                let angle = a.cross(b).length().atan2(a.dot(b));
                worst = worst.max(angle.to_degrees());
            } else {
                assert_eq!(*b, [0.0; 3]);
            }
        }
        assert!(worst < 0.01, "{worst}°");
        // Exactly zero outside.
        for (c, &m) in back.raw.chunks_exact(3).zip(&mask) {
            if !m {
                assert_eq!(c, [0, 0, 0]);
            }
        }
        // No temporary file left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn codes_follow_the_documented_formula() {
        assert_eq!(encode_component(-1.0), 0);
        assert_eq!(encode_component(1.0), 65535);
        assert_eq!(encode_component(0.0), 32768); // round(32767.5)
        assert!((decode_component(65535) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn mask_png_is_8_bit_grey() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.png");
        write_mask_png(&path, 3, 2, &[true, false, true, false, false, true]).unwrap();
        let img = image::open(&path).unwrap();
        let image::DynamicImage::ImageLuma8(g) = img else {
            panic!("not L8");
        };
        assert_eq!(g.into_raw(), vec![255, 0, 255, 0, 0, 255]);
        let err = write_mask_png(&path, 4, 4, &[true]).unwrap_err();
        assert!(matches!(err, PhotoError::Write { .. }));
    }
}
