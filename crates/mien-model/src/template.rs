//! Reading a bundle's template mesh (`template.obj`) and checking it against the manifest.
//!
//! The template is an OBJ with positions in mm (no unit detection: bundles are mm by
//! definition) and one `vt` per vertex, so vertex `i` of the file is vertex `i` of every
//! decoded mesh (`vertices[3 i .. 3 i + 3]`). Faces with more than three corners are
//! fan-triangulated. UVs are kept when the file has exactly one `vt` per `v` and every
//! face corner uses the same index for both; normals (`vn`) are ignored (the app
//! recomputes them from the decoded positions).
//!
//! This is a small strict reader of its own rather than `mien_mesh`'s general loader on
//! purpose: a general loader may split vertices at UV seams or weld duplicates, which
//! would break the one-to-one correspondence with the decoder output.

use std::path::Path;

use glam::{Vec2, Vec3};
use mien_mesh::TriangleMesh;

use crate::ModelError;
use crate::manifest::TemplateSpec;

/// Reads `path` and checks `vertex_count`, `triangle_count` and the landmarks.
pub(crate) fn load(path: &Path, spec: &TemplateSpec) -> Result<TriangleMesh, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: path.to_path_buf(), source })?;
    let mesh = parse_obj(&text).map_err(|message| ModelError::Template { path: path.to_path_buf(), message })?;
    let fail = |message: String| ModelError::Template { path: path.to_path_buf(), message };
    if mesh.vertex_count() != spec.vertex_count {
        return Err(fail(format!(
            "has {} vertices, manifest.json template.vertex_count says {}",
            mesh.vertex_count(),
            spec.vertex_count
        )));
    }
    if mesh.triangle_count() != spec.triangle_count {
        return Err(fail(format!(
            "has {} triangles, manifest.json template.triangle_count says {}",
            mesh.triangle_count(),
            spec.triangle_count
        )));
    }
    mesh.validate().map_err(|e| fail(e.to_string()))?;
    Ok(mesh)
}

/// Parses OBJ text into a mesh with one vertex per `v` line.
fn parse_obj(text: &str) -> Result<TriangleMesh, String> {
    let mut positions: Vec<Vec3> = Vec::new();
    let mut uvs: Vec<Vec2> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut uv_consistent = true;
    let mut corners: Vec<(u32, Option<u32>)> = Vec::with_capacity(8);
    for (line_no, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut words = line.split_whitespace();
        let Some(tag) = words.next() else { continue };
        let at = |what: &str| format!("line {}: {what}", line_no + 1);
        match tag {
            "v" => {
                let xyz = floats(&mut words, 3).ok_or_else(|| at("expected `v x y z`"))?;
                positions.push(Vec3::new(xyz[0], xyz[1], xyz[2]));
            }
            "vt" => {
                let uv = floats(&mut words, 2).ok_or_else(|| at("expected `vt u v`"))?;
                uvs.push(Vec2::new(uv[0], uv[1]));
            }
            "f" => {
                corners.clear();
                for w in words {
                    let mut parts = w.split('/');
                    let v = index(parts.next(), positions.len()).ok_or_else(|| at(&format!("bad vertex reference {w:?}")))?;
                    let t = match parts.next() {
                        Some(s) if !s.is_empty() => {
                            Some(index(Some(s), uvs.len()).ok_or_else(|| at(&format!("bad vt reference {w:?}")))?)
                        }
                        _ => None,
                    };
                    corners.push((v, t));
                }
                if corners.len() < 3 {
                    return Err(at("a face needs at least 3 corners"));
                }
                for &(v, t) in &corners {
                    if t != Some(v) {
                        uv_consistent = false;
                    }
                }
                for k in 1..corners.len() - 1 {
                    triangles.push([corners[0].0, corners[k].0, corners[k + 1].0]);
                }
            }
            _ => {}
        }
    }
    if positions.is_empty() || triangles.is_empty() {
        return Err("no vertices or no faces".into());
    }
    let uvs = (uv_consistent && uvs.len() == positions.len()).then_some(uvs);
    Ok(TriangleMesh { positions, triangles, uvs, ..Default::default() })
}

fn floats<'a>(words: &mut impl Iterator<Item = &'a str>, n: usize) -> Option<Vec<f32>> {
    let v: Vec<f32> = words.take(n).map(|w| w.parse::<f32>()).collect::<Result<_, _>>().ok()?;
    (v.len() == n && v.iter().all(|x| x.is_finite())).then_some(v)
}

/// A 1-based (or negative, relative) OBJ index into a list of `len` items, as 0-based.
fn index(word: Option<&str>, len: usize) -> Option<u32> {
    let i: i64 = word?.parse().ok()?;
    let zero_based = if i > 0 { i - 1 } else { len as i64 + i };
    (0..len as i64).contains(&zero_based).then_some(zero_based as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_quads_negative_indices_and_uvs() {
        let m = parse_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\nf -4/-4 -3/-3 -2/-2\n").unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
        assert_eq!(m.uvs.as_ref().map(Vec::len), Some(4));
    }

    #[test]
    fn rejects_out_of_range_and_garbage() {
        assert!(parse_obj("v 0 0 0\nv 1 0 0\nf 1 2 3\n").is_err());
        assert!(parse_obj("v 0 0 zero\n").is_err());
        assert!(parse_obj("").is_err());
    }
}
