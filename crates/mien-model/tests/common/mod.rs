//! Shared helpers of the mien-model integration tests: fixture paths, temporary bundle
//! copies, manifest edits.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// `crates/mien-model`.
pub fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The repository root.
pub fn repo_root() -> PathBuf {
    crate_dir().join("..").join("..")
}

/// The committed tiny synthetic bundle.
pub fn tiny_bundle() -> PathBuf {
    crate_dir()
        .join("tests")
        .join("fixtures")
        .join("tiny-bundle")
}

/// numpy reference values for the tiny bundle.
pub fn tiny_reference() -> serde_json::Value {
    let path = crate_dir()
        .join("tests")
        .join("fixtures")
        .join("tiny-reference.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

pub fn floats(v: &serde_json::Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

pub fn floats64(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// A fresh copy of the tiny bundle in a temporary folder named after `name`.
pub fn copy_tiny_bundle(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-model-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for entry in std::fs::read_dir(tiny_bundle()).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), dir.join(entry.file_name())).unwrap();
    }
    dir
}

/// Rewrites `dir/manifest.json` through `edit` (as a JSON value).
pub fn edit_manifest(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join("manifest.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// Replaces `from` by `to` in the raw manifest text (for things JSON values cannot hold,
/// such as Python's bare NaN).
pub fn patch_manifest_text(dir: &Path, from: &str, to: &str) {
    let path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{from:?} not in manifest");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
}

pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Decodes `codes` with the bundle's ONNX decoder into `ort` and its native decoder into
/// `native` (both `[3 n]`, mm).
pub fn decode_both(
    b: &mut mien_model::Bundle,
    codes: &mien_model::Codes,
    ort: &mut [f32],
    native: &mut [f32],
) {
    b.decoder_mut()
        .expect("ONNX decoder")
        .decode_into(codes, ort)
        .expect("ONNX decode");
    b.native_mut()
        .expect("native decoder")
        .decode_into(codes, native)
        .expect("native decode");
}

/// `[3 n]` xyz-interleaved coordinates as points.
pub fn points(x: &[f32]) -> Vec<glam::Vec3> {
    x.chunks_exact(3)
        .map(|p| glam::Vec3::new(p[0], p[1], p[2]))
        .collect()
}

/// The whole-mesh checksums of the reference fixtures, float64 sums of the float32
/// values: `(Σ x[k], Σ x[k] · (k + 1) / len)`.
pub fn checksums(x: &[f32]) -> (f64, f64) {
    let sum: f64 = x.iter().map(|&v| v as f64).sum();
    let weighted: f64 = x
        .iter()
        .enumerate()
        .map(|(k, &v)| v as f64 * (k + 1) as f64 / x.len() as f64)
        .sum();
    (sum, weighted)
}
