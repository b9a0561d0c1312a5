//! sRGB transfer functions (IEC 61966-2-1), per channel, values in `0..=1`.
//!
//! The public API takes linear colours; these helpers convert for UI pickers and for
//! clear colours of non-sRGB targets. The shader uses the same formulas.

/// Linear → sRGB-encoded, per channel.
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB-encoded → linear, per channel.
pub fn srgb_to_linear(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        for i in 0..=100 {
            let c = i as f32 / 100.0;
            assert!((srgb_to_linear(linear_to_srgb(c)) - c).abs() < 1e-5);
        }
        assert!((linear_to_srgb(0.5) - 0.7354).abs() < 1e-3);
    }
}
