//! The studio light rig: three directional lights and an ambient term.
//!
//! Light directions are in **view space** (right-handed, camera looking down -z, +y up,
//! +x right), point from the surface toward the light, and need not be normalised. The
//! rig therefore moves with the camera: the face is always lit from the same screen-side
//! however it is orbited. Colours are linear RGB.

use glam::Vec3;

/// One directional light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// View-space direction from the surface toward the light.
    pub direction: Vec3,
    /// Linear RGB colour.
    pub color: [f32; 3],
    /// Multiplier of the colour (diffuse and specular).
    pub intensity: f32,
    /// Blinn-Phong specular strength (0 = matte).
    pub specular: f32,
}

impl Light {
    /// A light that contributes nothing.
    pub const OFF: Light = Light {
        direction: Vec3::Z,
        color: [1.0, 1.0, 1.0],
        intensity: 0.0,
        specular: 0.0,
    };
}

/// Key, fill and rim lights plus ambient, as in a portrait studio.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StudioLighting {
    pub key: Light,
    pub fill: Light,
    pub rim: Light,
    /// Ambient fraction of the base colour, added everywhere (keeps shadows readable).
    pub ambient: f32,
}

impl Default for StudioLighting {
    /// Classic three-point rig: a warm key high on the viewer's left (~45° side, ~35°
    /// up), a cooler, weaker fill low on the right, and a rim light from behind and above
    /// that outlines the silhouette.
    fn default() -> Self {
        Self {
            key: Light {
                direction: Vec3::new(-0.6, 0.55, 0.6),
                color: [1.0, 0.97, 0.92],
                intensity: 0.9,
                specular: 0.25,
            },
            fill: Light {
                direction: Vec3::new(0.7, 0.0, 0.7),
                color: [0.85, 0.9, 1.0],
                intensity: 0.35,
                specular: 0.05,
            },
            rim: Light {
                direction: Vec3::new(0.4, 0.6, -0.7),
                color: [1.0, 1.0, 1.0],
                intensity: 0.6,
                specular: 0.3,
            },
            ambient: 0.15,
        }
    }
}

impl StudioLighting {
    /// The three lights in shader order (key, fill, rim).
    pub(crate) fn lights(&self) -> [Light; 3] {
        [self.key, self.fill, self.rim]
    }
}
