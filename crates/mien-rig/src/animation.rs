//! The demo animation of a baked rig: each target in turn ramps up to full weight and
//! back, one key per target.
//!
//! Keys (times in seconds, `dt = seconds_per_target`): `t = 0` all weights 0, then
//! `t = (k + 1) dt` target `k` at weight 1 and every other at 0, and a last key at
//! `(count + 1) dt` with all weights 0 again. Linear interpolation between keys (glTF
//! `LINEAR`) makes target `k` ramp up from the previous key and down to the next one.

use mien_gltf::WeightAnimation;

use crate::RigError;

/// How [`preset_animation`] spaces its keys.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimationOptions {
    /// Name of the glTF animation.
    pub name: String,
    /// Seconds between the keys of two consecutive targets (> 0).
    pub seconds_per_target: f32,
    /// Weight of the target at its own key (usually 1).
    pub peak_weight: f32,
}

impl Default for AnimationOptions {
    fn default() -> Self {
        AnimationOptions {
            name: "presets".to_owned(),
            seconds_per_target: 0.5,
            peak_weight: 1.0,
        }
    }
}

/// The weight animation of `count` targets (see the module doc).
pub fn preset_animation(
    count: usize,
    options: &AnimationOptions,
) -> Result<WeightAnimation, RigError> {
    let dt = options.seconds_per_target;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(RigError::Options(format!(
            "animation seconds_per_target must be a positive number, got {dt}"
        )));
    }
    if !options.peak_weight.is_finite() {
        return Err(RigError::Options(
            "animation peak_weight must be finite".into(),
        ));
    }
    let times_s = (0..count + 2).map(|k| k as f32 * dt).collect();
    let weights = (0..count + 2)
        .map(|key| {
            (0..count)
                .map(|t| {
                    if key == t + 1 {
                        options.peak_weight
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    Ok(WeightAnimation {
        name: options.name.clone(),
        times_s,
        weights,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_key_per_target_plus_rest_keys() {
        let a = preset_animation(3, &AnimationOptions::default()).unwrap();
        assert_eq!(a.times_s, vec![0.0, 0.5, 1.0, 1.5, 2.0]);
        assert_eq!(a.weights[0], vec![0.0; 3]);
        assert_eq!(a.weights[2], vec![0.0, 1.0, 0.0]);
        assert_eq!(a.weights[4], vec![0.0; 3]);
        let bad = AnimationOptions {
            seconds_per_target: 0.0,
            ..Default::default()
        };
        assert!(preset_animation(3, &bad).is_err());
    }
}
