//! Decoding a user's photo file into an upright 8-bit RGB image, robustly.
//!
//! Objective: whatever a person drags in, either an RGB image the face models can read or
//! a typed [`PhotoError`] that says what is wrong, without panicking and without
//! allocating more than the limits allow.
//!
//! - Formats: PNG and JPEG (the `image` crate's decoders; the format is guessed from the
//!   content, not the file name). Anything else is [`PhotoError::NotAnImage`].
//! - Limits ([`InputOptions`]): at most `max_side` pixels per side (default 16384) and
//!   `max_alloc_bytes` decoded (default 512 MiB; both the decoder's buffer, e.g. 8 bytes a
//!   pixel for RGBA16, and the RGB copy must fit). The header is checked before any pixel
//!   buffer is allocated, so a 20000 × 20000 PNG fails at once with
//!   [`PhotoError::TooLarge`]. Images under `min_side` pixels on a side (default 32) are
//!   [`PhotoError::TooSmall`].
//! - Orientation: the EXIF orientation (JPEG APP1, PNG eXIf) is applied, so the result is
//!   upright as a photo viewer shows it; an orientation 6 photo stored 4000 × 3000 comes
//!   out 3000 × 4000. The stored size is kept in [`PhotoImage::stored_size`].
//! - Colour: grey, grey + alpha, RGB, RGBA, 8 or 16 bits, and CMYK JPEG (converted to RGB
//!   by the JPEG decoder) all come out as 8-bit sRGB-coded RGB. 16-bit values are scaled
//!   to 8 bits (`v >> 8` rounding, the `image` crate's conversion). Alpha is composited
//!   onto neutral grey (128, 128, 128): a cut-out face on a transparent background then
//!   sits on a flat grey, like a studio backdrop, instead of on black.
//! - Truncated or corrupt files are [`PhotoError::Corrupt`].
//!
//! Coordinates of the result: pixel (i, j) is column i (x, to the right) and row j (y,
//! down) of the upright image; its centre is at (i + 0.5, j + 0.5) in the continuous
//! pixel coordinates the rest of the crate uses.

use std::io::{BufRead, Cursor, Seek};
use std::path::Path;

use image::error::LimitErrorKind;
use image::metadata::Orientation;
use image::{DynamicImage, ImageDecoder, ImageError, ImageReader, Limits, RgbImage};

use crate::PhotoError;

/// Limits and policies of [`load_image`] / [`decode_image`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputOptions {
    /// Largest accepted width or height, in pixels (of the stored image).
    pub max_side: u32,
    /// Largest buffer the decoder may allocate, in bytes.
    pub max_alloc_bytes: u64,
    /// Smallest accepted width or height, in pixels.
    pub min_side: u32,
}

impl Default for InputOptions {
    fn default() -> Self {
        InputOptions {
            max_side: 16384,
            max_alloc_bytes: 512 * 1024 * 1024,
            min_side: 32,
        }
    }
}

/// An upright 8-bit RGB photo and what was done to get it.
#[derive(Debug, Clone)]
pub struct PhotoImage {
    /// The upright image (EXIF orientation applied), 8-bit RGB.
    pub rgb: RgbImage,
    /// Width and height as stored in the file, before the orientation was applied.
    pub stored_size: (u32, u32),
    /// The EXIF orientation that was applied (`NoTransforms` when there was none).
    pub orientation: Orientation,
    /// The file's format, e.g. `"Png"` or `"Jpeg"`.
    pub format: String,
    /// The file's pixel layout, e.g. `"Rgba16"` or `"L8"` (CMYK JPEGs report `"Rgb8"`:
    /// the decoder converts them).
    pub color: String,
    /// Whether the file had an alpha channel (composited onto grey).
    pub had_alpha: bool,
}

impl PhotoImage {
    /// Width of the upright image, in pixels.
    pub fn width(&self) -> u32 {
        self.rgb.width()
    }

    /// Height of the upright image, in pixels.
    pub fn height(&self) -> u32 {
        self.rgb.height()
    }
}

/// Reads and decodes the photo at `path` (see the module documentation).
pub fn load_image(path: &Path, options: &InputOptions) -> Result<PhotoImage, PhotoError> {
    let bytes = std::fs::read(path).map_err(|source| PhotoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode_image(&bytes, &path.display().to_string(), options)
}

/// Decodes a photo held in memory; `what` names it in error messages (a file name).
pub fn decode_image(
    bytes: &[u8],
    what: &str,
    options: &InputOptions,
) -> Result<PhotoImage, PhotoError> {
    let limits = limits(options);
    let reader = guessed(bytes, what)?;
    let format = reader
        .format()
        .map(|f| format!("{f:?}"))
        .unwrap_or_default();
    let mut reader = reader;
    reader.limits(limits.clone());
    let mut decoder = match reader.into_decoder() {
        Ok(d) => d,
        Err(ImageError::Limits(_)) => return Err(too_large(bytes, what, options)),
        Err(e) => return Err(classify(e, what)),
    };
    let (width, height) = decoder.dimensions();
    if width > options.max_side || height > options.max_side {
        return Err(too_large_error(what, width, height, options));
    }
    // `DynamicImage::from_decoder` allocates the decoded buffer without consulting the
    // limits: check its size (and that of the RGB copy) here, before it exists.
    let rgb_bytes = u64::from(width) * u64::from(height) * 3;
    if decoder.total_bytes().max(rgb_bytes) > options.max_alloc_bytes {
        return Err(too_large_error(what, width, height, options));
    }
    if width < options.min_side || height < options.min_side {
        return Err(PhotoError::TooSmall {
            what: what.to_string(),
            width,
            height,
            min: options.min_side,
        });
    }
    if format == "Jpeg" && !jpeg_has_end(bytes) {
        // zune-jpeg fills the missing part of a truncated JPEG with grey and reports
        // success; a half-downloaded photo must not pass for a face photo.
        return Err(PhotoError::Corrupt {
            what: what.to_string(),
            message: "the JPEG data ends before its end-of-image marker (a cut-off download?)"
                .to_string(),
        });
    }
    let color = decoder.color_type();
    // A broken EXIF block is not worth refusing the photo for: keep it as stored.
    let orientation = decoder.orientation().unwrap_or(Orientation::NoTransforms);
    let mut image = match DynamicImage::from_decoder(decoder) {
        Ok(i) => i,
        Err(ImageError::Limits(_)) => return Err(too_large_error(what, width, height, options)),
        Err(e) => return Err(classify(e, what)),
    };
    image.apply_orientation(orientation);
    let had_alpha = color.has_alpha();
    let rgb = if had_alpha {
        composite_on_grey(&image)
    } else {
        image.to_rgb8()
    };
    Ok(PhotoImage {
        rgb,
        stored_size: (width, height),
        orientation,
        format,
        color: format!("{color:?}"),
        had_alpha,
    })
}

fn limits(options: &InputOptions) -> Limits {
    let mut limits = Limits::default();
    limits.max_image_width = Some(options.max_side);
    limits.max_image_height = Some(options.max_side);
    limits.max_alloc = Some(options.max_alloc_bytes);
    limits
}

fn guessed<'a>(bytes: &'a [u8], what: &str) -> Result<ImageReader<Cursor<&'a [u8]>>, PhotoError> {
    let reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| PhotoError::NotAnImage {
            what: what.to_string(),
            message: e.to_string(),
        })?;
    if reader.format().is_none() {
        return Err(PhotoError::NotAnImage {
            what: what.to_string(),
            message: if bytes.is_empty() {
                "the file is empty".to_string()
            } else {
                "its first bytes match no image format".to_string()
            },
        });
    }
    Ok(reader)
}

/// The header broke a limit while the decoder was being built: read the dimensions again
/// without limits (headers only, no pixel buffer) to say how large it is.
fn too_large(bytes: &[u8], what: &str, options: &InputOptions) -> PhotoError {
    let dims = guessed(bytes, what).ok().and_then(|mut r| {
        r.no_limits();
        dimensions(r)
    });
    match dims {
        Some((w, h)) => too_large_error(what, w, h, options),
        None => too_large_error(what, 0, 0, options),
    }
}

fn dimensions<R: BufRead + Seek>(reader: ImageReader<R>) -> Option<(u32, u32)> {
    reader.into_dimensions().ok()
}

fn too_large_error(what: &str, width: u32, height: u32, options: &InputOptions) -> PhotoError {
    PhotoError::TooLarge {
        what: what.to_string(),
        width,
        height,
        limit: options.max_side,
        max_mib: options.max_alloc_bytes / (1024 * 1024),
    }
}

/// Sorts the `image` crate's errors into ours.
fn classify(e: ImageError, what: &str) -> PhotoError {
    let what = what.to_string();
    match e {
        ImageError::Unsupported(u) => PhotoError::NotAnImage {
            what,
            message: u.to_string(),
        },
        ImageError::Limits(l) => match l.kind() {
            LimitErrorKind::DimensionError | LimitErrorKind::InsufficientMemory => {
                PhotoError::Corrupt {
                    what,
                    message: format!("over the decoding limits: {l}"),
                }
            }
            _ => PhotoError::Runtime(format!("{what}: {l}")),
        },
        ImageError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            PhotoError::Corrupt {
                what,
                message: "the file ends before the image does".to_string(),
            }
        }
        other => PhotoError::Corrupt {
            what,
            message: other.to_string(),
        },
    }
}

/// Whether a JPEG stream reaches its end-of-image marker (`FF D9`) after the first
/// start-of-scan. The marker segments before the scan are skipped by their lengths (an
/// EXIF thumbnail in APP1 has its own EOI); inside entropy-coded data every `FF` byte is
/// stuffed (`FF 00`), so `FF D9` there is the real end.
fn jpeg_has_end(bytes: &[u8]) -> bool {
    let mut i = 2; // after SOI
    loop {
        // Fill bytes (FF FF ...) may precede a marker.
        while bytes.get(i) == Some(&0xFF) && bytes.get(i + 1) == Some(&0xFF) {
            i += 1;
        }
        let (Some(&0xFF), Some(&marker)) = (bytes.get(i), bytes.get(i + 1)) else {
            return false;
        };
        if marker == 0xD9 {
            return false; // EOI before any scan
        }
        let Some(len) = bytes
            .get(i + 2..i + 4)
            .map(|b| usize::from(u16::from_be_bytes([b[0], b[1]])))
        else {
            return false;
        };
        if marker == 0xDA {
            let scan = bytes.get(i + 2 + len..).unwrap_or(&[]);
            return scan.windows(2).any(|w| w == [0xFF, 0xD9]);
        }
        i += 2 + len;
    }
}

/// Composites an image with alpha onto neutral grey (128): `out = a·c + (1 − a)·128`,
/// in 8-bit coded values (no linearisation: a background, not a colour-exact blend).
fn composite_on_grey(image: &DynamicImage) -> RgbImage {
    let rgba = image.to_rgba8();
    let (w, h) = rgba.dimensions();
    let mut out = RgbImage::new(w, h);
    for (dst, src) in out.pixels_mut().zip(rgba.pixels()) {
        let a = u32::from(src[3]);
        for c in 0..3 {
            let v = (u32::from(src[c]) * a + 128 * (255 - a) + 127) / 255;
            dst[c] = v.min(255) as u8;
        }
    }
    out
}
