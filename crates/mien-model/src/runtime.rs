//! Finding and loading the ONNX Runtime shared library (ort's `load-dynamic`), once per
//! process, and the session options every graph is opened with.
//!
//! mien ships no ONNX Runtime in the binary: `scripts/setup.sh` unpacks
//! `libonnxruntime.so.1.31.1` from the PyPI wheel `onnxruntime==1.31.1` into the
//! git-ignored `third_party/onnxruntime/lib/`. [`init_onnx_runtime`] finds it without the
//! user setting variables, in this order:
//!
//! 1. `ORT_DYLIB_PATH`, if set (then nothing else is tried);
//! 2. next to the executable: `<exe_dir>/<lib>`, `<exe_dir>/../lib/<lib>`;
//! 3. walking up from the executable's folder, from `CARGO_MANIFEST_DIR` (set by cargo
//!    for `cargo run/test/bench`) and from the current directory, the first
//!    `third_party/onnxruntime/lib/<lib>`, then a development venv's copy
//!    (`.venv/lib/python3*/site-packages/onnxruntime/capi/<lib>`);
//! 4. last, the same above the source tree this crate was compiled from (its
//!    `CARGO_MANIFEST_DIR` at build time): a binary installed with
//!    `cargo install --path crates/mien-app` and run from anywhere still finds the
//!    checkout's `third_party/onnxruntime/lib/`.
//!
//! The result (success or failure) is cached for the life of the process: ort can load
//! one library and build one environment per process.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;

use crate::ModelError;

/// ONNX Runtime version the project pins (the PyPI wheel the setup script unpacks).
pub const ONNX_RUNTIME_VERSION: &str = "1.31.1";

/// File name of the ONNX Runtime library on this platform.
#[cfg(target_os = "linux")]
pub const ONNX_RUNTIME_LIBRARY: &str = "libonnxruntime.so.1.31.1";
/// File name of the ONNX Runtime library on this platform.
#[cfg(target_os = "macos")]
pub const ONNX_RUNTIME_LIBRARY: &str = "libonnxruntime.1.31.1.dylib";
/// File name of the ONNX Runtime library on this platform.
#[cfg(target_os = "windows")]
pub const ONNX_RUNTIME_LIBRARY: &str = "onnxruntime.dll";
/// File name of the ONNX Runtime library on this platform.
#[cfg(not(any(target_os = "linux", target_os = "macos", target_os = "windows")))]
pub const ONNX_RUNTIME_LIBRARY: &str = "libonnxruntime.so.1.31.1";

/// Options for the ONNX Runtime sessions of a bundle's graphs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionOptions {
    /// Threads inside one operator (`0` = ONNX Runtime's default, one per core).
    /// The default `1` is the fastest for batch-1 decoding on a loaded desktop: the
    /// decoder is one matrix-vector product and thread wake-ups cost more than they save.
    pub intra_threads: usize,
    /// Graph optimizations; [`GraphOptimizationLevel::All`] by default.
    pub optimization_level: OptimizationLevel,
}

/// How much ONNX Runtime may rewrite a graph when loading it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OptimizationLevel {
    Disabled,
    Basic,
    Extended,
    All,
}

impl Default for SessionOptions {
    fn default() -> Self {
        SessionOptions {
            intra_threads: 1,
            optimization_level: OptimizationLevel::All,
        }
    }
}

struct Runtime {
    library: PathBuf,
    environment: Environment,
}

static RUNTIME: OnceLock<Result<Runtime, String>> = OnceLock::new();

/// Finds and loads the ONNX Runtime library (once per process) and returns its path.
///
/// The error lists every place that was searched and how to fix it.
pub fn init_onnx_runtime() -> Result<PathBuf, ModelError> {
    runtime().map(|r| r.library.clone())
}

fn runtime() -> Result<&'static Runtime, ModelError> {
    RUNTIME
        .get_or_init(load)
        .as_ref()
        .map_err(|m| ModelError::Runtime(m.clone()))
}

fn load() -> Result<Runtime, String> {
    let library = find_library()?;
    let builder = ort::init_from(&library).map_err(|e| {
        format!(
            "cannot load ONNX Runtime from {}: {e}. mien needs ONNX Runtime {ONNX_RUNTIME_VERSION}; \
             run `scripts/setup.sh` from the repository root to install it",
            library.display()
        )
    })?;
    let environment = builder.with_name("mien").build().map_err(|e| {
        format!(
            "cannot create the ONNX Runtime environment ({}): {e}",
            library.display()
        )
    })?;
    Ok(Runtime {
        library,
        environment,
    })
}

fn find_library() -> Result<PathBuf, String> {
    if let Some(path) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        let path = PathBuf::from(path);
        return if path.is_file() {
            Ok(path)
        } else {
            Err(format!(
                "ORT_DYLIB_PATH is set to {}, but there is no file there. Unset it to let mien \
                 search by itself, or run `scripts/setup.sh` from the repository root and point it \
                 at third_party/onnxruntime/lib/{ONNX_RUNTIME_LIBRARY}",
                path.display()
            ))
        };
    }
    let exe_dir = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf));
    let manifest_dir = std::env::var_os("CARGO_MANIFEST_DIR").map(PathBuf::from);
    let current_dir = std::env::current_dir().ok();
    let mut candidates = candidate_paths(
        exe_dir.as_deref(),
        manifest_dir.as_deref(),
        current_dir.as_deref(),
    );
    for c in candidate_paths(None, Some(Path::new(SOURCE_DIR)), None) {
        if !candidates.contains(&c) {
            candidates.push(c);
        }
    }
    if let Some(found) = candidates.iter().find(|p| p.is_file()) {
        return Ok(found.clone());
    }
    let mut message = format!(
        "ONNX Runtime {ONNX_RUNTIME_VERSION} ({ONNX_RUNTIME_LIBRARY}) was not found. Looked in:\n"
    );
    for c in &candidates {
        message.push_str(&format!("  - {}\n", c.display()));
    }
    message.push_str(
        "Fix: run `scripts/setup.sh` from the repository root (it unpacks the library from the \
         onnxruntime==1.31.1 wheel into third_party/onnxruntime/lib/), or set ORT_DYLIB_PATH to \
         the library file.",
    );
    Err(message)
}

/// This crate's folder at build time (the fallback root of the search).
const SOURCE_DIR: &str = env!("CARGO_MANIFEST_DIR");

/// Every place [`init_onnx_runtime`] looks from these roots, in order (without
/// `ORT_DYLIB_PATH`; the build-time source tree is searched after them).
fn candidate_paths(
    exe_dir: Option<&Path>,
    manifest_dir: Option<&Path>,
    current_dir: Option<&Path>,
) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = Vec::new();
    let mut push = |p: PathBuf| {
        if !out.contains(&p) {
            out.push(p);
        }
    };
    if let Some(dir) = exe_dir {
        push(dir.join(ONNX_RUNTIME_LIBRARY));
        push(dir.join("..").join("lib").join(ONNX_RUNTIME_LIBRARY));
    }
    let roots: Vec<&Path> = [exe_dir, manifest_dir, current_dir]
        .into_iter()
        .flatten()
        .collect();
    for root in &roots {
        for dir in root.ancestors() {
            push(
                dir.join("third_party")
                    .join("onnxruntime")
                    .join("lib")
                    .join(ONNX_RUNTIME_LIBRARY),
            );
        }
    }
    for root in &roots {
        for dir in root.ancestors() {
            for venv_lib in venv_library_paths(dir) {
                push(venv_lib);
            }
        }
    }
    out
}

/// `<dir>/.venv/lib/python3*/site-packages/onnxruntime/capi/<lib>` for each python folder.
fn venv_library_paths(dir: &Path) -> Vec<PathBuf> {
    let lib = dir.join(".venv").join("lib");
    let Ok(entries) = std::fs::read_dir(&lib) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("python3"))
        .map(|e| {
            e.path()
                .join("site-packages")
                .join("onnxruntime")
                .join("capi")
                .join(ONNX_RUNTIME_LIBRARY)
        })
        .collect();
    found.sort();
    found
}

/// Opens one graph file as an ONNX Runtime session (loading the library first, see
/// [`init_onnx_runtime`]). Public so that other crates running their own graphs (e.g.
/// mien-photo's face detector) share this library search and these options.
///
/// A file that ONNX Runtime cannot parse gives [`ModelError::InvalidOnnx`] naming it.
pub fn open_session(path: &Path, options: &SessionOptions) -> Result<Session, ModelError> {
    let runtime = runtime()?;
    let level = match options.optimization_level {
        OptimizationLevel::Disabled => GraphOptimizationLevel::Disable,
        OptimizationLevel::Basic => GraphOptimizationLevel::Level1,
        OptimizationLevel::Extended => GraphOptimizationLevel::Level2,
        OptimizationLevel::All => GraphOptimizationLevel::All,
    };
    let setup = |e: String| ModelError::InvalidOnnx {
        path: path.to_path_buf(),
        message: format!("cannot configure the ONNX Runtime session: {e}"),
    };
    let mut builder = Session::builder(&runtime.environment)
        .map_err(|e| setup(e.to_string()))?
        .with_optimization_level(level)
        .map_err(|e| setup(e.to_string()))?
        .with_intra_threads(options.intra_threads)
        .map_err(|e| setup(e.to_string()))?;
    builder
        .commit_from_file(path)
        .map_err(|e| ModelError::InvalidOnnx {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_walk_up_to_third_party() {
        let c = candidate_paths(
            Some(Path::new("/r/target/debug/deps")),
            Some(Path::new("/r/crates/m")),
            None,
        );
        assert_eq!(
            c[0],
            Path::new("/r/target/debug/deps").join(ONNX_RUNTIME_LIBRARY)
        );
        assert!(
            c.contains(&PathBuf::from("/r/third_party/onnxruntime/lib").join(ONNX_RUNTIME_LIBRARY))
        );
        assert!(c.contains(
            &PathBuf::from("/r/crates/m/third_party/onnxruntime/lib").join(ONNX_RUNTIME_LIBRARY)
        ));
        let unique: std::collections::HashSet<_> = c.iter().collect();
        assert_eq!(unique.len(), c.len());
    }

    #[test]
    fn the_build_time_source_tree_is_searched() {
        let c = candidate_paths(None, Some(Path::new(SOURCE_DIR)), None);
        // crates/mien-model → the checkout's third_party/.
        let checkout = Path::new(SOURCE_DIR).ancestors().nth(2).map(|d| {
            d.join("third_party/onnxruntime/lib")
                .join(ONNX_RUNTIME_LIBRARY)
        });
        assert!(checkout.is_some_and(|p| c.contains(&p)), "{c:?}");
    }
}
