//! The PBR material of the face, and its normal texture (image, sampler, texture).
//!
//! Metallic/roughness from [`crate::GltfOptions`] (skin: metallic 0, roughness 0.6), the
//! base colour factor from the export. A normal map is embedded as a PNG in its own
//! buffer view (`image.bufferView` + `mimeType`), sampled with trilinear filtering and
//! clamp-to-edge wrapping (a face atlas does not tile), through `TEXCOORD_0` — whose v
//! the document builder has already flipped to glTF's top-left origin.

use gltf_json as json;
use json::material::{NormalTexture, PbrBaseColorFactor, PbrMetallicRoughness, StrengthFactor};
use json::texture::{MagFilter, MinFilter, Sampler, Texture, WrappingMode};
use json::validation::Checked;
use json::{Index, Material, Root};

use crate::buffer::BinBuffer;
use crate::{GltfExport, GltfOptions};

/// Pushes the material (and its texture objects when there is a normal map).
pub(crate) fn push_material(
    root: &mut Root,
    bin: &mut BinBuffer,
    export: &GltfExport<'_>,
    options: &GltfOptions,
) -> Index<Material> {
    let normal_texture = export.normal_map.as_ref().map(|map| {
        let view = bin.push_bytes(root, &map.png, None);
        let image = root.push(json::Image {
            buffer_view: Some(view),
            mime_type: Some(json::image::MimeType("image/png".to_owned())),
            name: Some(format!("{}_normal", export.name)),
            uri: None,
            extensions: None,
            extras: None,
        });
        let sampler = root.push(Sampler {
            mag_filter: Some(Checked::Valid(MagFilter::Linear)),
            min_filter: Some(Checked::Valid(MinFilter::LinearMipmapLinear)),
            name: None,
            wrap_s: Checked::Valid(WrappingMode::ClampToEdge),
            wrap_t: Checked::Valid(WrappingMode::ClampToEdge),
            extensions: None,
            extras: None,
        });
        let texture = root.push(Texture {
            name: Some(format!("{}_normal", export.name)),
            sampler: Some(sampler),
            source: image,
            extensions: None,
            extras: None,
        });
        NormalTexture {
            index: texture,
            scale: map.scale,
            tex_coord: 0,
            extensions: None,
            extras: None,
        }
    });

    root.push(Material {
        name: Some(format!("{}_skin", export.name)),
        double_sided: options.double_sided,
        pbr_metallic_roughness: PbrMetallicRoughness {
            base_color_factor: PbrBaseColorFactor(export.base_color),
            metallic_factor: StrengthFactor(options.metallic),
            roughness_factor: StrengthFactor(options.roughness),
            ..Default::default()
        },
        normal_texture,
        ..Default::default()
    })
}
