//! `mien-render`: the wgpu renderer of mien.
//!
//! Owns everything that turns a [`mien_mesh::TriangleMesh`] into pixels: the GPU context
//! for headless use ([`GpuContext`]), the orbit camera ([`OrbitCamera`]), the studio
//! light rig ([`StudioLighting`]), the mesh pipeline (two-sided Blinn-Phong shading,
//! tangent-space normal maps, anti-aliased barycentric wireframe, per-vertex scalar
//! heatmaps, a semi-transparent overlay mesh), MSAA render targets ([`RenderTarget`]) and
//! offscreen readback to images ([`read_target_to_image`]).
//!
//! The shaders live in the workspace's top-level `shaders/` folder and are compiled into
//! the crate with `include_str!`.
//!
//! This crate must not depend on egui, eframe, or the application crate: it is used
//! headless by tests, thumbnails and command-line tools, and the app embeds it by
//! rendering into a [`RenderTarget`] and showing its colour texture.
//!
//! Conventions shared by every module:
//! - world units are millimetres, right-handed, +y up, +z out of the face toward the
//!   viewer in the front view;
//! - matrices act on column vectors and are named `b_from_a`, so
//!   `clip_from_world = clip_from_view * view_from_world`;
//! - view space is right-handed with the camera looking down -z; clip space is wgpu's,
//!   with NDC depth in `0..1`;
//! - every colour in the public API is linear RGB(A) unless a function says otherwise.

mod camera;
mod color;
mod colormap;
mod context;
mod error;
mod gpu_mesh;
mod lighting;
mod normal_map;
mod options;
mod pipeline_mesh;
mod readback;
mod renderer;
mod style;
mod target;
mod uniforms;

pub use camera::OrbitCamera;
pub use color::{linear_to_srgb, srgb_to_linear};
pub use colormap::{ScalarRange, colormap, colormap_linear, legend_image};
pub use context::GpuContext;
pub use error::RenderError;
pub use lighting::{Light, StudioLighting};
pub use options::RendererOptions;
pub use readback::read_target_to_image;
pub use renderer::{MeshSlot, NormalMapStatus, Renderer};
pub use style::{SceneStyle, WireframeStyle};
pub use target::RenderTarget;
