//! CPU mirrors of the uniform blocks of `shaders/mesh.wgsl` (`Frame` and `Slot`).
//!
//! Layout is WGSL's uniform layout: every member is a 16-byte-aligned `vec4`/`mat4x4`
//! (matrices column-major, column vectors), so `#[repr(C)]` arrays of `f32`/`u32` match
//! byte for byte. A unit test checks the sizes against naga's layouter.

use bytemuck::{Pod, Zeroable};

/// Flag bits of [`SlotUniforms::flags`]`[0]`; keep in sync with `FLAG_*` in the shader.
pub(crate) mod flags {
    pub const HAS_UV: u32 = 1;
    pub const HAS_TANGENT: u32 = 2;
    pub const SCALARS: u32 = 4;
    pub const NORMAL_MAP: u32 = 8;
    pub const WIREFRAME: u32 = 16;
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct LightUniform {
    /// xyz: view-space direction toward the light (normalised), w: intensity.
    pub dir_intensity: [f32; 4],
    /// rgb: linear colour, a: specular strength.
    pub color_specular: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct FrameUniforms {
    pub clip_from_world: [[f32; 4]; 4],
    pub view_from_world: [[f32; 4]; 4],
    pub lights: [LightUniform; 3],
    /// rgb: wire colour (linear), a: wire width in pixels.
    pub wire: [f32; 4],
    /// x: ambient, y: 1 if the shader must encode sRGB, z: back-face brightness, w: normal-map
    /// strength (scale of the map's tangent-space xy before normalising; see [`crate::SceneStyle`]).
    pub params: [f32; 4],
    /// Background gradient, linear RGBA: top and bottom of the target.
    pub bg_top: [f32; 4],
    pub bg_bottom: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct SlotUniforms {
    /// rgb: albedo (linear), a: opacity.
    pub color: [f32; 4],
    /// x: scalar min, y: 1 / (max - min), z: offset (t = (s - x)·y + z), w: 0.
    pub scalar_range: [f32; 4],
    /// x: `flags::*` bits, yzw: 0.
    pub flags: [u32; 4],
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wgsl_struct_size(name: &str) -> u32 {
        let module = naga::front::wgsl::parse_str(include_str!("../../../shaders/mesh.wgsl"))
            .expect("mesh.wgsl parses");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        let (handle, _) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("struct {name} in mesh.wgsl"));
        layouter[handle].size
    }

    #[test]
    fn sizes_match_the_shader() {
        assert_eq!(
            wgsl_struct_size("Frame") as usize,
            size_of::<FrameUniforms>()
        );
        assert_eq!(wgsl_struct_size("Slot") as usize, size_of::<SlotUniforms>());
        assert_eq!(
            wgsl_struct_size("Light") as usize,
            size_of::<LightUniform>()
        );
    }
}
