//! Keyframed morph-target weights as a glTF animation.
//!
//! One sampler (input: key times in seconds, SCALAR float with `min`/`max` as the spec
//! requires; output: `keys × targets` SCALAR floats, key-major as the spec lays out
//! `weights` outputs; LINEAR interpolation) and one channel targeting the face node's
//! `weights` path. Times are used as given (seconds); weights are unitless.

use gltf_json as json;
use json::animation::{Channel, Interpolation, Property, Sampler, Target};
use json::validation::Checked;
use json::{Animation, Index, Node, Root};

use crate::WeightAnimation;
use crate::buffer::BinBuffer;

/// Pushes the animation of `node`'s morph weights.
pub(crate) fn push_weight_animation(
    root: &mut Root,
    bin: &mut BinBuffer,
    animation: &WeightAnimation,
    node: Index<Node>,
) -> Index<Animation> {
    let input = bin.push_accessor(root, &animation.times_s, None, true);
    let flat: Vec<f32> = animation.weights.iter().flatten().copied().collect();
    let output = bin.push_accessor(root, &flat, None, false);
    root.push(Animation {
        extensions: None,
        extras: None,
        channels: vec![Channel {
            sampler: Index::new(0),
            target: Target {
                extensions: None,
                extras: None,
                node,
                path: Checked::Valid(Property::MorphTargetWeights),
            },
            extensions: None,
            extras: None,
        }],
        name: Some(animation.name.clone()),
        samplers: vec![Sampler {
            extensions: None,
            extras: None,
            input,
            interpolation: Checked::Valid(Interpolation::Linear),
            output,
        }],
    })
}
