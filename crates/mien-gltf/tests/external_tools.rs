//! Checks by independent implementations: the Khronos glTF-Validator (npm, through
//! `tools/gltf-validator/validate.mjs`) and Blender's glTF importer (through
//! `scripts/blender_check_glb.py`).
//!
//! Both tools are installed by `scripts/setup.sh --dev`. A missing tool fails the test
//! with that instruction, unless `MIEN_SKIP_EXTERNAL_TOOLS=1`, where it skips.

mod common;

use std::path::Path;
use std::process::Command;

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

fn tool_works(cmd: &str, arg: &str) -> bool {
    Command::new(cmd)
        .arg(arg)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn khronos_validator_reports_no_errors() {
    let root = common::repo_root();
    let script = root.join("tools/gltf-validator/validate.mjs");
    let installed = root.join("tools/gltf-validator/node_modules/gltf-validator/package.json");
    if (!tool_works("node", "--version") || !installed.exists())
        && common::missing_tool(
            "node or the npm gltf-validator (tools/gltf-validator/node_modules)",
        )
    {
        return;
    }
    let with_tangents = common::face_with_tangents(41);
    let without_tangents = common::face(41);
    let dir = common::scratch("validator");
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
        let out = Command::new("node")
            .arg(&script)
            .arg(&glb)
            .output()
            .expect("run node");
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let report: serde_json::Value = serde_json::from_str(&stdout)
            .unwrap_or_else(|e| panic!("validator output is not JSON ({e}):\n{stdout}\n{stderr}"));
        let issues = &report["issues"];
        let messages = issues["messages"].as_array().cloned().unwrap_or_default();
        eprintln!("{name}: {}", stderr.trim());
        for m in &messages {
            eprintln!(
                "  [severity {}] {} {} {}",
                m["severity"], m["code"], m["pointer"], m["message"]
            );
        }
        assert_eq!(
            issues["numErrors"], 0,
            "{name}: validator errors:\n{stdout}"
        );
        assert!(
            out.status.success(),
            "{name}: validate.mjs exited with {}",
            out.status
        );
        let info = &report["info"];
        assert_eq!(info["hasMorphTargets"], true, "{name}");
        assert_eq!(info["hasTextures"], true, "{name}");
        assert_eq!(info["animationCount"], 1, "{name}");
        assert_eq!(info["totalVertexCount"], mesh.vertex_count(), "{name}");
    }
}

#[test]
fn blender_imports_shape_keys_by_name() {
    if !tool_works("blender", "--version")
        && common::missing_tool("blender (Debian package `blender`)")
    {
        return;
    }
    let root = common::repo_root();
    let mesh = common::face_with_tangents(97);
    let export = full_export(&mesh);
    let dir = common::scratch("blender");
    let glb = dir.join("face.glb");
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
    let expected_path = dir.join("expected.json");
    std::fs::write(
        &expected_path,
        serde_json::to_vec_pretty(&expected).unwrap(),
    )
    .unwrap();
    let report = run_blender(
        &root.join("scripts/blender_check_glb.py"),
        &glb,
        &expected_path,
    );
    assert!(
        report.contains("RESULT: PASS"),
        "Blender check failed:\n{report}"
    );
}

#[test]
fn blender_renames_reserved_and_long_target_names_as_the_check_expects() {
    if !tool_works("blender", "--version")
        && common::missing_tool("blender (Debian package `blender`)")
    {
        return;
    }
    let root = common::repo_root();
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
    let dir = common::scratch("blender-names");
    let glb = dir.join("names.glb");
    write_glb(&glb, &export, &GltfOptions::default()).unwrap();
    let expected = serde_json::json!({
        "vertex_count": mesh.vertex_count(),
        "target_names": ["Basis", long, "sourire_gauche_é", "jawOpen"],
    });
    let expected_path = dir.join("expected.json");
    std::fs::write(&expected_path, serde_json::to_vec(&expected).unwrap()).unwrap();
    let report = run_blender(
        &root.join("scripts/blender_check_glb.py"),
        &glb,
        &expected_path,
    );
    assert!(
        report.contains("RESULT: PASS"),
        "Blender check failed:\n{report}"
    );
    // Blender's own names: "Basis" is reserved, names are cut to 63 bytes.
    assert!(
        report.contains("'Basis', 'Basis.001', 'xxxxxxxx"),
        "{report}"
    );
}

fn run_blender(script: &Path, glb: &Path, expected: &Path) -> String {
    let out = Command::new("blender")
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
        ])
        .arg(script)
        .arg("--")
        .arg(glb)
        .arg(expected)
        .output()
        .expect("run blender");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let report: String = text
        .lines()
        .filter(|l| {
            l.starts_with("check:") || l.starts_with("RESULT") || l.starts_with("blender_check_glb")
        })
        .collect::<Vec<_>>()
        .join("\n");
    eprintln!("{report}");
    assert!(
        out.status.success(),
        "blender exited with {}:\n{text}",
        out.status
    );
    report
}
