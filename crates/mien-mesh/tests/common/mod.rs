//! Shared helpers of the mien-mesh integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use glam::{Mat4, Vec3};
use mien_mesh::TriangleMesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A fresh, empty temporary directory for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien_mesh_test_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `shared/data/...` next to the repository, if present.
pub fn shared_data(relative: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(relative);
    p.exists().then_some(p)
}

/// An irregular mesh: the face-like surface with jittered vertices and randomly flipped
/// diagonals, so it has many obtuse triangles.
pub fn irregular_mesh(resolution: u32, seed: u64) -> TriangleMesh {
    let mut mesh = mien_mesh::procedural::face_like(resolution);
    let mut r = rng(seed);
    let side = resolution + 1;
    let spacing = 150.0 / resolution as f32;
    for (i, p) in mesh.positions.iter_mut().enumerate() {
        let (x, y) = (i as u32 % side, i as u32 / side);
        if x > 0 && y > 0 && x < resolution && y < resolution {
            p.x += r.random_range(-0.3..0.3) * spacing;
            p.y += r.random_range(-0.3..0.3) * spacing;
            p.z += r.random_range(-0.2..0.2) * spacing;
        }
    }
    // Re-triangulate every quad with a random diagonal.
    mesh.triangles.clear();
    for j in 0..resolution {
        for i in 0..resolution {
            let a = j * side + i;
            let (b, c, d) = (a + 1, a + side + 1, a + side);
            if r.random_bool(0.5) {
                mesh.triangles.extend_from_slice(&[[a, b, c], [a, c, d]]);
            } else {
                mesh.triangles.extend_from_slice(&[[a, b, d], [b, c, d]]);
            }
        }
    }
    mesh.recompute_normals().unwrap();
    mesh
}

/// A planar `side × side` grid (spacing 5 mm) with interior vertices jittered by up to
/// 0.2 spacing and random diagonals: irregular, with obtuse triangles, never folded.
pub fn planar_irregular_grid(side: u32, seed: u64) -> TriangleMesh {
    let mut r = rng(seed);
    let spacing = 5.0;
    let mut mesh = TriangleMesh::default();
    for j in 0..side {
        for i in 0..side {
            let interior = i > 0 && j > 0 && i + 1 < side && j + 1 < side;
            let (dx, dy) = if interior {
                (r.random_range(-0.2..0.2), r.random_range(-0.2..0.2))
            } else {
                (0.0, 0.0)
            };
            mesh.positions.push(Vec3::new(
                (i as f32 + dx) * spacing,
                (j as f32 + dy) * spacing,
                0.0,
            ));
        }
    }
    for j in 0..side - 1 {
        for i in 0..side - 1 {
            let a = j * side + i;
            let (b, c, d) = (a + 1, a + side + 1, a + side);
            if r.random_bool(0.5) {
                mesh.triangles.extend_from_slice(&[[a, b, c], [a, c, d]]);
            } else {
                mesh.triangles.extend_from_slice(&[[a, b, d], [b, c, d]]);
            }
        }
    }
    mesh
}

fn pad4(v: &mut Vec<u8>, fill: u8) {
    while !v.len().is_multiple_of(4) {
        v.push(fill);
    }
}

/// A minimal glTF writer: one mesh with one triangle primitive (positions, and normals /
/// TEXCOORD_0 / COLOR_0 / u32 indices when present), one node with `node_matrix`.
/// Positions are written as given (glTF metres); UV v is flipped to glTF's top-left
/// origin. Returns (JSON text, binary buffer).
pub fn gltf_parts(
    mesh: &TriangleMesh,
    node_matrix: Mat4,
    buffer_uri: Option<&str>,
) -> (String, Vec<u8>) {
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut attributes = Vec::new();
    let mut push = |bin: &mut Vec<u8>,
                    data: Vec<u8>,
                    count: usize,
                    ty: &str,
                    component: u32,
                    extra: String,
                    target: u32| {
        let offset = bin.len();
        bin.extend_from_slice(&data);
        pad4(bin, 0);
        views.push(format!(
            r#"{{"buffer":0,"byteOffset":{offset},"byteLength":{},"target":{target}}}"#,
            data.len()
        ));
        accessors.push(format!(
            r#"{{"bufferView":{},"componentType":{component},"count":{count},"type":"{ty}"{extra}}}"#,
            views.len() - 1
        ));
        accessors.len() - 1
    };
    let floats = |v: &[f32]| v.iter().flat_map(|f| f.to_le_bytes()).collect::<Vec<u8>>();
    let n = mesh.positions.len();
    let b = mesh.bounds().unwrap();
    let pos: Vec<f32> = mesh.positions.iter().flat_map(|p| p.to_array()).collect();
    let extra = format!(
        r#","min":[{},{},{}],"max":[{},{},{}]"#,
        b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z
    );
    let a = push(&mut bin, floats(&pos), n, "VEC3", 5126, extra, 34962);
    attributes.push(format!(r#""POSITION":{a}"#));
    if let Some(normals) = &mesh.normals {
        let v: Vec<f32> = normals.iter().flat_map(|p| p.to_array()).collect();
        let a = push(&mut bin, floats(&v), n, "VEC3", 5126, String::new(), 34962);
        attributes.push(format!(r#""NORMAL":{a}"#));
    }
    if let Some(uvs) = &mesh.uvs {
        let v: Vec<f32> = uvs.iter().flat_map(|t| [t.x, 1.0 - t.y]).collect();
        let a = push(&mut bin, floats(&v), n, "VEC2", 5126, String::new(), 34962);
        attributes.push(format!(r#""TEXCOORD_0":{a}"#));
    }
    if let Some(colors) = &mesh.colors {
        let v: Vec<f32> = colors.iter().flat_map(|c| c.to_array()).collect();
        let a = push(&mut bin, floats(&v), n, "VEC4", 5126, String::new(), 34962);
        attributes.push(format!(r#""COLOR_0":{a}"#));
    }
    let idx: Vec<u8> = mesh
        .triangles
        .iter()
        .flatten()
        .flat_map(|i| i.to_le_bytes())
        .collect();
    let ia = push(
        &mut bin,
        idx,
        mesh.triangles.len() * 3,
        "SCALAR",
        5125,
        String::new(),
        34963,
    );
    let matrix = node_matrix
        .to_cols_array()
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let uri = buffer_uri
        .map(|u| format!(r#","uri":"{u}""#))
        .unwrap_or_default();
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0,"matrix":[{matrix}]}}],"meshes":[{{"primitives":[{{"attributes":{{{}}},"indices":{ia},"mode":4}}]}}],"buffers":[{{"byteLength":{}{uri}}}],"bufferViews":[{}],"accessors":[{}]}}"#,
        attributes.join(","),
        bin.len(),
        views.join(","),
        accessors.join(",")
    );
    (json, bin)
}

/// A GLB container of `mesh` (see [`gltf_parts`]).
pub fn write_glb(mesh: &TriangleMesh, node_matrix: Mat4) -> Vec<u8> {
    let (json, bin) = gltf_parts(mesh, node_matrix, None);
    let mut json = json.into_bytes();
    pad4(&mut json, b' ');
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// A small mesh with every attribute, colours on a 1/255 grid (exact through uchar PLY).
pub fn small_mesh_with_attributes() -> TriangleMesh {
    let mut m = mien_mesh::procedural::face_like(6);
    let n = m.positions.len();
    m.colors = Some(
        (0..n)
            .map(|i| {
                glam::Vec4::new(
                    (i % 256) as f32 / 255.0,
                    0.5 * 255.0_f32.recip() * 2.0,
                    1.0,
                    1.0,
                )
            })
            .collect(),
    );
    m
}

pub fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0, f32::max)
}
