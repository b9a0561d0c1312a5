//! Process start-up steps that run before the window opens (logging now; locating the
//! ONNX Runtime library will be added here).

/// What start-up found, for the UI to show.
#[derive(Debug, Clone, Default)]
pub struct RuntimeInfo {
    /// Non-fatal problems found during start-up (e.g. a missing optional library).
    pub warnings: Vec<String>,
}

/// Options of [`init`].
#[derive(Debug, Clone)]
pub struct InitOptions {
    /// Default log filter when `RUST_LOG` is not set.
    pub default_log_filter: String,
}

impl Default for InitOptions {
    fn default() -> Self {
        Self {
            default_log_filter:
                "info,wgpu_core=warn,wgpu_hal=warn,naga=warn,eframe=warn,egui_wgpu=warn".to_owned(),
        }
    }
}

/// Initialises logging. Later: find the ONNX Runtime library and report it here.
pub fn init(options: &InitOptions) -> RuntimeInfo {
    let env = env_logger::Env::default().default_filter_or(options.default_log_filter.as_str());
    // A second init (tests) is harmless.
    let _ = env_logger::Builder::from_env(env).try_init();
    RuntimeInfo::default()
}
