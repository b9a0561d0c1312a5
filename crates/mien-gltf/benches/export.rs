//! Export of a 9409-vertex face (97 × 97 grid) with 60 local blendshapes to GLB.
//!
//!     cargo bench -p mien-gltf --bench export

use criterion::{Criterion, criterion_group, criterion_main};
use glam::{Vec2, Vec3};
use mien_gltf::{GltfExport, GltfOptions, MorphTarget, export_glb};
use mien_mesh::TriangleMesh;
use std::hint::black_box;

const SIDE: usize = 97;

fn face() -> TriangleMesh {
    let mut positions = Vec::with_capacity(SIDE * SIDE);
    let mut uvs = Vec::with_capacity(SIDE * SIDE);
    for j in 0..SIDE {
        for i in 0..SIDE {
            let (u, v) = (i as f32 / (SIDE - 1) as f32, j as f32 / (SIDE - 1) as f32);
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
    for j in 0..SIDE - 1 {
        for i in 0..SIDE - 1 {
            let a = (j * SIDE + i) as u32;
            let (b, c, d) = (a + 1, a + SIDE as u32 + 1, a + SIDE as u32);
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

fn targets(mesh: &TriangleMesh, count: usize) -> Vec<MorphTarget> {
    (0..count)
        .map(|k| {
            let centre = mesh.positions[(k * 7919) % mesh.positions.len()];
            let positions = mesh
                .positions
                .iter()
                .map(|&p| {
                    let d = (p - centre).length();
                    if d < 30.0 {
                        p + Vec3::new(0.0, 0.5, 3.0) * (1.0 - d / 30.0)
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

fn bench(c: &mut Criterion) {
    let mesh = face();
    let mut export = GltfExport::new("face", &mesh);
    export.morph_targets = targets(&mesh, 60);
    let options = GltfOptions::default();
    let size = export_glb(&export, &options).map(|g| g.len()).unwrap_or(0);
    eprintln!(
        "GLB size: {size} bytes ({} vertices, 60 targets)",
        mesh.vertex_count()
    );
    c.bench_function("export_glb 9409 v, 60 targets", |b| {
        b.iter(|| export_glb(black_box(&export), black_box(&options)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
