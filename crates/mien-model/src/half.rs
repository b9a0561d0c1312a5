//! Exact conversions between `f32` and IEEE 754 binary16 bit patterns (`u16`).
//!
//! Used by the native decoder to store a basis whose values are all exactly representable
//! in float16 (the exporter rounds the weights to fp16) in half the memory, which halves
//! the bytes a memory-bound decode reads. Only exact conversions exist here: a value that
//! float16 cannot hold exactly gives `None`, so storing and reloading never changes a
//! value.

/// The float16 bit pattern of `v` if float16 represents `v` exactly (±0, subnormals,
/// normals up to 65504); `None` otherwise, and for infinities and NaN.
pub(crate) fn f32_to_f16_exact(v: f32) -> Option<u16> {
    let bits = v.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let exp = ((bits >> 23) & 0xff) as i32;
    let man = bits & 0x007f_ffff;
    if exp == 0xff {
        return None;
    }
    if exp == 0 {
        // f32 zero or subnormal (< 1.2e-38): only zero is a float16 value.
        return (man == 0).then_some(sign);
    }
    let e = exp - 127;
    if e > 15 {
        return None;
    }
    if e >= -14 {
        // float16 normal: 10 mantissa bits, the 13 low f32 bits must be zero.
        return (man & 0x1fff == 0)
            .then_some(sign | (((e + 15) as u16) << 10) | ((man >> 13) as u16));
    }
    if e < -24 {
        return None;
    }
    // float16 subnormal m · 2^-24: the value is (2^23 + man) · 2^(e − 23), so
    // m = (2^23 + man) >> (−e − 1), exact when the shifted-out bits are zero.
    let full = man | 0x0080_0000;
    let shift = (-e - 1) as u32;
    (full & ((1u32 << shift) - 1) == 0).then_some(sign | (full >> shift) as u16)
}

/// The `f32` value of a float16 bit pattern (exact; infinities and NaN map to themselves).
pub(crate) fn f16_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0f32 } else { 1.0 };
    let exp = ((h >> 10) & 0x1f) as i32;
    let man = (h & 0x03ff) as f32;
    match exp {
        0 => sign * man * f32::powi(2.0, -24),
        31 if man == 0.0 => sign * f32::INFINITY,
        31 => f32::NAN,
        _ => sign * (1024.0 + man) * f32::powi(2.0, exp - 25),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_finite_float16_round_trips() {
        for h in 0..=u16::MAX {
            let v = f16_to_f32(h);
            if !v.is_finite() {
                assert_eq!(f32_to_f16_exact(v), None);
                continue;
            }
            assert_eq!(f32_to_f16_exact(v), Some(h), "pattern {h:#06x} = {v:e}");
        }
    }

    #[test]
    fn inexact_values_are_refused() {
        for v in [
            0.1f32,
            1.0 + f32::EPSILON,
            65520.0,
            1e-8,
            3.0e-8,
            f32::MIN_POSITIVE,
            1e30,
        ] {
            assert_eq!(f32_to_f16_exact(v), None, "{v:e}");
        }
        assert_eq!(f32_to_f16_exact(65504.0), Some(0x7bff));
        assert_eq!(f32_to_f16_exact(f32::powi(2.0, -24)), Some(0x0001));
        assert_eq!(f32_to_f16_exact(-0.0), Some(0x8000));
    }
}
