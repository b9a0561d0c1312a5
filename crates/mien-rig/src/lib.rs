//! `mien-rig`: owns baking a blendshape rig from a model bundle.
//!
//! A rig is what game engines and DCC tools animate: one base face and a set of named
//! morph targets (blendshapes) that add to it linearly. [`bake_rig`] builds it from a
//! learned model ([`mien_model::Bundle`], any factors) for the current codes:
//!
//! - the **base** is the current face with every *expression-like* factor (a factor that
//!   one of the baked presets sets) at its neutral: the bundle's `"neutral"` / `"sil"`
//!   preset of that factor where there is one, else the prior mean; every other factor
//!   (identity, noise, ...) keeps the value of the codes;
//! - each **target** is `decode(base codes with the preset's factor set to the preset at
//!   the bake intensity) − base`, one per preset of the selected groups (emotions,
//!   visemes, ARKit-named units, ... — whatever the bundle defines), named like the
//!   preset.
//!
//! [`write_rig_glb`] writes it as GLB through `mien-gltf` (positions, normals, UVs,
//! MikkTSpace tangents, indices, a PBR material with an optional normal map, morph
//! targets named through `mesh.extras.targetNames`, an optional weight animation);
//! [`write_rig_obj`] writes the base and, optionally, one OBJ per target, through
//! `mien-mesh`'s OBJ writer.
//!
//! [`add_detail_layer`] puts a face's detail layer (a registered scan's refinement, as
//! scalar displacements along the normals) on the base and every target.
//!
//! Units: millimetres, +y up, +z out of the face (glTF export converts to metres).
//! Depends on `mien-model`, `mien-mesh` and `mien-gltf`; knows nothing of egui or wgpu.

mod animation;
mod bake;
mod detail_layer;
mod error;
mod export;

pub use animation::{AnimationOptions, preset_animation};
pub use bake::{BakeOptions, BakedRig, BakedTarget, NeutralChoice, bake_rig, selected_presets};
pub use detail_layer::add_detail_layer;
pub use error::RigError;
pub use export::{RigGlbOptions, RigObjOptions, rig_export, write_rig_glb, write_rig_obj};

/// The GLB exporter the rig is written with (for callers that export a plain face).
pub use mien_gltf;
