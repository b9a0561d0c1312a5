//! Interpolation and extrapolation between two codes (thesis §5.4.7, Fig. 5.8):
//! `code(t) = (1 − t) · a + t · b`; `t = 0` is `a`, `t = 1` is `b`, `t` outside [0, 1]
//! extrapolates (exaggerates the difference).
//!
//! The end points are captured once (when the user picks them), so moving `t` while
//! writing into one of the two faces does not move the end points with it. Locked
//! factors of the face written to keep their current values.
//!
//! Pure code arithmetic: must not depend on egui, the GPU or the editor's state.

use std::collections::BTreeSet;

use anyhow::bail;
use mien_model::Codes;

/// Range of the `t` slider.
pub const T_RANGE: std::ops::RangeInclusive<f32> = -1.0..=2.0;

/// Where an end point comes from.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Endpoint {
    /// The current code of face slot `i`.
    Face(usize),
    /// A code stored with "Store current code", by index.
    Stored(usize),
    /// The prior mean (the average face).
    #[default]
    PriorMean,
}

/// Two captured end points.
#[derive(Debug, Clone, PartialEq)]
pub struct Endpoints {
    pub a: Codes,
    pub b: Codes,
}

/// `(1 − t) a + t b` on every factor of `current` that is not locked; locked factors keep
/// the values of `current`.
pub fn interpolate_unlocked(
    endpoints: &Endpoints,
    current: &Codes,
    locked: &BTreeSet<String>,
    t: f32,
) -> anyhow::Result<Codes> {
    if !t.is_finite() {
        bail!("the interpolation parameter must be a finite number");
    }
    if endpoints.a.space() != current.space() || endpoints.b.space() != current.space() {
        bail!("the end points belong to another model");
    }
    let mixed = Codes::interpolate(&endpoints.a, &endpoints.b, t)?;
    let mut out = current.clone();
    for f in current.space().factors() {
        if !locked.contains(&f.name) {
            out.replace_factor(&f.name, &mixed)?;
        }
    }
    Ok(out)
}
