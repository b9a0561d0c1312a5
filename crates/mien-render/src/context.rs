//! Headless GPU context: instance → adapter → device, without a window.
//!
//! Used by tests, thumbnails and command-line tools; the app gets its device from eframe
//! instead. Backends default to the primary ones (Vulkan, Metal, DX12) because the mesh
//! pipeline pulls vertices from storage buffers, which GL often cannot do in vertex
//! shaders; `WGPU_BACKEND` overrides, `WGPU_ADAPTER_NAME` picks an adapter by name.

use crate::RenderError;

/// A device and queue with the adapter's description.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter_info", &self.adapter_info)
            .finish_non_exhaustive()
    }
}

impl GpuContext {
    /// Creates a device on the best available adapter, falling back to a software
    /// adapter (e.g. lavapipe). Limits are wgpu's defaults, except the buffer-size limits,
    /// which are raised to the adapter's so large scans fit.
    pub fn new_headless() -> Result<Self, RenderError> {
        pollster::block_on(Self::new_headless_async())
    }

    async fn new_headless_async() -> Result<Self, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::PRIMARY;
        let instance = wgpu::Instance::new(desc.with_env());

        let adapter = match instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface: None,
                apply_limit_buckets: false,
            })
            .await
        {
            Ok(a) => a,
            Err(first) => instance
                .request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::LowPower,
                    force_fallback_adapter: true,
                    compatible_surface: None,
                    apply_limit_buckets: false,
                })
                .await
                .map_err(|second| {
                    log::warn!("no GPU adapter: {first}; software fallback: {second}");
                    RenderError::NoAdapter
                })?,
        };

        let adapter_limits = adapter.limits();
        let required_limits = wgpu::Limits {
            max_storage_buffer_binding_size: adapter_limits.max_storage_buffer_binding_size,
            max_buffer_size: adapter_limits.max_buffer_size,
            ..wgpu::Limits::default()
        }
        .using_resolution(adapter_limits.clone())
        .using_alignment(adapter_limits.clone());

        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("mien-render headless device"),
                required_features: wgpu::Features::empty(),
                required_limits,
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await?;

        Ok(Self {
            device,
            queue,
            adapter_info: adapter.get_info(),
        })
    }
}
