//! The scalar colour map (viridis) and its legend.
//!
//! The map is Matt Zucker's degree-6 polynomial fit of matplotlib's viridis (CC0). It
//! returns **sRGB-encoded** colours, exactly as the shader's `viridis()` in
//! `shaders/mesh.wgsl` does: keep the two coefficient tables identical. `t` is clamped
//! to `0..=1`; `t = 0` is dark purple, `t = 1` is yellow.

use image::{Rgba, RgbaImage};

/// Polynomial coefficients c0..c6 (per channel) of the viridis fit, sRGB-encoded output.
const VIRIDIS: [[f32; 3]; 7] = [
    [0.277_727_33, 0.005_407_344_5, 0.334_099_8],
    [0.105_093_04, 1.404_613_5, 1.384_590_1],
    [-0.330_861_83, 0.214_847_56, 0.095_095_16],
    [-4.634_230_6, -5.799_101, -19.332_441],
    [6.228_27, 14.179_933, 56.690_55],
    [4.776_385, -13.745_145, -65.353_03],
    [-5.435_456, 4.645_852_6, 26.312_435],
];

/// Value range mapped onto the colour map, with a label for the legend (e.g. "error (mm)").
#[derive(Debug, Clone, PartialEq)]
pub struct ScalarRange {
    pub min: f32,
    pub max: f32,
    pub label: String,
}

impl ScalarRange {
    /// Position of `value` in the range, clamped to `0..=1`; 0.5 for an empty range.
    pub fn normalize(&self, value: f32) -> f32 {
        let span = self.max - self.min;
        if span.is_finite() && span > 0.0 {
            ((value - self.min) / span).clamp(0.0, 1.0)
        } else {
            0.5
        }
    }
}

fn viridis_srgb(t: f32) -> [f32; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut out = [0.0; 3];
    for (ch, o) in out.iter_mut().enumerate() {
        let mut acc = VIRIDIS[6][ch];
        for k in (0..6).rev() {
            acc = acc * t + VIRIDIS[k][ch];
        }
        *o = acc.clamp(0.0, 1.0);
    }
    out
}

/// The colour map as sRGB-encoded 8-bit RGB, the same map as the shader.
pub fn colormap(t: f32) -> [u8; 3] {
    viridis_srgb(t).map(|c| (c * 255.0).round() as u8)
}

/// The colour map as linear RGB (for lighting or blending on the CPU).
pub fn colormap_linear(t: f32) -> [f32; 3] {
    viridis_srgb(t).map(crate::srgb_to_linear)
}

/// A colour bar: horizontal (t grows left → right) when `width >= height`, vertical
/// (t grows bottom → top) otherwise. Opaque, no text: the UI draws the labels.
pub fn legend_image(width: u32, height: u32) -> RgbaImage {
    let horizontal = width >= height;
    RgbaImage::from_fn(width, height, |x, y| {
        let (pos, len) = if horizontal {
            (x, width)
        } else {
            (height.saturating_sub(1).saturating_sub(y), height)
        };
        let t = if len > 1 {
            pos as f32 / (len - 1) as f32
        } else {
            0.5
        };
        let [r, g, b] = colormap(t);
        Rgba([r, g, b, 255])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn end_points_match_viridis() {
        // matplotlib viridis: t=0 → #440154, t=0.5 → #21918c, t=1 → #fde725.
        let close = |a: [u8; 3], b: [u8; 3]| a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= 6);
        assert!(
            close(colormap(0.0), [0x44, 0x01, 0x54]),
            "{:?}",
            colormap(0.0)
        );
        assert!(
            close(colormap(0.5), [0x21, 0x91, 0x8c]),
            "{:?}",
            colormap(0.5)
        );
        assert!(
            close(colormap(1.0), [0xfd, 0xe7, 0x25]),
            "{:?}",
            colormap(1.0)
        );
        assert_eq!(colormap(-3.0), colormap(0.0));
        assert_eq!(colormap(f32::NAN), colormap(0.0));
    }

    #[test]
    fn luminance_is_monotonic() {
        let mut last = -1.0;
        for i in 0..=64 {
            let [r, g, b] = colormap_linear(i as f32 / 64.0);
            let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
            assert!(y >= last - 1e-4, "step {i}");
            last = y;
        }
    }

    #[test]
    fn legend_orientation() {
        let h = legend_image(64, 8);
        assert_eq!(&h.get_pixel(0, 4).0[..3], &colormap(0.0));
        assert_eq!(&h.get_pixel(63, 4).0[..3], &colormap(1.0));
        let v = legend_image(8, 64);
        assert_eq!(&v.get_pixel(4, 63).0[..3], &colormap(0.0));
        assert_eq!(&v.get_pixel(4, 0).0[..3], &colormap(1.0));
        assert_eq!(legend_image(0, 0).dimensions(), (0, 0));
    }

    #[test]
    fn range_normalize() {
        let r = ScalarRange {
            min: 1.0,
            max: 3.0,
            label: "error (mm)".into(),
        };
        assert_eq!(r.normalize(2.0), 0.5);
        assert_eq!(r.normalize(10.0), 1.0);
        let empty = ScalarRange {
            min: 1.0,
            max: 1.0,
            label: String::new(),
        };
        assert_eq!(empty.normalize(1.0), 0.5);
    }
}
