//! Process start-up steps that run before the window opens: logging, and locating and
//! loading the ONNX Runtime library (its failure is reported, never fatal).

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
