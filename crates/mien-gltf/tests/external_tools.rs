//! Checks by independent implementations: the Khronos glTF-Validator (npm, through
//! `tools/gltf-validator/validate.mjs`) and Blender's glTF importer (through
//! `scripts/blender_check_glb.py`).
//!
//! Both tools are installed by `scripts/setup.sh --dev`. A missing tool fails the test
//! with that instruction, unless `MIEN_SKIP_EXTERNAL_TOOLS=1`, where it skips.

mod common;

use mien_gltf::{GltfExport, GltfOptions, write_glb};
use mien_mesh::TriangleMesh;

/// The full-featured export: normal map, tangents, 12 local targets, one global target,
/// a 3-key animation.
fn full_export(mesh: &TriangleMesh) -> GltfExport<'_> {
    let mut export = GltfExport::new("mien_face", mesh);
    export.morph_targets = common::local_targets(mesh, 12, 35.0);
    export.morph_targets.extend(common::global_targets(mesh, 1));
    export.normal_map = Some(common::normal_map_png());
    export.base_color = [0.85, 0.68, 0.58, 1.0];
    export.animation = Some(common::animation(export.morph_targets.len()));
    export
}

#[test]
fn khronos_validator_reports_no_errors() {
    if mien_tests::khronos_validator().is_none() {
        return;
    }
    let with_tangents = common::face_with_tangents(41);
    let without_tangents = common::face(41);
    let dir = mien_tests::scratch!("validator");
    let variants = [
        ("full.glb", &with_tangents, GltfOptions::default()),
        (
            "dense.glb",
            &with_tangents,
            GltfOptions {
                morph_storage: mien_gltf::MorphStorage::Dense,
                ..Default::default()
            },
        ),
        (
            "sparse.glb",
            &with_tangents,
            GltfOptions {
                morph_storage: mien_gltf::MorphStorage::Sparse,
                ..Default::default()
            },
        ),
        ("mikktspace.glb", &without_tangents, GltfOptions::default()),
    ];
    for (name, mesh, options) in variants {
        let glb = dir.join(name);
        write_glb(&glb, &full_export(mesh), &options).unwrap();
        // Panics on any validator error or a failed run.
        let Some(report) = mien_tests::khronos_report(&glb) else {
            return;
        };
        let info = &report["info"];
        assert_eq!(info["hasMorphTargets"], true, "{name}");
        assert_eq!(info["hasTextures"], true, "{name}");
        assert_eq!(info["animationCount"], 1, "{name}");
        assert_eq!(info["totalVertexCount"], mesh.vertex_count(), "{name}");
    }
}

#[test]
fn blender_imports_shape_keys_by_name() {
    let mesh = common::face_with_tangents(97);
    let export = full_export(&mesh);
    let glb = mien_tests::scratch!("blender").join("face.glb");
    write_glb(&glb, &export, &GltfOptions::default()).unwrap();
    let b = mesh.bounds().unwrap();
    let size_m = (b.max - b.min) * 0.001;
    let expected = serde_json::json!({
        "vertex_count": mesh.vertex_count(),
        "target_names": export.morph_targets.iter().map(|t| t.name.as_str()).collect::<Vec<_>>(),
        "dimensions_m": [size_m.x, size_m.y, size_m.z],
        "normal_map": true,
        "animated_targets": export.morph_targets.len(),
    });
    // Panics unless Blender imports it and the check passes.
    mien_tests::blender_check(&glb, &expected);
}

#[test]
fn blender_renames_reserved_and_long_target_names_as_the_check_expects() {
    let mesh = common::face(9);
    let mut export = GltfExport::new("names", &mesh);
    export.morph_targets = common::local_targets(&mesh, 4, 40.0);
    let long = "x".repeat(70);
    for (target, name) in
        export
            .morph_targets
            .iter_mut()
            .zip(["Basis", long.as_str(), "sourire_gauche_é", "jawOpen"])
    {
        target.name = name.to_owned();
    }
    let glb = mien_tests::scratch!("blender-names").join("names.glb");
    write_glb(&glb, &export, &GltfOptions::default()).unwrap();
    let expected = serde_json::json!({
        "vertex_count": mesh.vertex_count(),
        "target_names": ["Basis", long, "sourire_gauche_é", "jawOpen"],
    });
    let Some(report) = mien_tests::blender_check(&glb, &expected) else {
        return;
    };
    // Blender's own names: "Basis" is reserved, names are cut to 63 bytes.
    assert!(
        report.contains("'Basis', 'Basis.001', 'xxxxxxxx"),
        "{report}"
    );
}
