//! Building the glTF JSON document and its binary buffer from a [`GltfExport`].
//!
//! Layout: one buffer, one scene with one node holding one mesh with one triangle
//! primitive. Attributes:
//! - `POSITION`: mm → **metres** (× 0.001), with `min`/`max`;
//! - `NORMAL`: the mesh's normals re-normalised, or area-weighted normals
//!   ([`mien_mesh::compute_vertex_normals`]);
//! - `TEXCOORD_0`: OBJ-convention UVs flipped to glTF's top-left origin (`v' = 1 − v`);
//! - `TANGENT`: the mesh's tangents (xyz re-normalised, w forced to ±1), or — for a
//!   normal-mapped export of a mesh without them — MikkTSpace tangents from
//!   [`mien_mesh::compute_tangents`]. Both are in the mesh's own UV convention (v up), as
//!   Blender's exporter writes them: the bitangent points towards the image's top, which
//!   is glTF's (OpenGL-style, +y green up) normal-map convention, so flipping v for
//!   `TEXCOORD_0` does not flip w;
//! - `COLOR_0`: the mesh's colours clamped to [0, 1], when present and enabled;
//! - indices: `u16` when every index fits below the primitive-restart value 65535,
//!   else `u32`.
//!
//! The node carries [`crate::GltfExport::node_pose`] as its rotation and translation
//! (mm → metres), the mesh [`crate::GltfExport::default_weights`] as `weights`. Morph
//! targets, the material and the animation come from their own modules.

use glam::{Vec2, Vec3, Vec4};
use gltf_json as json;
use json::Root;
use json::buffer::Target;
use json::mesh::{Mode, Primitive, Semantic};
use json::validation::{Checked, USize64};
use std::collections::BTreeMap;

use crate::buffer::BinBuffer;
use crate::input::MM_TO_M;
use crate::{GltfError, GltfExport, GltfOptions, animation, material, morph};

/// The JSON root and the BIN chunk content.
pub(crate) struct Document {
    pub(crate) root: Root,
    pub(crate) bin: Vec<u8>,
}

/// Builds the document; `export` must have passed [`crate::validate`].
pub(crate) fn build(export: &GltfExport<'_>, options: &GltfOptions) -> Result<Document, GltfError> {
    let mesh = export.mesh;
    let n = mesh.vertex_count();
    let mut root = Root {
        asset: json::Asset {
            generator: Some(options.generator.clone()),
            ..Default::default()
        },
        ..Default::default()
    };
    let mut bin = BinBuffer::with_capacity(
        n * (12 + 12 + 8 + 16)
            + mesh.triangle_count() * 12
            + export.normal_map.as_ref().map_or(0, |m| m.png.len()),
    );

    let mut attributes = BTreeMap::new();
    let positions: Vec<Vec3> = mesh.positions.iter().map(|&p| p * MM_TO_M).collect();
    attributes.insert(
        Checked::Valid(Semantic::Positions),
        bin.push_accessor(&mut root, &positions, Some(Target::ArrayBuffer), true),
    );

    let mut computed_normals = vec![Vec3::ZERO; n];
    mien_mesh::compute_vertex_normals(&mesh.positions, &mesh.triangles, &mut computed_normals)?;
    let normals: Vec<Vec3> = match &mesh.normals {
        Some(given) => given
            .iter()
            .zip(&computed_normals)
            .map(|(&g, &c)| g.try_normalize().unwrap_or(c))
            .collect(),
        None => computed_normals.clone(),
    };
    attributes.insert(
        Checked::Valid(Semantic::Normals),
        bin.push_accessor(&mut root, &normals, Some(Target::ArrayBuffer), false),
    );

    if let Some(uvs) = &mesh.uvs {
        let flipped: Vec<Vec2> = uvs.iter().map(|uv| Vec2::new(uv.x, 1.0 - uv.y)).collect();
        attributes.insert(
            Checked::Valid(Semantic::TexCoords(0)),
            bin.push_accessor(&mut root, &flipped, Some(Target::ArrayBuffer), false),
        );
    }

    let computed_tangents = match (&mesh.tangents, &export.normal_map, &mesh.uvs) {
        (None, Some(_), Some(uvs)) if options.compute_tangents => Some(
            mien_mesh::compute_tangents(&mesh.positions, &normals, uvs, &mesh.triangles)?,
        ),
        _ => None,
    };
    if let Some(tangents) = mesh.tangents.as_ref().or(computed_tangents.as_ref()) {
        let fixed: Vec<Vec4> = tangents
            .iter()
            .zip(&normals)
            .map(|(t, &n)| {
                let xyz = t
                    .truncate()
                    .try_normalize()
                    .unwrap_or_else(|| n.any_orthonormal_vector());
                xyz.extend(if t.w < 0.0 { -1.0 } else { 1.0 })
            })
            .collect();
        attributes.insert(
            Checked::Valid(Semantic::Tangents),
            bin.push_accessor(&mut root, &fixed, Some(Target::ArrayBuffer), false),
        );
    }

    if let (Some(colors), true) = (&mesh.colors, options.vertex_colors) {
        let clamped: Vec<Vec4> = colors
            .iter()
            .map(|c| c.clamp(Vec4::ZERO, Vec4::ONE))
            .collect();
        attributes.insert(
            Checked::Valid(Semantic::Colors(0)),
            bin.push_accessor(&mut root, &clamped, Some(Target::ArrayBuffer), false),
        );
    }

    let flat = mesh.triangles.iter().flatten().copied();
    let indices = if n <= u16::MAX as usize {
        let values: Vec<u16> = flat.map(|i| i as u16).collect();
        bin.push_accessor(&mut root, &values, Some(Target::ElementArrayBuffer), false)
    } else {
        let values: Vec<u32> = flat.collect();
        bin.push_accessor(&mut root, &values, Some(Target::ElementArrayBuffer), false)
    };

    let material = material::push_material(&mut root, &mut bin, export, options);

    let has_targets = !export.morph_targets.is_empty();
    let targets = if has_targets {
        Some(morph::push_morph_targets(
            &mut root,
            &mut bin,
            export,
            options,
            &computed_normals,
        )?)
    } else {
        None
    };

    let json_mesh = root.push(json::Mesh {
        extensions: None,
        extras: if has_targets {
            morph::target_names_extras(export)?
        } else {
            None
        },
        name: Some(export.name.clone()),
        primitives: vec![Primitive {
            attributes,
            extensions: None,
            extras: None,
            indices: Some(indices),
            material: Some(material),
            mode: Checked::Valid(Mode::Triangles),
            targets,
        }],
        weights: has_targets.then(|| {
            export
                .default_weights
                .clone()
                .unwrap_or_else(|| vec![0.0; export.morph_targets.len()])
        }),
    });

    let pose = export.node_pose.map(|p| {
        (
            json::scene::UnitQuaternion(p.rotation.normalize().to_array()),
            (p.translation_mm * MM_TO_M).to_array(),
        )
    });
    let node = root.push(json::Node {
        mesh: Some(json_mesh),
        name: Some(export.name.clone()),
        rotation: pose.map(|p| p.0),
        translation: pose.map(|p| p.1),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: None,
        name: Some(export.name.clone()),
        nodes: vec![node],
    });
    root.scene = Some(scene);

    animation::push_animations(&mut root, &mut bin, export, node);

    let bin = bin.data;
    if bin.len() > u32::MAX as usize {
        return Err(GltfError::TooLarge {
            what: "the binary buffer",
            size: bin.len() as u64,
            limit: u32::MAX as u64,
        });
    }
    root.buffers.push(json::Buffer {
        byte_length: USize64::from(bin.len()),
        name: None,
        uri: None,
        extensions: None,
        extras: None,
    });
    Ok(Document { root, bin })
}
