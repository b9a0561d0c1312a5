//! A full face (9409 vertices) with 60 blendshapes stays a sane size.

mod common;

use mien_gltf::{GltfExport, GltfOptions, MorphStorage, export_glb};

const MIB: usize = 1024 * 1024;

#[test]
fn local_blendshapes_are_stored_sparse_and_small() {
    let mesh = common::face(97);
    assert_eq!(mesh.vertex_count(), 9409);
    let mut export = GltfExport::new("face", &mesh);
    export.morph_targets = common::local_targets(&mesh, 60, 30.0);
    let auto = export_glb(&export, &GltfOptions::default()).unwrap();
    let dense = export_glb(
        &export,
        &GltfOptions {
            morph_storage: MorphStorage::Dense,
            ..Default::default()
        },
    )
    .unwrap();
    eprintln!(
        "9409 v, 60 local targets: auto {} bytes, dense {} bytes",
        auto.len(),
        dense.len()
    );
    assert!(auto.len() < 3 * MIB, "auto {} bytes", auto.len());
    assert!(
        auto.len() * 3 < dense.len(),
        "sparse storage pays off for local targets"
    );
    // Dense: 60 × 9409 × (12 + 12) bytes of deltas plus the base mesh.
    assert!(dense.len() < 15 * MIB, "dense {} bytes", dense.len());
}

#[test]
fn global_blendshapes_fall_back_to_dense() {
    let mesh = common::face(97);
    let mut export = GltfExport::new("face", &mesh);
    export.morph_targets = common::global_targets(&mesh, 60);
    let glb = export_glb(&export, &GltfOptions::default()).unwrap();
    eprintln!("9409 v, 60 global targets: {} bytes", glb.len());
    // Never worse than dense: 60 × 9409 × 24 = 13.5 MB of deltas.
    assert!(glb.len() < 15 * MIB, "{} bytes", glb.len());
}
