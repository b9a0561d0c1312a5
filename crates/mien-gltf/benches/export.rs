//! Export of a 9409-vertex face (97 × 97 grid) with 60 local blendshapes to GLB.
//!
//!     cargo bench -p mien-gltf --bench export

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use mien_gltf::{GltfExport, GltfOptions, export_glb};
use std::hint::black_box;

/// The synthetic face of the tests, 97 × 97 vertices.
const SIDE: usize = 97;

fn bench(c: &mut Criterion) {
    let mesh = common::face(SIDE);
    let mut export = GltfExport::new("face", &mesh);
    export.morph_targets = common::local_targets(&mesh, 60, 30.0);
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
