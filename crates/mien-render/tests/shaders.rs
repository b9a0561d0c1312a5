//! Every `.wgsl` file in the workspace's `shaders/` folder must parse and validate with
//! naga (the same front end wgpu uses), so no shader can slip in unchecked.

use std::path::Path;

#[test]
fn every_shader_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders");
    let mut checked = Vec::new();
    let mut failures = Vec::new();
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for path in entries {
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let source = std::fs::read_to_string(&path).expect("read shader");
        let name = path.display().to_string();
        match naga::front::wgsl::parse_str(&source) {
            Err(e) => failures.push(format!(
                "{name}: parse error:\n{}",
                e.emit_to_string(&source)
            )),
            Ok(module) => {
                let mut validator = naga::valid::Validator::new(
                    naga::valid::ValidationFlags::all(),
                    naga::valid::Capabilities::default(),
                );
                if let Err(e) = validator.validate(&module) {
                    failures.push(format!(
                        "{name}: validation error:\n{}",
                        e.emit_to_string(&source)
                    ));
                }
            }
        }
        checked.push(name);
    }
    assert!(
        !checked.is_empty(),
        "no .wgsl files found in {}",
        dir.display()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    eprintln!(
        "validated {} shader(s): {}",
        checked.len(),
        checked.join(", ")
    );
}

#[test]
fn mesh_shader_has_the_entry_points_the_pipelines_use() {
    let source = include_str!("../../../shaders/mesh.wgsl");
    let module = naga::front::wgsl::parse_str(source).expect("parse");
    let names: Vec<_> = module
        .entry_points
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    assert!(
        names.contains(&"vs_main") && names.contains(&"fs_main"),
        "{names:?}"
    );
}
