//! Finding the MediaPipe model files (`face_detection_short_range.onnx`,
//! `face_landmark.onnx`) that `scripts/setup.sh` converts into `third_party/mediapipe/`.
//!
//! Search order, like mien-model's ONNX Runtime search:
//!
//! 1. `MIEN_MEDIAPIPE_DIR`, if set (then nothing else is tried);
//! 2. walking up from the executable's folder, from `CARGO_MANIFEST_DIR` (set by cargo
//!    for `cargo run/test`) and from the current directory, the first
//!    `third_party/mediapipe/` holding both files;
//! 3. last, the same above the source tree this crate was compiled from.

use std::path::{Path, PathBuf};

use crate::PhotoError;

/// File name of the converted BlazeFace short-range detector.
pub const DETECTOR_FILE: &str = "face_detection_short_range.onnx";
/// File name of the converted 468-point face landmark model.
pub const LANDMARK_FILE: &str = "face_landmark.onnx";
/// Environment variable naming the folder of both files.
pub const MEDIAPIPE_DIR_VAR: &str = "MIEN_MEDIAPIPE_DIR";

/// The two model files, both present.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelPaths {
    pub detector: PathBuf,
    pub landmarks: PathBuf,
}

impl ModelPaths {
    /// Both files in `dir`, or [`PhotoError::ModelMissing`] naming the first absent one.
    pub fn in_dir(dir: &Path) -> Result<ModelPaths, PhotoError> {
        let paths = ModelPaths {
            detector: dir.join(DETECTOR_FILE),
            landmarks: dir.join(LANDMARK_FILE),
        };
        for p in [&paths.detector, &paths.landmarks] {
            if !p.is_file() {
                return Err(PhotoError::ModelMissing {
                    path: p.clone(),
                    hint: setup_hint(),
                });
            }
        }
        Ok(paths)
    }
}

fn setup_hint() -> String {
    format!(
        "Run `scripts/setup.sh` from the repository root (it converts Google MediaPipe \
         0.10.14's face models into third_party/mediapipe/), or set {MEDIAPIPE_DIR_VAR} to \
         a folder holding {DETECTOR_FILE} and {LANDMARK_FILE}"
    )
}

/// This crate's folder at build time (the fallback root of the search).
const SOURCE_DIR: &str = env!("CARGO_MANIFEST_DIR");

/// Finds the model folder (see the module documentation).
pub fn find_models() -> Result<ModelPaths, PhotoError> {
    if let Some(dir) = std::env::var_os(MEDIAPIPE_DIR_VAR).filter(|p| !p.is_empty()) {
        return ModelPaths::in_dir(Path::new(&dir));
    }
    let exe_dir = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf));
    let manifest_dir = std::env::var_os("CARGO_MANIFEST_DIR").map(PathBuf::from);
    let current_dir = std::env::current_dir().ok();
    let roots: Vec<PathBuf> = [
        exe_dir,
        manifest_dir,
        current_dir,
        Some(PathBuf::from(SOURCE_DIR)),
    ]
    .into_iter()
    .flatten()
    .collect();
    let candidates = candidate_dirs(&roots);
    for dir in &candidates {
        if let Ok(paths) = ModelPaths::in_dir(dir) {
            return Ok(paths);
        }
    }
    let expected = candidates
        .iter()
        .find(|d| d.parent().is_some_and(Path::is_dir))
        .or(candidates.first())
        .map(|d| d.join(LANDMARK_FILE))
        .unwrap_or_else(|| PathBuf::from("third_party/mediapipe").join(LANDMARK_FILE));
    let mut hint = setup_hint();
    hint.push_str(". Looked in:");
    for c in &candidates {
        hint.push_str(&format!("\n  - {}", c.display()));
    }
    Err(PhotoError::ModelMissing {
        path: expected,
        hint,
    })
}

/// `<ancestor>/third_party/mediapipe` for every ancestor of every root, in order, once.
fn candidate_dirs(roots: &[PathBuf]) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = Vec::new();
    for root in roots {
        for dir in root.ancestors() {
            let c = dir.join("third_party").join("mediapipe");
            if !out.contains(&c) {
                out.push(c);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_walk_up() {
        let c = candidate_dirs(&[PathBuf::from("/r/crates/p"), PathBuf::from("/r")]);
        assert_eq!(c[0], PathBuf::from("/r/crates/p/third_party/mediapipe"));
        assert!(c.contains(&PathBuf::from("/r/third_party/mediapipe")));
        let unique: std::collections::HashSet<_> = c.iter().collect();
        assert_eq!(unique.len(), c.len());
    }

    #[test]
    fn missing_dir_names_the_file_and_setup() {
        let err = ModelPaths::in_dir(Path::new("/nonexistent/mp")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("face_detection_short_range.onnx"), "{msg}");
        assert!(msg.contains("scripts/setup.sh"), "{msg}");
    }
}
