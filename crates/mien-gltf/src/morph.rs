//! Morph targets (blendshapes) as glTF POSITION and NORMAL deltas.
//!
//! Inputs are absolute target positions in **mm**; glTF stores per-vertex displacements
//! from the base in **metres**: `delta = (target − base) · 0.001`. NORMAL deltas are the
//! area-weighted normals of the target minus those of the base (both computed by
//! [`mien_mesh::compute_vertex_normals`]; a vertex normal depends only on its own
//! triangles, bit for bit, so an untouched region has exactly zero delta and sparse
//! NORMAL deltas stay sparse).
//!
//! Each delta accessor is dense (one VEC3 per vertex) or sparse (only the vertices whose
//! delta exceeds the epsilon of [`crate::GltfOptions`], over an all-zero base), whichever
//! [`MorphStorage`] asks for; `min`/`max` always describe the values a reader gets, zeros
//! included. Names go to `mesh.extras.targetNames` (see [`target_names_extras`]), the
//! convention Blender, three.js and Babylon.js read.

use glam::Vec3;
use gltf_json as json;
use json::accessor::sparse;
use json::accessor::{ComponentType, IndexComponentType};
use json::buffer::Target;
use json::validation::{Checked, USize64};
use json::{Accessor, Index, Root};

use crate::buffer::{self, BinBuffer};
use crate::input::{MM_TO_M, MorphStorage};
use crate::{GltfError, GltfExport, GltfOptions};

/// Pushes the accessors of every target of `export` and returns the primitive's
/// `targets` array. `base_normals` are the area-weighted normals of the base mesh.
pub(crate) fn push_morph_targets(
    root: &mut Root,
    bin: &mut BinBuffer,
    export: &GltfExport<'_>,
    options: &GltfOptions,
    base_normals: &[Vec3],
) -> Result<Vec<json::mesh::MorphTarget>, GltfError> {
    let base = &export.mesh.positions;
    let triangles = &export.mesh.triangles;
    let mut deltas: Vec<Vec3> = Vec::with_capacity(base.len());
    let mut target_normals: Vec<Vec3> = Vec::with_capacity(base.len());
    let mut out = Vec::with_capacity(export.morph_targets.len());
    let position_epsilon_m = options.sparse_position_epsilon_mm.max(0.0) * MM_TO_M;
    for target in &export.morph_targets {
        deltas.clear();
        deltas.extend(
            target
                .positions
                .iter()
                .zip(base)
                .map(|(&t, &b)| (t - b) * MM_TO_M),
        );
        let positions = push_deltas(
            root,
            bin,
            &deltas,
            position_epsilon_m,
            options.morph_storage,
        );

        let normals = if options.morph_normals {
            target_normals.resize(base.len(), Vec3::ZERO);
            mien_mesh::compute_vertex_normals(&target.positions, triangles, &mut target_normals)?;
            deltas.clear();
            deltas.extend(
                target_normals
                    .iter()
                    .zip(base_normals)
                    .map(|(&t, &b)| t - b),
            );
            Some(push_deltas(
                root,
                bin,
                &deltas,
                options.sparse_normal_epsilon.max(0.0),
                options.morph_storage,
            ))
        } else {
            None
        };

        out.push(json::mesh::MorphTarget {
            positions: Some(positions),
            normals,
            tangents: None,
        });
    }
    Ok(out)
}

/// `{"targetNames": [...]}` for `mesh.extras`.
pub(crate) fn target_names_extras(export: &GltfExport<'_>) -> Result<json::Extras, GltfError> {
    let names: Vec<&str> = export
        .morph_targets
        .iter()
        .map(|t| t.name.as_str())
        .collect();
    let text = serde_json::to_string(&serde_json::json!({ "targetNames": names }))?;
    Ok(Some(serde_json::value::RawValue::from_string(text)?))
}

/// Bytes of one sparse entry's index for a mesh of `n` vertices.
fn sparse_index_size(n: usize) -> usize {
    if n <= u16::MAX as usize + 1 { 2 } else { 4 }
}

/// Pushes one VEC3 delta accessor, dense or sparse.
fn push_deltas(
    root: &mut Root,
    bin: &mut BinBuffer,
    deltas: &[Vec3],
    epsilon: f32,
    storage: MorphStorage,
) -> Index<Accessor> {
    let n = deltas.len();
    let moved: Vec<u32> = deltas
        .iter()
        .enumerate()
        .filter(|(_, d)| d.abs().max_element() > epsilon)
        .map(|(i, _)| i as u32)
        .collect();
    let sparse_bytes = moved.len().max(1) * (sparse_index_size(n) + 12);
    let use_sparse = match storage {
        MorphStorage::Dense => false,
        MorphStorage::Sparse => true,
        MorphStorage::Auto => sparse_bytes < n * 12,
    };
    if !use_sparse {
        return bin.push_accessor(root, deltas, Some(Target::ArrayBuffer), true);
    }

    // sparse.count must be at least 1: an unmoved target lists vertex 0 with its delta.
    let moved = if moved.is_empty() { vec![0] } else { moved };
    let values: Vec<Vec3> = moved.iter().map(|&i| deltas[i as usize]).collect();
    let (mut min, mut max) = buffer::min_max(values.iter().copied());
    if moved.len() < n {
        // The vertices not listed read as zero.
        for c in min.iter_mut() {
            *c = c.min(0.0);
        }
        for c in max.iter_mut() {
            *c = c.max(0.0);
        }
    }
    let (indices_view, component) = if sparse_index_size(n) == 2 {
        (
            bin.push_view(root, moved.iter().map(|&i| i as u16), None),
            ComponentType::U16,
        )
    } else {
        (
            bin.push_view(root, moved.iter().copied(), None),
            ComponentType::U32,
        )
    };
    let values_view = bin.push_view(root, values.iter().copied(), None);
    let mut accessor = buffer::accessor::<Vec3>(None, n, buffer::bounds(min, max));
    accessor.sparse = Some(sparse::Sparse {
        count: USize64::from(moved.len()),
        indices: sparse::Indices {
            buffer_view: indices_view,
            byte_offset: USize64(0),
            component_type: Checked::Valid(IndexComponentType(component)),
            extensions: None,
            extras: None,
        },
        values: sparse::Values {
            buffer_view: values_view,
            byte_offset: USize64(0),
            extensions: None,
            extras: None,
        },
        extensions: None,
        extras: None,
    });
    root.push(accessor)
}
