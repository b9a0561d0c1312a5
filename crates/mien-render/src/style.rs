//! Per-frame scene style: which layers are visible and how they look.
//!
//! All colours are linear RGB(A) in `0..=1`; the renderer encodes them for the target
//! format (see [`crate::RendererOptions::color_format`]).

use crate::StudioLighting;

/// What to draw and how, passed to every [`crate::Renderer::render`] call.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneStyle {
    pub lighting: StudioLighting,
    /// Draw triangle edges over the primary mesh.
    pub wireframe: bool,
    /// Draw the overlay mesh (if one is set).
    pub show_overlay: bool,
    /// Alpha of the overlay mesh, `0..=1`.
    pub overlay_opacity: f32,
    /// Apply the normal map (if one is set and the primary mesh has UVs).
    pub use_normal_map: bool,
    /// Strength of the normal map: the map's tangent-space slope (xy) is scaled by this
    /// before the normal is renormalised, so `0` is flat (renders exactly as without a map),
    /// `1` the map as authored and `> 1` exaggerates it. Negative or non-finite values count
    /// as `0`.
    pub normal_map_strength: f32,
    /// Colour meshes by their per-vertex scalars (if set) instead of the base colour.
    pub show_scalars: bool,
    /// Clear colour, linear RGBA (alpha is stored as is); the top colour of the gradient
    /// when [`Self::background_bottom`] is set.
    pub background: [f32; 4],
    /// Bottom colour of a vertical background gradient (linear RGBA), drawn by the
    /// renderer as a full-target triangle before the meshes; `None`: a flat clear.
    pub background_bottom: Option<[f32; 4]>,
    /// Albedo of the primary mesh, linear RGB.
    pub base_color: [f32; 3],
}

impl Default for SceneStyle {
    fn default() -> Self {
        Self {
            lighting: StudioLighting::default(),
            wireframe: false,
            show_overlay: true,
            overlay_opacity: 0.45,
            use_normal_map: true,
            normal_map_strength: 1.0,
            show_scalars: true,
            background: [0.018, 0.02, 0.024, 1.0],
            background_bottom: None,
            // Skin-neutral, slightly warm light grey.
            base_color: [0.58, 0.55, 0.52],
        }
    }
}

/// Look of the wireframe layer, set on the renderer with
/// [`crate::Renderer::set_wireframe_style`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireframeStyle {
    /// Line colour, linear RGB.
    pub color: [f32; 3],
    /// Line width in physical pixels (anti-aliased).
    pub width_px: f32,
}

impl Default for WireframeStyle {
    fn default() -> Self {
        Self {
            color: [0.01, 0.012, 0.015],
            width_px: 1.0,
        }
    }
}
