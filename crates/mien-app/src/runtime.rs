//! Process start-up steps that run before the window opens: the process environment
//! ([`prepare_process`]), logging, and locating and loading the ONNX Runtime library
//! (its failure is reported, never fatal; where it is searched: `mien_model::runtime`,
//! which ends with the source tree the binary was built from, so that a binary from
//! `cargo install --path crates/mien-app` finds `third_party/onnxruntime/lib/`).

/// The first thing `main` does, while the process has one thread: when
/// `XDG_RUNTIME_DIR` is unset (or not an absolute path, which libwayland-client also
/// refuses), points it at a private folder, `$TMPDIR/mien-runtime-<uid>` (mode 0700,
/// owned by this user; nothing is changed when that folder cannot be made so).
///
/// Without it every start printed "error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment." four times, even on X11: Mesa's Vulkan device-select layer
/// (`VK_LAYER_MESA_device_select`) calls `wl_display_connect(NULL)` to find the
/// compositor's GPU whenever the instance has the Wayland surface extension, and
/// libwayland-client prints that line when it finds no runtime folder. With the private
/// folder the connection fails quietly (there is no Wayland socket in it) and nothing
/// else changes: winit only tries Wayland when `WAYLAND_DISPLAY` is set.
pub fn prepare_process() {
    #[cfg(target_os = "linux")]
    if let Some(dir) = private_runtime_dir() {
        // SAFETY: called first in `main`, before any other thread exists, so nothing
        // reads the environment at the same time.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", dir) };
    }
}

/// The folder [`prepare_process`] sets `XDG_RUNTIME_DIR` to, or `None` when the
/// variable is already usable or no private folder can be had.
#[cfg(target_os = "linux")]
pub fn private_runtime_dir() -> Option<std::path::PathBuf> {
    use std::os::unix::fs::{DirBuilderExt as _, MetadataExt as _};
    let current = std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_default();
    if std::path::Path::new(&current).is_absolute() {
        return None;
    }
    // The owner of /proc/self is this process's effective user.
    let uid = std::fs::metadata("/proc/self").ok()?.uid();
    let dir = std::env::temp_dir().join(format!("mien-runtime-{uid}"));
    // Fails harmlessly when it exists; checked below either way.
    let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
    let meta = std::fs::symlink_metadata(&dir).ok()?;
    (meta.is_dir() && meta.uid() == uid && meta.mode() & 0o077 == 0).then_some(dir)
}

/// What start-up found, for the UI to show.
#[derive(Debug, Clone, Default)]
pub struct RuntimeInfo {
    /// Non-fatal problems found during start-up (e.g. a missing optional library).
    pub warnings: Vec<String>,
    /// Errors to show in the UI (e.g. ONNX Runtime could not be loaded).
    pub errors: Vec<String>,
    /// The ONNX Runtime library that was loaded, if any.
    pub onnx_runtime: Option<std::path::PathBuf>,
}

/// Options of [`init`].
#[derive(Debug, Clone)]
pub struct InitOptions {
    /// Default log filter when `RUST_LOG` is not set.
    pub default_log_filter: String,
    /// Load ONNX Runtime (default true).
    pub onnx_runtime: bool,
}

impl Default for InitOptions {
    fn default() -> Self {
        Self {
            default_log_filter:
                "info,wgpu_core=warn,wgpu_hal=warn,naga=warn,eframe=warn,egui_wgpu=warn".to_owned(),
            onnx_runtime: true,
        }
    }
}

/// Initialises logging and loads ONNX Runtime (once per process). A missing library is
/// reported in [`RuntimeInfo::errors`]; models then decode natively where they can.
pub fn init(options: &InitOptions) -> RuntimeInfo {
    let env = env_logger::Env::default().default_filter_or(options.default_log_filter.as_str());
    // A second init (tests) is harmless.
    let _ = env_logger::Builder::from_env(env).try_init();
    let mut info = RuntimeInfo::default();
    if options.onnx_runtime {
        match mien_model::runtime::init_onnx_runtime() {
            Ok(path) => {
                log::info!("ONNX Runtime loaded from {}", path.display());
                info.onnx_runtime = Some(path);
            }
            Err(e) => {
                let message = format!("ONNX Runtime is not available: {e}");
                log::error!("{message}");
                info.errors.push(message);
            }
        }
    }
    info
}
