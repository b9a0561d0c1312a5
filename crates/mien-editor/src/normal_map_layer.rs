//! A per-face normal-map layer: a tangent-space normal map in the model template's UV
//! (a photo's detail baked by `mien-photo`, issue 26), with the name of where it came
//! from. The renderer draws it on the face (`Renderer::set_normal_map` with
//! [`UvNormalMap::to_rgba8`]), the rig GLB carries it as the material's `normalTexture`,
//! and sessions store it as its 16-bit PNG (see [`crate::session`]).
//!
//! A layer is immutable and shared (`Arc`): commands, undo steps and sessions hold the
//! same layer. Its 16-bit PNG and that PNG's base64 are encoded at most once
//! ([`NormalMapLayer::png16`], [`NormalMapLayer::png16_base64`]) and kept, so autosave
//! does not re-encode the map after every edit; the photo job encodes
//! it on its own thread, and a layer read from a session keeps the bytes it was read from.
//!
//! Must not depend on egui or the GPU.

use std::sync::{Arc, OnceLock};

use mien_photo::{PhotoError, UvNormalMap};

/// A face's normal map with its origin ("photo.jpg").
pub struct NormalMapLayer {
    /// What the map is ("portrait.jpg").
    pub name: String,
    pub map: Arc<UvNormalMap>,
    /// The map as a 16-bit RGB PNG, once encoded (or as read).
    png16: OnceLock<Arc<[u8]>>,
    /// That PNG in base64 (sessions), once encoded.
    base64: OnceLock<Arc<str>>,
}

impl NormalMapLayer {
    pub fn new(name: String, map: Arc<UvNormalMap>) -> Self {
        Self {
            name,
            map,
            png16: OnceLock::new(),
            base64: OnceLock::new(),
        }
    }

    /// A layer read from PNG bytes (8- or 16-bit RGB(A)); the bytes are kept when they
    /// are a 16-bit RGB PNG, so saving the layer again writes them as they were.
    pub fn from_png(name: String, png: &[u8]) -> Result<Self, PhotoError> {
        let map = UvNormalMap::from_png(png, &name)?;
        let layer = Self::new(name, Arc::new(map));
        if is_png16_rgb(png) {
            let _ = layer.png16.set(png.into());
        }
        Ok(layer)
    }

    /// The map as a 16-bit RGB PNG (encoded on the first call, then kept).
    pub fn png16(&self) -> Result<Arc<[u8]>, PhotoError> {
        if let Some(bytes) = self.png16.get() {
            return Ok(Arc::clone(bytes));
        }
        let bytes: Arc<[u8]> = self.map.to_png16()?.into();
        Ok(Arc::clone(self.png16.get_or_init(|| bytes)))
    }

    /// [`Self::png16`] in base64 (standard alphabet, padded), as sessions store it
    /// (encoded on the first call, then kept: autosave writes it after every edit).
    pub fn png16_base64(&self) -> Result<Arc<str>, PhotoError> {
        if let Some(text) = self.base64.get() {
            return Ok(Arc::clone(text));
        }
        let text: Arc<str> = base64::encode(&*self.png16()?).into();
        Ok(Arc::clone(self.base64.get_or_init(|| text)))
    }

    /// Fraction of the texels that carry photo detail.
    pub fn coverage(&self) -> f32 {
        self.map.coverage()
    }

    /// (width, height) of the map, texels.
    pub fn size(&self) -> (u32, u32) {
        (self.map.width, self.map.height)
    }
}

/// Whether `png` is a PNG whose IHDR says RGB, 16 bits per channel.
fn is_png16_rgb(png: &[u8]) -> bool {
    // Signature (8) + chunk length (4) + "IHDR" (4) + width (4) + height (4), then the bit
    // depth and the colour type (2: RGB).
    png.len() > 25
        && png.starts_with(b"\x89PNG\r\n\x1a\n")
        && &png[12..16] == b"IHDR"
        && png[24] == 16
        && png[25] == 2
}

impl Clone for NormalMapLayer {
    fn clone(&self) -> Self {
        let png16 = OnceLock::new();
        if let Some(bytes) = self.png16.get() {
            let _ = png16.set(Arc::clone(bytes));
        }
        let base64 = OnceLock::new();
        if let Some(text) = self.base64.get() {
            let _ = base64.set(Arc::clone(text));
        }
        Self {
            name: self.name.clone(),
            map: Arc::clone(&self.map),
            png16,
            base64,
        }
    }
}

/// Layers are equal when they have the same name and the same map (the same shared map,
/// or equal texels).
impl PartialEq for NormalMapLayer {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name && (Arc::ptr_eq(&self.map, &other.map) || *self.map == *other.map)
    }
}

/// Names and sizes only (a map has millions of values).
impl std::fmt::Debug for NormalMapLayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NormalMapLayer")
            .field("name", &self.name)
            .field("width", &self.map.width)
            .field("height", &self.map.height)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bumpy(width: u32, height: u32) -> UvNormalMap {
        let mut map = UvNormalMap::flat(width, height);
        for (i, c) in map.rgb16.chunks_exact_mut(3).enumerate() {
            if i % 3 == 0 {
                c[0] = 40_000;
                c[1] = 20_000;
                map.covered[i] = true;
            }
        }
        map
    }

    #[test]
    fn png16_round_trips_and_is_kept() {
        let layer = NormalMapLayer::new("photo.jpg".into(), Arc::new(bumpy(8, 4)));
        let png = layer.png16().expect("encodes");
        assert!(is_png16_rgb(&png), "a 16-bit PNG");
        assert!(
            Arc::ptr_eq(&png, &layer.png16().expect("kept")),
            "encoded once"
        );
        let back = NormalMapLayer::from_png("photo.jpg".into(), &png).expect("decodes");
        assert_eq!(back, layer);
        assert_eq!(back.size(), (8, 4));
        assert!((back.coverage() - layer.coverage()).abs() < 1e-6);
        assert!(
            Arc::ptr_eq(&png, &back.clone().png16().expect("kept"))
                || *png == *back.png16().expect("kept")
        );
    }

    #[test]
    fn eight_bit_pngs_are_read_and_corrupt_ones_refused() {
        let layer = NormalMapLayer::new("a".into(), Arc::new(bumpy(4, 4)));
        let png8 = layer.map.to_png8().expect("8-bit");
        assert!(!is_png16_rgb(&png8));
        let back = NormalMapLayer::from_png("a".into(), &png8).expect("8-bit reads");
        assert_eq!(back.size(), (4, 4));
        assert!(NormalMapLayer::from_png("a".into(), b"not a png").is_err());
        assert!(NormalMapLayer::from_png("a".into(), &png8[..png8.len() / 2]).is_err());
    }

    #[test]
    fn equality_compares_names_and_texels() {
        let map = Arc::new(bumpy(4, 4));
        let a = NormalMapLayer::new("a".into(), Arc::clone(&map));
        assert_eq!(a, NormalMapLayer::new("a".into(), Arc::new(bumpy(4, 4))));
        assert_ne!(a, NormalMapLayer::new("b".into(), map));
        assert_ne!(
            a,
            NormalMapLayer::new("a".into(), Arc::new(UvNormalMap::flat(4, 4)))
        );
    }
}
