//! Resampling an RGB photo into a model's input tensor: an image pyramid plus bilinear
//! sampling at the level that matches the sampling step.
//!
//! Objective: fill a `[n, n, 3]` float tensor (row-major, HWC, RGB) from any affine
//! footprint of the photo (a letterboxed whole image for the detector, a rotated square
//! for the landmark model) without the aliasing plain bilinear sampling gives when a
//! 4000-pixel photo becomes 128 pixels.
//!
//! Method: level 0 is the photo; level k+1 halves level k with a 2 × 2 box filter
//! (odd edges replicate), down to 16 pixels. A tensor whose pixels step `s` photo pixels
//! apart is sampled bilinearly at level `floor(log2(s))`, where the step is between one
//! and two of that level's pixels.
//!
//! Coordinates: continuous photo pixel coordinates, x right, y down, origin at the
//! top-left corner of the top-left pixel; pixel (i, j) has its centre at (i + 0.5,
//! j + 0.5). A point of level k is at `p / 2^k` there. Outside the photo, samples either
//! replicate the border (landmark crops, like MediaPipe's `BORDER_REPLICATE`) or take a
//! constant value (the detector's letterbox bars, `BORDER_ZERO`).

use glam::Vec2;
use image::RgbImage;

/// The photo and its halvings. Level 0 is borrowed; the others are owned.
#[derive(Debug)]
pub struct Pyramid<'a> {
    base: &'a RgbImage,
    levels: Vec<RgbImage>,
}

/// What a sample outside the photo takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Border {
    /// The nearest border pixel.
    Replicate,
    /// This value, already in the tensor's range.
    Constant(f32),
}

/// An affine map from tensor pixel centres to photo coordinates:
/// `photo = origin + u · axis_u + v · axis_v` for tensor pixel centre `(u + 0.5, v + 0.5)`
/// written as `(u, v)` continuous, i.e. `origin` is where tensor coordinate (0, 0) (the
/// tensor's top-left corner) lands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    pub origin: Vec2,
    pub axis_u: Vec2,
    pub axis_v: Vec2,
}

impl Footprint {
    /// Photo coordinates of tensor coordinates `(u, v)` (continuous, tensor pixels).
    pub fn to_photo(&self, u: f32, v: f32) -> Vec2 {
        self.origin + self.axis_u * u + self.axis_v * v
    }
}

impl<'a> Pyramid<'a> {
    /// Builds the halvings of `base` down to 16 pixels on the shorter side.
    pub fn new(base: &'a RgbImage) -> Self {
        let mut levels: Vec<RgbImage> = Vec::new();
        loop {
            let prev = levels.last().unwrap_or(base);
            if prev.width().min(prev.height()) < 32 {
                break;
            }
            let next = halve(prev);
            levels.push(next);
        }
        Pyramid { base, levels }
    }

    /// Level `k` (0 = the photo); past the last level, the last.
    fn level(&self, k: usize) -> &RgbImage {
        if k == 0 {
            return self.base;
        }
        self.levels
            .get(k - 1)
            .or(self.levels.last())
            .unwrap_or(self.base)
    }

    /// Number of levels including the photo.
    pub fn len(&self) -> usize {
        self.levels.len() + 1
    }

    /// Always false: there is at least the photo.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Fills `out` (`n × n × 3`, row-major HWC) with the photo under `footprint`, each
    /// channel mapped from `[0, 255]` to `[lo, hi]`.
    pub fn sample_into(
        &self,
        out: &mut [f32],
        n: usize,
        footprint: &Footprint,
        border: Border,
        range: (f32, f32),
    ) {
        let step = footprint.axis_u.length().max(footprint.axis_v.length());
        let k = if step > 1.0 {
            (step.log2().floor() as usize).min(self.len() - 1)
        } else {
            0
        };
        let level = self.level(k);
        let scale = (level.width() as f32) / (self.base.width() as f32);
        let (lo, hi) = range;
        let gain = (hi - lo) / 255.0;
        for v in 0..n {
            for u in 0..n {
                let p = footprint.to_photo(u as f32 + 0.5, v as f32 + 0.5) * scale;
                let i = (v * n + u) * 3;
                match bilinear(level, p, border) {
                    Some(rgb) => {
                        for c in 0..3 {
                            out[i + c] = lo + rgb[c] * gain;
                        }
                    }
                    // Outside with a constant border, or an empty photo.
                    None => {
                        let value = match border {
                            Border::Constant(value) => value,
                            Border::Replicate => lo,
                        };
                        out[i..i + 3].fill(value);
                    }
                }
            }
        }
    }
}

/// Bilinear sample at continuous coordinates `p` (pixel centres at +0.5); `None` when `p`
/// is outside the image and the border is constant.
fn bilinear(img: &RgbImage, p: Vec2, border: Border) -> Option<[f32; 3]> {
    if img.width() == 0 || img.height() == 0 {
        return None;
    }
    let (w, h) = (img.width() as f32, img.height() as f32);
    if matches!(border, Border::Constant(_)) && (p.x < 0.0 || p.y < 0.0 || p.x > w || p.y > h) {
        return None;
    }
    let x = (p.x - 0.5).clamp(0.0, w - 1.0);
    let y = (p.y - 0.5).clamp(0.0, h - 1.0);
    let x0 = x.floor();
    let y0 = y.floor();
    let fx = x - x0;
    let fy = y - y0;
    let x0 = x0 as u32;
    let y0 = y0 as u32;
    let x1 = (x0 + 1).min(img.width() - 1);
    let y1 = (y0 + 1).min(img.height() - 1);
    let a = img.get_pixel(x0, y0);
    let b = img.get_pixel(x1, y0);
    let c = img.get_pixel(x0, y1);
    let d = img.get_pixel(x1, y1);
    let mut out = [0.0f32; 3];
    for (ch, o) in out.iter_mut().enumerate() {
        let top = f32::from(a[ch]) * (1.0 - fx) + f32::from(b[ch]) * fx;
        let bottom = f32::from(c[ch]) * (1.0 - fx) + f32::from(d[ch]) * fx;
        *o = top * (1.0 - fy) + bottom * fy;
    }
    Some(out)
}

/// Halves an image with a 2 × 2 box filter (rounded), odd last rows/columns replicated.
/// Works on the raw rows: this runs over every pixel of a large photo.
fn halve(img: &RgbImage) -> RgbImage {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
    let src = img.as_raw();
    let mut out = vec![0u8; nw * nh * 3];
    for (y, dst_row) in out.chunks_exact_mut(nw * 3).enumerate() {
        let ya = 2 * y;
        let yb = (2 * y + 1).min(h - 1);
        let row_a = &src[ya * w * 3..(ya + 1) * w * 3];
        let row_b = &src[yb * w * 3..(yb + 1) * w * 3];
        for (x, dst) in dst_row.chunks_exact_mut(3).enumerate() {
            let xa = 6 * x;
            let xb = if 2 * x + 1 < w { xa + 3 } else { xa };
            for c in 0..3 {
                let sum = u16::from(row_a[xa + c])
                    + u16::from(row_a[xb + c])
                    + u16::from(row_b[xa + c])
                    + u16::from(row_b[xb + c]);
                dst[c] = ((sum + 2) / 4) as u8;
            }
        }
    }
    // The buffer has exactly nw × nh × 3 bytes, so this cannot fail; fall back to an
    // empty image rather than panic.
    RgbImage::from_raw(nw as u32, nh as u32, out).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halving_averages_blocks_and_replicates_odd_edges() {
        let img = RgbImage::from_fn(5, 3, |x, y| image::Rgb([(x * 10 + y) as u8, 200, 0]));
        let half = halve(&img);
        assert_eq!(half.dimensions(), (3, 2));
        // Block (0, 0): pixels x 0..2, y 0..2: (0 + 10 + 1 + 11) / 4 = 5.5 → 6.
        assert_eq!(half.get_pixel(0, 0).0, [6, 200, 0]);
        // Last column (x = 4 only) and last row (y = 2 only): the value itself.
        assert_eq!(half.get_pixel(2, 1).0, [42, 200, 0]);
    }

    #[test]
    fn identity_footprint_reproduces_pixels() {
        let img = RgbImage::from_fn(8, 8, |x, y| image::Rgb([(x * 30) as u8, (y * 30) as u8, 7]));
        let pyr = Pyramid::new(&img);
        let mut out = vec![0.0; 8 * 8 * 3];
        let fp = Footprint {
            origin: Vec2::ZERO,
            axis_u: Vec2::X,
            axis_v: Vec2::Y,
        };
        pyr.sample_into(&mut out, 8, &fp, Border::Replicate, (0.0, 255.0));
        assert_eq!(out[(3 * 8 + 5) * 3], 150.0);
        assert_eq!(out[(3 * 8 + 5) * 3 + 1], 90.0);
        assert_eq!(out[(3 * 8 + 5) * 3 + 2], 7.0);
    }

    #[test]
    fn downsampling_averages_a_checkerboard() {
        // A 1-pixel checkerboard sampled every 8 pixels must come out mid-grey, not
        // black or white (what plain bilinear sampling would give).
        let img = RgbImage::from_fn(256, 256, |x, y| {
            let v = if (x + y) % 2 == 0 { 255 } else { 0 };
            image::Rgb([v, v, v])
        });
        let pyr = Pyramid::new(&img);
        let mut out = vec![0.0; 32 * 32 * 3];
        let fp = Footprint {
            origin: Vec2::ZERO,
            axis_u: Vec2::X * 8.0,
            axis_v: Vec2::Y * 8.0,
        };
        pyr.sample_into(&mut out, 32, &fp, Border::Replicate, (0.0, 1.0));
        for v in &out {
            assert!((v - 0.5).abs() < 0.02, "{v}");
        }
    }

    #[test]
    fn an_empty_image_samples_the_border_value() {
        let img = RgbImage::new(0, 0);
        let pyr = Pyramid::new(&img);
        let mut out = vec![9.0; 2 * 2 * 3];
        let fp = Footprint {
            origin: Vec2::ZERO,
            axis_u: Vec2::X,
            axis_v: Vec2::Y,
        };
        pyr.sample_into(&mut out, 2, &fp, Border::Replicate, (0.0, 1.0));
        assert!(out.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn constant_border_outside() {
        let img = RgbImage::from_pixel(40, 40, image::Rgb([255, 255, 255]));
        let pyr = Pyramid::new(&img);
        let mut out = vec![0.0; 4 * 4 * 3];
        let fp = Footprint {
            origin: Vec2::new(-100.0, -100.0),
            axis_u: Vec2::X,
            axis_v: Vec2::Y,
        };
        pyr.sample_into(&mut out, 4, &fp, Border::Constant(-1.0), (-1.0, 1.0));
        assert!(out.iter().all(|&v| v == -1.0));
    }
}
