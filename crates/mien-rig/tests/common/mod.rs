//! Shared helpers of the mien-rig tests: the shipped bundles, scratch folders, and the
//! external tools (Khronos glTF validator, Blender) with mien-gltf's policy: a missing
//! tool fails the test unless `MIEN_SKIP_EXTERNAL_TOOLS=1`, where it skips.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("repo root")
}

/// Every bundle folder under `assets/models/` (those with a `manifest.json`), sorted.
pub fn bundles() -> Vec<PathBuf> {
    let dir = repo_root().join("assets/models");
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|it| {
            it.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.join("manifest.json").is_file())
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    if out.is_empty() {
        println!("SKIPPED: no bundle under {}", dir.display());
    }
    out
}

/// A fresh scratch folder, unique per call.
pub fn scratch(name: &str) -> PathBuf {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("mien-rig-{name}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// `true` when the caller should skip (see the module doc); panics otherwise.
pub fn missing_tool(what: &str) -> bool {
    if std::env::var("MIEN_SKIP_EXTERNAL_TOOLS").as_deref() == Ok("1") {
        eprintln!("SKIPPED: {what} is not installed (MIEN_SKIP_EXTERNAL_TOOLS=1)");
        return true;
    }
    panic!(
        "{what} is not installed: run `scripts/setup.sh --dev` (or set MIEN_SKIP_EXTERNAL_TOOLS=1 to skip this test)"
    );
}

fn tool_works(cmd: &str, arg: &str) -> bool {
    Command::new(cmd)
        .arg(arg)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// Runs the Khronos validator (`tools/gltf-validator/validate.mjs`) on `glb` and returns
/// its JSON report, or `None` when the tool is missing and skipping is allowed.
pub fn khronos_report(glb: &Path) -> Option<serde_json::Value> {
    let root = repo_root();
    let installed = root.join("tools/gltf-validator/node_modules/gltf-validator/package.json");
    if (!tool_works("node", "--version") || !installed.exists())
        && missing_tool("node or the npm gltf-validator (tools/gltf-validator/node_modules)")
    {
        return None;
    }
    let out = Command::new("node")
        .arg(root.join("tools/gltf-validator/validate.mjs"))
        .arg(glb)
        .output()
        .expect("run node");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap_or_else(|e| {
        panic!(
            "validator output is not JSON ({e}):\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    for m in report["issues"]["messages"]
        .as_array()
        .into_iter()
        .flatten()
    {
        eprintln!(
            "  [severity {}] {} {} {}",
            m["severity"], m["code"], m["pointer"], m["message"]
        );
    }
    Some(report)
}

/// Imports `glb` into Blender headless through `scripts/blender_check_glb.py` with the
/// expectation `expected`; returns the report lines, or `None` when skipping.
pub fn blender_check(glb: &Path, expected: &serde_json::Value) -> Option<String> {
    if !tool_works("blender", "--version") && missing_tool("blender (Debian package `blender`)") {
        return None;
    }
    let expected_path = glb.with_extension("expected.json");
    std::fs::write(&expected_path, serde_json::to_vec_pretty(expected).unwrap()).unwrap();
    let out = Command::new("blender")
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
        ])
        .arg(repo_root().join("scripts/blender_check_glb.py"))
        .arg("--")
        .arg(glb)
        .arg(&expected_path)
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
    Some(report)
}
