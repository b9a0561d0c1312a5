//! Typed errors of the renderer.
//!
//! Every fallible public function returns [`RenderError`]; nothing in this crate panics
//! on bad input (wgpu validation errors are programming errors and still go to wgpu's
//! uncaptured-error handler).

/// Everything that can go wrong while setting up the GPU, uploading data or reading back.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No GPU adapter (Vulkan, Metal, DX12) was found, not even a software one; on Linux
    /// install Mesa lavapipe (`mesa-vulkan-drivers`). wgpu's reasons are logged at `warn`.
    #[error(
        "no GPU adapter found (Vulkan, Metal or DX12); on Linux install Mesa lavapipe (package mesa-vulkan-drivers), or choose a backend with WGPU_BACKEND"
    )]
    NoAdapter,
    /// The adapter refused to create a device.
    #[error("cannot create a GPU device: {0}")]
    RequestDevice(#[from] wgpu::RequestDeviceError),
    /// The device lacks a capability the mesh pipeline needs.
    #[error("the GPU device is not supported: {0}")]
    Unsupported(String),
    /// A per-vertex array does not match the vertex count of the mesh in that slot.
    #[error("{what} has {got} entries but the mesh in this slot has {expected} vertices")]
    VertexCountMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// The update needs a mesh in the slot, but the slot is empty.
    #[error("no mesh is set in the {0:?} slot")]
    EmptySlot(crate::MeshSlot),
    /// The mesh failed validation.
    #[error("invalid mesh: {0}")]
    InvalidMesh(#[from] mien_mesh::MeshError),
    /// A buffer would exceed the device's storage-buffer binding limit.
    #[error("the mesh is too large for this GPU: {what} needs {bytes} bytes, the limit is {limit}")]
    MeshTooLarge {
        what: &'static str,
        bytes: u64,
        limit: u64,
    },
    /// A normal-map image is unusable (zero size or larger than the texture limit).
    #[error("invalid normal map: {0}")]
    InvalidNormalMap(String),
    /// The target was created with options that do not match the renderer's pipelines
    /// (another colour format, or a sample count the renderer has no pipelines for).
    #[error(
        "render target has format {target_format:?} ×{target_samples}, but the renderer was built for {renderer_format:?} with sample counts {renderer_samples:?}"
    )]
    TargetMismatch {
        target_format: wgpu::TextureFormat,
        target_samples: u32,
        renderer_format: wgpu::TextureFormat,
        /// Sample counts with pipelines: the renderer's own, then 1.
        renderer_samples: Vec<u32>,
    },
    /// Reading the target back to the CPU failed.
    #[error("readback failed: {0}")]
    Readback(String),
    /// The GPU reported an error (out of memory, lost device, validation).
    #[error("GPU error: {0}")]
    Gpu(String),
}
