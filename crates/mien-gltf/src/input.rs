//! What to export ([`GltfExport`]) and how ([`GltfOptions`]).
//!
//! Units: every input position is in **millimetres** in mien's frame (+y up, +z out of
//! the face). glTF requires metres, so the exporter multiplies by [`MM_TO_M`]; the frame
//! itself is already glTF's (+y up, right-handed, the face looks along +z), so no axis
//! is swapped.
//!
//! UVs: inputs use the OBJ convention (origin bottom-left, v up); glTF's origin is
//! top-left, so the exporter writes `v' = 1 − v`.

use glam::{Quat, Vec3};
use mien_mesh::TriangleMesh;

/// Millimetres to metres.
pub const MM_TO_M: f32 = 0.001;

/// A face to export: the neutral mesh of the current identity, its blendshapes, a
/// material and an optional animation of the blendshape weights.
#[derive(Debug, Clone)]
pub struct GltfExport<'a> {
    /// Name of the mesh and of its scene node.
    pub name: String,
    /// The base (neutral) face, positions in mm. NORMAL is written from its normals, or
    /// from area-weighted normals computed here when it has none; TANGENT from its
    /// tangents, or MikkTSpace tangents computed here for a normal-mapped export (see
    /// [`GltfOptions::compute_tangents`]).
    pub mesh: &'a TriangleMesh,
    /// Blendshapes, each a full face with the same vertex count (absolute positions).
    pub morph_targets: Vec<MorphTarget>,
    /// Tangent-space normal map applied through `TEXCOORD_0`.
    pub normal_map: Option<NormalMap>,
    /// Linear RGBA base colour factor, each channel in [0, 1].
    pub base_color: [f32; 4],
    /// Keyframed blendshape weights.
    pub animation: Option<WeightAnimation>,
    /// The morph weights shown without animation (`mesh.weights`; default all zero).
    pub default_weights: Option<Vec<f32>>,
    /// Static rotation and translation of the face's node (default: identity).
    pub node_pose: Option<NodePose>,
    /// Keyframed rotation and translation of the face's node. With a weight animation
    /// too, both are channels of one glTF animation (named like the weight animation).
    pub node_animation: Option<NodeAnimation>,
}

impl<'a> GltfExport<'a> {
    /// A plain export of `mesh`: no targets, no normal map, a light skin-grey colour.
    pub fn new(name: impl Into<String>, mesh: &'a TriangleMesh) -> Self {
        GltfExport {
            name: name.into(),
            mesh,
            morph_targets: Vec::new(),
            normal_map: None,
            base_color: DEFAULT_BASE_COLOR,
            animation: None,
            default_weights: None,
            node_pose: None,
            node_animation: None,
        }
    }
}

/// The base colour used by [`GltfExport::new`] (linear RGBA).
pub const DEFAULT_BASE_COLOR: [f32; 4] = [0.8, 0.8, 0.8, 1.0];

/// One blendshape: a name and the absolute positions (mm) of every vertex of the face
/// with that blendshape fully applied. The exporter stores the deltas to the base.
#[derive(Debug, Clone, PartialEq)]
pub struct MorphTarget {
    pub name: String,
    pub positions: Vec<Vec3>,
}

/// A tangent-space normal map (glTF convention: +y green up, OpenGL style).
#[derive(Debug, Clone, PartialEq)]
pub struct NormalMap {
    /// The encoded PNG file, embedded as is.
    pub png: Vec<u8>,
    /// `normalTexture.scale`: multiplies the map's x and y.
    pub scale: f32,
}

impl NormalMap {
    /// A normal map at scale 1.
    pub fn from_png(png: Vec<u8>) -> Self {
        NormalMap { png, scale: 1.0 }
    }
}

/// Keyframes of the blendshape weights, linearly interpolated.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightAnimation {
    pub name: String,
    /// Key times in seconds, non-negative and strictly increasing.
    pub times_s: Vec<f32>,
    /// One entry per key, each with one weight per morph target (in target order).
    pub weights: Vec<Vec<f32>>,
}

/// A rigid pose of the face's node: `p ↦ rotation · p + translation` (glTF node TRS,
/// scale 1). The translation is in mm like every input; the exporter writes metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodePose {
    /// A unit quaternion (re-normalised on export).
    pub rotation: Quat,
    pub translation_mm: Vec3,
}

/// Keyframes of the node's pose: LINEAR translation, spherical-linear rotation (glTF
/// `LINEAR` on `rotation`). Consecutive quaternions are written in the same hemisphere.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeAnimation {
    pub name: String,
    /// Key times in seconds, non-negative and strictly increasing.
    pub times_s: Vec<f32>,
    /// One pose per key.
    pub poses: Vec<NodePose>,
}

/// How morph-target deltas are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MorphStorage {
    /// Per accessor, whichever of sparse and dense is smaller.
    #[default]
    Auto,
    /// Always a full array of deltas.
    Dense,
    /// Always a sparse accessor (only the moved vertices are stored).
    Sparse,
}

/// Export settings; `Default` is what the editor uses.
#[derive(Debug, Clone, PartialEq)]
pub struct GltfOptions {
    /// `pbrMetallicRoughness.metallicFactor` (skin is a dielectric: 0).
    pub metallic: f32,
    /// `pbrMetallicRoughness.roughnessFactor`.
    pub roughness: f32,
    /// `material.doubleSided`: faces are open surfaces, whose inside shows through the
    /// mouth and eye openings.
    pub double_sided: bool,
    /// Write NORMAL deltas for each morph target (from area-weighted normals of the
    /// target minus those of the base), so shading follows the blendshapes.
    pub morph_normals: bool,
    /// Sparse or dense morph deltas.
    pub morph_storage: MorphStorage,
    /// A position delta whose largest component is at most this (mm) counts as "not
    /// moved" for sparse storage. Dense storage writes every delta exactly.
    pub sparse_position_epsilon_mm: f32,
    /// The same for normal deltas (unit-vector components).
    pub sparse_normal_epsilon: f32,
    /// For a normal-mapped export of a mesh without tangents, compute MikkTSpace
    /// tangents and write them as TANGENT (otherwise viewers compute their own).
    pub compute_tangents: bool,
    /// Write the mesh's vertex colours as `COLOR_0` when it has them.
    pub vertex_colors: bool,
    /// `asset.generator`.
    pub generator: String,
}

impl Default for GltfOptions {
    fn default() -> Self {
        GltfOptions {
            metallic: 0.0,
            roughness: 0.6,
            double_sided: true,
            morph_normals: true,
            morph_storage: MorphStorage::Auto,
            sparse_position_epsilon_mm: 1e-5,
            sparse_normal_epsilon: 1e-6,
            compute_tangents: true,
            vertex_colors: true,
            generator: concat!("mien-gltf ", env!("CARGO_PKG_VERSION")).to_owned(),
        }
    }
}
