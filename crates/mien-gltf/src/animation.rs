//! Keyframed morph-target weights and node poses as a glTF animation.
//!
//! Weights: one sampler (input: key times in seconds, SCALAR float with `min`/`max` as
//! the spec requires; output: `keys × targets` SCALAR floats, key-major as the spec lays
//! out `weights` outputs; LINEAR interpolation) and one channel targeting the face node's
//! `weights` path. Node pose: one sampler and channel for `translation` (VEC3, mm →
//! **metres**) and one for `rotation` (VEC4 unit quaternions xyzw, each flipped into the
//! hemisphere of the previous key so that LINEAR — spherical-linear for rotations —
//! takes the short way). With both, every channel belongs to one animation named like
//! the weight animation, so players run them as one clip. Times are used as given
//! (seconds); weights are unitless.

use glam::{Vec3, Vec4};
use gltf_json as json;
use json::animation::{Channel, Interpolation, Property, Sampler, Target};
use json::validation::Checked;
use json::{Accessor, Animation, Index, Node, Root};

use crate::buffer::BinBuffer;
use crate::input::MM_TO_M;
use crate::{GltfExport, NodeAnimation, WeightAnimation};

fn channel(sampler: u32, node: Index<Node>, path: Property) -> Channel {
    Channel {
        sampler: Index::new(sampler),
        target: Target {
            extensions: None,
            extras: None,
            node,
            path: Checked::Valid(path),
        },
        extensions: None,
        extras: None,
    }
}

fn sampler(input: Index<Accessor>, output: Index<Accessor>) -> Sampler {
    Sampler {
        extensions: None,
        extras: None,
        input,
        interpolation: Checked::Valid(Interpolation::Linear),
        output,
    }
}

/// Pushes the animation of `node`'s morph weights and pose, when `export` has either.
pub(crate) fn push_animations(
    root: &mut Root,
    bin: &mut BinBuffer,
    export: &GltfExport<'_>,
    node: Index<Node>,
) -> Option<Index<Animation>> {
    let weights: Option<&WeightAnimation> = export.animation.as_ref();
    let pose: Option<&NodeAnimation> = export.node_animation.as_ref();
    let name = weights
        .map(|w| w.name.clone())
        .or(pose.map(|p| p.name.clone()))?;
    let mut channels = Vec::new();
    let mut samplers = Vec::new();
    if let Some(anim) = weights {
        let input = bin.push_accessor(root, &anim.times_s, None, true);
        let flat: Vec<f32> = anim.weights.iter().flatten().copied().collect();
        let output = bin.push_accessor(root, &flat, None, false);
        channels.push(channel(
            samplers.len() as u32,
            node,
            Property::MorphTargetWeights,
        ));
        samplers.push(sampler(input, output));
    }
    if let Some(anim) = pose {
        let input = bin.push_accessor(root, &anim.times_s, None, true);
        let translations: Vec<Vec3> = anim
            .poses
            .iter()
            .map(|p| p.translation_mm * MM_TO_M)
            .collect();
        let output = bin.push_accessor(root, &translations, None, false);
        channels.push(channel(samplers.len() as u32, node, Property::Translation));
        samplers.push(sampler(input, output));
        let mut rotations: Vec<Vec4> = Vec::with_capacity(anim.poses.len());
        for p in &anim.poses {
            let mut q = Vec4::from(p.rotation.normalize());
            if let Some(prev) = rotations.last()
                && prev.dot(q) < 0.0
            {
                q = -q;
            }
            rotations.push(q);
        }
        let output = bin.push_accessor(root, &rotations, None, false);
        channels.push(channel(samplers.len() as u32, node, Property::Rotation));
        samplers.push(sampler(input, output));
    }
    Some(root.push(Animation {
        extensions: None,
        extras: None,
        channels,
        name: Some(name),
        samplers,
    }))
}
