//! glTF 2.0 reader (binary `.glb` and JSON `.gltf`).
//!
//! Objective: merge every triangle primitive reachable from the scene into one mesh, in
//! world coordinates.
//!
//! Input: a GLB container (header + JSON chunk + optional BIN chunk) or glTF JSON whose
//! buffers are data URIs, the GLB blob, or (for files) paths relative to the file.
//! Output: positions with every node's world transform applied (normals with the
//! inverse-transpose, winding flipped under mirroring transforms), `NORMAL`,
//! `TEXCOORD_0` (converted from glTF's top-left origin to the bottom-left OBJ convention:
//! `v ↦ 1 − v`), `COLOR_0` and indices. glTF units are **metres** by specification, which
//! is reported as the declared unit.
//!
//! Only primitives with mode `TRIANGLES` are read (others are skipped with a warning);
//! sparse accessors are rejected. The GLB container is split here with checked
//! arithmetic, JSON parsing and validation are done by the `gltf` crate, and accessor
//! data is decoded here with explicit bounds checks (offset, stride, count against the
//! buffer view and buffer), so malformed files give errors rather than panics.

use std::path::Path;

use glam::{DMat3, DMat4, DVec3, Vec2, Vec3, Vec4};
use gltf::Semantic;
use gltf::accessor::{DataType, Dimensions};

use super::{LoadOptions, ParsedMesh, check_limit, parse_error};
use crate::units::LengthUnit;
use crate::{MeshError, TriangleMesh};

const FORMAT: &str = "glTF";

fn u32_at(bytes: &[u8], offset: usize) -> Option<u32> {
    let b = bytes.get(offset..offset.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Splits a GLB container into its JSON and optional BIN chunks.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), MeshError> {
    let bad = |m: &str| parse_error(FORMAT, format!("GLB container: {m}"));
    if bytes.len() < 20 {
        return Err(bad("the file is shorter than a GLB header"));
    }
    let version = u32_at(bytes, 4).ok_or_else(|| bad("truncated header"))?;
    if version != 2 {
        return Err(bad(&format!(
            "version {version} is not supported (only glTF 2)"
        )));
    }
    let length = u32_at(bytes, 8).ok_or_else(|| bad("truncated header"))? as usize;
    if length < 20 || length > bytes.len() {
        return Err(bad(&format!(
            "declared length {length} does not match the file size {}",
            bytes.len()
        )));
    }
    let data = &bytes[..length];
    let mut offset = 12usize;
    let mut json = None;
    let mut bin = None;
    while offset < data.len() {
        let chunk_len = u32_at(data, offset).ok_or_else(|| bad("truncated chunk header"))? as usize;
        let chunk_type = u32_at(data, offset + 4).ok_or_else(|| bad("truncated chunk header"))?;
        let start = offset + 8;
        let end = start
            .checked_add(chunk_len)
            .filter(|&e| e <= data.len())
            .ok_or_else(|| bad("a chunk runs past the end of the file"))?;
        let chunk = &data[start..end];
        match (chunk_type, json.is_some()) {
            (0x4E4F_534A, false) => json = Some(chunk), // "JSON"
            (0x004E_4942, true) if bin.is_none() => bin = Some(chunk), // "BIN\0"
            (0x4E4F_534A, true) => return Err(bad("more than one JSON chunk")),
            (_, false) => return Err(bad("the first chunk is not JSON")),
            _ => {} // unknown chunks must be ignored
        }
        // Chunks are 4-byte aligned.
        offset = end
            .checked_add(3)
            .map(|e| e & !3)
            .ok_or_else(|| bad("chunk length overflow"))?;
    }
    Ok((json.ok_or_else(|| bad("no JSON chunk"))?, bin))
}

fn component_size(t: DataType) -> usize {
    match t {
        DataType::I8 | DataType::U8 => 1,
        DataType::I16 | DataType::U16 => 2,
        DataType::U32 | DataType::F32 => 4,
    }
}

/// Reads one component as f32, normalising integer types when `normalized`.
fn component(bytes: &[u8], t: DataType, normalized: bool) -> f32 {
    let b = |i: usize| bytes.get(i).copied().unwrap_or(0);
    match t {
        DataType::F32 => f32::from_le_bytes([b(0), b(1), b(2), b(3)]),
        DataType::I8 => {
            let v = f32::from(b(0) as i8);
            if normalized { (v / 127.0).max(-1.0) } else { v }
        }
        DataType::U8 => {
            let v = f32::from(b(0));
            if normalized { v / 255.0 } else { v }
        }
        DataType::I16 => {
            let v = f32::from(i16::from_le_bytes([b(0), b(1)]));
            if normalized {
                (v / 32767.0).max(-1.0)
            } else {
                v
            }
        }
        DataType::U16 => {
            let v = f32::from(u16::from_le_bytes([b(0), b(1)]));
            if normalized { v / 65535.0 } else { v }
        }
        DataType::U32 => u32::from_le_bytes([b(0), b(1), b(2), b(3)]) as f32,
    }
}

/// The bytes of every element of `accessor`, bounds-checked: (data, stride, element size).
fn accessor_bytes<'a>(
    accessor: &gltf::Accessor<'_>,
    buffers: &'a [gltf::buffer::Data],
    what: &str,
) -> Result<(&'a [u8], usize, usize), MeshError> {
    let bad = |m: String| parse_error(FORMAT, format!("{what} accessor {}: {m}", accessor.index()));
    if accessor.sparse().is_some() {
        return Err(bad("sparse accessors are not supported".into()));
    }
    let view = accessor
        .view()
        .ok_or_else(|| bad("has no buffer view".into()))?;
    let buffer = buffers
        .get(view.buffer().index())
        .ok_or_else(|| bad("refers to a missing buffer".into()))?;
    let elem = component_size(accessor.data_type()) * accessor.dimensions().multiplicity();
    let stride = view.stride().unwrap_or(elem);
    if stride < elem {
        return Err(bad(format!(
            "byte stride {stride} is smaller than the element size {elem}"
        )));
    }
    let view_end = view
        .offset()
        .checked_add(view.length())
        .filter(|&e| e <= buffer.len());
    let view_end =
        view_end.ok_or_else(|| bad("its buffer view runs past the end of the buffer".into()))?;
    let view_bytes = &buffer[view.offset()..view_end];
    let count = accessor.count();
    if count == 0 {
        return Ok((&[], stride, elem));
    }
    let needed = (count - 1)
        .checked_mul(stride)
        .and_then(|v| v.checked_add(elem))
        .and_then(|v| v.checked_add(accessor.offset()))
        .filter(|&e| e <= view_bytes.len())
        .ok_or_else(|| bad(format!("{count} elements do not fit in the buffer view")))?;
    Ok((&view_bytes[accessor.offset()..needed], stride, elem))
}

/// Reads a float vector accessor with `dims` components per element (accepting `dims`
/// or, for colours, 3 or 4).
fn read_vectors(
    accessor: &gltf::Accessor<'_>,
    buffers: &[gltf::buffer::Data],
    what: &str,
    allowed: &[Dimensions],
) -> Result<Vec<[f32; 4]>, MeshError> {
    if !allowed.contains(&accessor.dimensions()) {
        return Err(parse_error(
            FORMAT,
            format!("{what} accessor has type {:?}", accessor.dimensions()),
        ));
    }
    let (bytes, stride, _) = accessor_bytes(accessor, buffers, what)?;
    let t = accessor.data_type();
    let size = component_size(t);
    let dims = accessor.dimensions().multiplicity();
    let normalized = accessor.normalized();
    let mut out = Vec::with_capacity(accessor.count());
    for i in 0..accessor.count() {
        let mut v = [0.0f32, 0.0, 0.0, 1.0];
        for (k, slot) in v.iter_mut().enumerate().take(dims) {
            let at = i * stride + k * size;
            *slot = component(bytes.get(at..).unwrap_or(&[]), t, normalized);
        }
        out.push(v);
    }
    Ok(out)
}

fn read_indices(
    accessor: &gltf::Accessor<'_>,
    buffers: &[gltf::buffer::Data],
) -> Result<Vec<u32>, MeshError> {
    if accessor.dimensions() != Dimensions::Scalar {
        return Err(parse_error(FORMAT, "the index accessor is not scalar"));
    }
    let t = accessor.data_type();
    let (bytes, stride, size) = accessor_bytes(accessor, buffers, "index")?;
    let read = |i: usize| -> Option<u32> {
        let b = bytes.get(i.checked_mul(stride)?..)?.get(..size)?;
        match t {
            DataType::U8 => Some(u32::from(b[0])),
            DataType::U16 => Some(u32::from(u16::from_le_bytes([b[0], b[1]]))),
            DataType::U32 => Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => None,
        }
    };
    (0..accessor.count())
        .map(|i| {
            read(i).ok_or_else(|| {
                parse_error(
                    FORMAT,
                    format!("index component type {t:?} is not an unsigned integer"),
                )
            })
        })
        .collect()
}

#[derive(Default)]
struct Builder {
    mesh: TriangleMesh,
    uvs: Vec<Vec2>,
    normals: Vec<Vec3>,
    colors: Vec<Vec4>,
    any_uv: bool,
    any_normal: bool,
    any_color: bool,
    warnings: Vec<String>,
}

fn add_primitive(
    b: &mut Builder,
    primitive: &gltf::Primitive<'_>,
    world: &DMat4,
    buffers: &[gltf::buffer::Data],
    options: &LoadOptions,
) -> Result<(), MeshError> {
    if primitive.mode() != gltf::mesh::Mode::Triangles {
        b.warnings.push(format!(
            "a primitive with mode {:?} was skipped (only triangles are read)",
            primitive.mode()
        ));
        return Ok(());
    }
    let Some(pos_accessor) = primitive.get(&Semantic::Positions) else {
        b.warnings
            .push("a primitive without positions was skipped".into());
        return Ok(());
    };
    if pos_accessor.data_type() != DataType::F32 {
        return Err(parse_error(FORMAT, "positions must be 32-bit floats"));
    }
    let positions = read_vectors(&pos_accessor, buffers, "position", &[Dimensions::Vec3])?;
    let base = b.mesh.positions.len();
    check_limit(
        "vertices",
        (base + positions.len()) as u64,
        options.max_vertices.min(u64::from(u32::MAX)),
    )?;
    let local_count = positions.len();
    let indices = match primitive.indices() {
        Some(a) => read_indices(&a, buffers)?,
        None => (0..local_count as u32).collect(),
    };
    if indices.len() % 3 != 0 {
        b.warnings.push(format!(
            "{} trailing index(es) of a triangle list were ignored",
            indices.len() % 3
        ));
    }
    check_limit(
        "triangles",
        (b.mesh.triangles.len() + indices.len() / 3) as u64,
        options.max_triangles,
    )?;
    let m3 = DMat3::from_mat4(*world);
    let normal_matrix = if m3.determinant().abs() > 1e-300 {
        m3.inverse().transpose()
    } else {
        m3
    };
    let mirrored = m3.determinant() < 0.0;
    for p in &positions {
        let w = world.transform_point3(DVec3::new(
            f64::from(p[0]),
            f64::from(p[1]),
            f64::from(p[2]),
        ));
        b.mesh.positions.push(w.as_vec3());
    }
    for tri in indices.chunks_exact(3) {
        let t = b.mesh.triangles.len();
        for &i in tri {
            if i as usize >= local_count {
                return Err(MeshError::IndexOutOfRange {
                    triangle: t,
                    index: u64::from(i),
                    vertex_count: local_count,
                });
            }
        }
        let (a, c1, c2) = (
            tri[0] + base as u32,
            tri[1] + base as u32,
            tri[2] + base as u32,
        );
        b.mesh
            .triangles
            .push(if mirrored { [a, c2, c1] } else { [a, c1, c2] });
    }
    // Attributes: pad with defaults so every primitive contributes `local_count` entries.
    let normals = match primitive.get(&Semantic::Normals) {
        Some(a) => Some(read_vectors(&a, buffers, "normal", &[Dimensions::Vec3])?),
        None => None,
    };
    let uvs = match primitive.get(&Semantic::TexCoords(0)) {
        Some(a) => Some(read_vectors(
            &a,
            buffers,
            "texture coordinate",
            &[Dimensions::Vec2],
        )?),
        None => None,
    };
    let colors = match primitive.get(&Semantic::Colors(0)) {
        Some(a) => Some(read_vectors(
            &a,
            buffers,
            "colour",
            &[Dimensions::Vec3, Dimensions::Vec4],
        )?),
        None => None,
    };
    for k in 0..local_count {
        let n = normals
            .as_ref()
            .and_then(|v| v.get(k))
            .map_or(Vec3::ZERO, |n| {
                (normal_matrix * DVec3::new(f64::from(n[0]), f64::from(n[1]), f64::from(n[2])))
                    .as_vec3()
                    .normalize_or_zero()
            });
        b.normals.push(n);
        b.uvs.push(
            uvs.as_ref()
                .and_then(|v| v.get(k))
                .map_or(Vec2::ZERO, |t| Vec2::new(t[0], 1.0 - t[1])),
        );
        b.colors.push(
            colors
                .as_ref()
                .and_then(|v| v.get(k))
                .map_or(Vec4::ONE, |c| Vec4::from_array(*c)),
        );
    }
    b.any_normal |= normals.is_some();
    b.any_uv |= uvs.is_some();
    b.any_color |= colors.is_some();
    Ok(())
}

/// Parses glTF/GLB bytes (see the module documentation). `base` is the directory of the
/// file for external buffers; `None` allows only embedded buffers.
pub(crate) fn parse_gltf(
    bytes: &[u8],
    base: Option<&Path>,
    options: &LoadOptions,
) -> Result<ParsedMesh, MeshError> {
    let (json_bytes, blob) = if bytes.starts_with(b"glTF") {
        split_glb(bytes)?
    } else {
        (bytes, None)
    };
    let root = gltf::json::Root::from_slice(json_bytes)
        .map_err(|e| parse_error(FORMAT, format!("invalid JSON: {e}")))?;
    let document = gltf::Document::from_json(root)
        .map_err(|e| parse_error(FORMAT, format!("invalid document: {e}")))?;
    let buffers = gltf::import_buffers(&document, base, blob.map(<[u8]>::to_vec))
        .map_err(|e| parse_error(FORMAT, format!("cannot load buffers: {e}")))?;

    let mut b = Builder::default();
    let node_count = document.nodes().len();
    let mut visited = vec![false; node_count];
    let mut stack: Vec<(gltf::Node<'_>, DMat4)> = Vec::new();
    match document
        .default_scene()
        .or_else(|| document.scenes().next())
    {
        Some(scene) => stack.extend(scene.nodes().map(|n| (n, DMat4::IDENTITY))),
        None => {
            let mut is_child = vec![false; node_count];
            for n in document.nodes() {
                for c in n.children() {
                    if let Some(slot) = is_child.get_mut(c.index()) {
                        *slot = true;
                    }
                }
            }
            stack.extend(
                document
                    .nodes()
                    .filter(|n| !is_child[n.index()])
                    .map(|n| (n, DMat4::IDENTITY)),
            );
            if node_count == 0 && document.meshes().len() > 0 {
                b.warnings
                    .push("the file has meshes but no nodes; they are read untransformed".into());
                for mesh in document.meshes() {
                    for primitive in mesh.primitives() {
                        add_primitive(&mut b, &primitive, &DMat4::IDENTITY, &buffers, options)?;
                    }
                }
            }
        }
    }
    stack.reverse();
    while let Some((node, parent)) = stack.pop() {
        let Some(seen) = visited.get_mut(node.index()) else {
            continue;
        };
        if *seen {
            b.warnings.push(format!(
                "node {} is reachable twice (cycle or shared node); visited once",
                node.index()
            ));
            continue;
        }
        *seen = true;
        let local = node.transform().matrix();
        let local = DMat4::from_cols_array_2d(&local.map(|c| c.map(f64::from)));
        let world = parent * local;
        if let Some(mesh) = node.mesh() {
            for primitive in mesh.primitives() {
                add_primitive(&mut b, &primitive, &world, &buffers, options)?;
            }
        }
        let children: Vec<_> = node.children().collect();
        for child in children.into_iter().rev() {
            stack.push((child, world));
        }
    }

    let Builder {
        mut mesh,
        uvs,
        normals,
        colors,
        any_uv,
        any_normal,
        any_color,
        warnings,
    } = b;
    if any_normal {
        if normals.contains(&Vec3::ZERO) {
            let mut computed = vec![Vec3::ZERO; mesh.positions.len()];
            crate::normals::compute_vertex_normals(
                &mesh.positions,
                &mesh.triangles,
                &mut computed,
            )?;
            mesh.normals = Some(
                normals
                    .iter()
                    .zip(computed)
                    .map(|(&n, c)| if n == Vec3::ZERO { c } else { n })
                    .collect(),
            );
        } else {
            mesh.normals = Some(normals);
        }
    }
    mesh.uvs = any_uv.then_some(uvs);
    mesh.colors = any_color.then_some(colors);
    let count = mesh.positions.len();
    Ok(ParsedMesh {
        mesh,
        source_vertex: Vec::new(),
        source_vertex_count: count,
        declared_unit: Some(LengthUnit::Metre),
        warnings,
    })
}
