//! Shared fixtures of the mien-gltf tests and bench: a synthetic face (a UV-mapped
//! ellipsoid cap on a grid), local and global blendshapes, a small PNG normal map and a
//! weight animation. (Scratch folders and the external tools are `mien_tests`'.)
#![allow(dead_code)]

use glam::{Vec2, Vec3, Vec4};
use mien_gltf::{MorphTarget, NormalMap, WeightAnimation};
use mien_mesh::TriangleMesh;

/// A `side × side` grid face, about 160 × 220 × 90 mm, with UVs (bottom-left origin).
pub fn face(side: usize) -> TriangleMesh {
    let mut positions = Vec::with_capacity(side * side);
    let mut uvs = Vec::with_capacity(side * side);
    for j in 0..side {
        for i in 0..side {
            let (u, v) = (i as f32 / (side - 1) as f32, j as f32 / (side - 1) as f32);
            let (x, y) = (u * 160.0 - 80.0, v * 220.0 - 110.0);
            let z = 90.0
                * (1.0 - (x / 100.0).powi(2) - (y / 140.0).powi(2))
                    .max(0.0)
                    .sqrt();
            positions.push(Vec3::new(x, y, z));
            uvs.push(Vec2::new(u, v));
        }
    }
    let mut triangles = Vec::new();
    for j in 0..side - 1 {
        for i in 0..side - 1 {
            let a = (j * side + i) as u32;
            let (b, c, d) = (a + 1, a + side as u32 + 1, a + side as u32);
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    TriangleMesh {
        positions,
        triangles,
        uvs: Some(uvs),
        ..Default::default()
    }
}

/// `face` with tangents along +u (x), handedness +1, as MikkTSpace gives for this grid.
pub fn face_with_tangents(side: usize) -> TriangleMesh {
    let mut mesh = face(side);
    mesh.tangents = Some(vec![Vec4::new(1.0, 0.0, 0.0, 1.0); mesh.positions.len()]);
    mesh
}

/// `count` blendshapes, each a smooth bump of radius `radius_mm` around a different
/// vertex (vertices outside it are exactly unchanged).
pub fn local_targets(mesh: &TriangleMesh, count: usize, radius_mm: f32) -> Vec<MorphTarget> {
    (0..count)
        .map(|k| {
            let centre = mesh.positions[(k * 7919 + 13) % mesh.positions.len()];
            let positions = mesh
                .positions
                .iter()
                .map(|&p| {
                    let d = (p - centre).length();
                    if d < radius_mm {
                        p + Vec3::new(0.3, 0.5, 3.0) * (1.0 - d / radius_mm)
                    } else {
                        p
                    }
                })
                .collect();
            MorphTarget {
                name: format!("shape_{k:02}"),
                positions,
            }
        })
        .collect()
}

/// Blendshapes that move every vertex (worst case for size: all dense).
pub fn global_targets(mesh: &TriangleMesh, count: usize) -> Vec<MorphTarget> {
    (0..count)
        .map(|k| {
            let s = 1.0 + 0.01 * (k as f32 + 1.0);
            let positions = mesh
                .positions
                .iter()
                .map(|&p| p * s + Vec3::splat(0.1))
                .collect();
            MorphTarget {
                name: format!("global_{k:02}"),
                positions,
            }
        })
        .collect()
}

/// A 64 × 64 tangent-space normal map PNG (a gentle ripple around the flat normal).
pub fn normal_map_png() -> NormalMap {
    let img = image::RgbImage::from_fn(64, 64, |x, y| {
        let nx = 0.2 * ((x as f32) * 0.3).sin();
        let ny = 0.2 * ((y as f32) * 0.3).cos();
        let nz = (1.0 - nx * nx - ny * ny).sqrt();
        let enc = |c: f32| ((c * 0.5 + 0.5) * 255.0).round() as u8;
        image::Rgb([enc(nx), enc(ny), enc(nz)])
    });
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .expect("encode png");
    NormalMap::from_png(png)
}

/// Three keys ramping the targets in turn over one second.
pub fn animation(targets: usize) -> WeightAnimation {
    let times_s = vec![0.0, 0.5, 1.0];
    let weights = (0..3)
        .map(|k| {
            (0..targets)
                .map(|t| if t % 3 == k { 1.0 } else { 0.0 })
                .collect()
        })
        .collect();
    WeightAnimation {
        name: "demo".into(),
        times_s,
        weights,
    }
}
