//! Face slots of the open model: every slot holds one complete latent code (all factors
//! of the manifest), the set of locked factors, and the mesh entry that shows it.
//!
//! Nothing here knows the factor names of a particular model: factors are addressed by
//! the names the manifest gives them (`identity`, `expression`, `viseme`, `noise`, …).
//! Locked factors are left untouched by randomize, presets, transfer and interpolation
//! (see [`crate::transfer`] and [`crate::interpolation`]).
//!
//! Must not depend on egui, the GPU or the model worker.

use std::collections::BTreeSet;
use std::sync::Arc;

use std::path::PathBuf;

use mien_model::{CodeSpace, Codes, Preset, RandomOptions};

use crate::detail_layer::DetailLayer;
use crate::document::{MeshEntry, next_entry_id};
use crate::normal_map_layer::NormalMapLayer;

/// What the UI needs to know about an open model.
#[derive(Debug, Clone)]
pub struct ModelInfo {
    /// Model id (manifest `id`); sessions and code files name the model by it.
    pub id: String,
    /// Manifest `display_name` (or the id).
    pub display_name: String,
    /// Manifest `kind` ("multilinear_autoencoder", "gan", …).
    pub kind: String,
    /// Bundle folder name.
    pub name: String,
    pub dir: PathBuf,
    pub space: Arc<CodeSpace>,
    /// Manifest `component_names` of each factor of `space`, in order (`None` where the
    /// factor has none); may be empty when no factor has names.
    pub component_names: Vec<Option<Vec<String>>>,
    pub presets: Vec<Preset>,
    /// Which decoder evaluates the model ("ONNX Runtime" or "native multilinear").
    pub backend: String,
    pub vertex_count: usize,
}

impl ModelInfo {
    /// `component_names` of a manifest's factors, in order, as [`ModelInfo`] holds them.
    pub fn component_names_of(manifest: &mien_model::Manifest) -> Vec<Option<Vec<String>>> {
        manifest
            .factors
            .iter()
            .map(|f| f.component_names.clone())
            .collect()
    }

    /// The manifest's name of component `index` of factor `factor` (an index into
    /// `space.factors()`), if it names them.
    pub fn component_name(&self, factor: usize, index: usize) -> Option<&str> {
        self.component_names
            .get(factor)?
            .as_ref()?
            .get(index)
            .map(String::as_str)
    }
}

/// Number of face slots the editor shows.
pub const FACE_COUNT: usize = 2;

/// Display name of face slot `index` ("A", "B", …).
pub fn face_label(index: usize) -> String {
    match u8::try_from(index) {
        Ok(i) if i < 26 => char::from(b'A' + i).to_string(),
        _ => format!("#{}", index + 1),
    }
}

/// How the face slots are laid out in the viewport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum FaceLayout {
    /// Two viewports next to each other with a shared camera.
    #[default]
    SideBySide,
    /// Face B drawn semi-transparently over face A.
    Overlay,
    /// Only the active face.
    Single,
}

impl FaceLayout {
    pub const ALL: [FaceLayout; 3] = [
        FaceLayout::SideBySide,
        FaceLayout::Overlay,
        FaceLayout::Single,
    ];

    pub fn label(self) -> &'static str {
        match self {
            FaceLayout::SideBySide => "Side by side",
            FaceLayout::Overlay => "Overlay",
            FaceLayout::Single => "Active face only",
        }
    }

    /// Name used in session files.
    pub fn key(self) -> &'static str {
        match self {
            FaceLayout::SideBySide => "side_by_side",
            FaceLayout::Overlay => "overlay",
            FaceLayout::Single => "single",
        }
    }

    pub fn from_key(key: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.key() == key)
    }
}

/// One face slot.
#[derive(Debug, Clone)]
pub struct Face {
    pub codes: Codes,
    /// Names of the locked factors.
    pub locked: BTreeSet<String>,
    /// The template mesh entry that shows this face (positions are updated in place).
    pub entry: Arc<MeshEntry>,
    /// Scan detail added along the normals after every decode (a registered scan's
    /// refinement), if any.
    pub detail: Option<Arc<DetailLayer>>,
    /// Tangent-space normal map in the template's UV (a photo's detail), drawn on the
    /// face and exported with it, if any.
    pub normal_map: Option<Arc<NormalMapLayer>>,
}

impl Face {
    pub fn is_locked(&self, factor: &str) -> bool {
        self.locked.contains(factor)
    }
}

/// A code kept with "Store code" as an interpolation end point (saved in sessions).
#[derive(Debug, Clone, PartialEq)]
pub struct StoredCode {
    pub name: String,
    pub codes: Codes,
}

/// The codes, locks and layout of all slots and the stored codes: what a session file
/// stores and what [`crate::commands::Command::RestoreFaces`] puts back.
#[derive(Debug, Clone, PartialEq)]
pub struct FacesState {
    pub codes: Vec<Codes>,
    pub locked: Vec<BTreeSet<String>>,
    pub active: usize,
    pub stored: Vec<StoredCode>,
    /// The detail layer of each slot.
    pub details: Vec<Option<Arc<DetailLayer>>>,
    /// The normal-map layer of each slot.
    pub normal_maps: Vec<Option<Arc<NormalMapLayer>>>,
}

/// The open learned model and its face slots.
#[derive(Debug, Clone)]
pub struct ModelState {
    pub info: Arc<ModelInfo>,
    pub faces: Vec<Face>,
    /// The slot the Model panel edits.
    pub active: usize,
    /// Codes kept as interpolation end points, oldest first.
    pub stored: Vec<StoredCode>,
}

impl ModelState {
    /// A model with [`FACE_COUNT`] slots, all at `codes`; slot 0 is shown by `entry`
    /// (the other slots get copies of it with their own ids).
    pub fn new(info: Arc<ModelInfo>, codes: Codes, entry: Arc<MeshEntry>) -> Self {
        let faces = (0..FACE_COUNT)
            .map(|i| Face {
                codes: codes.clone(),
                locked: BTreeSet::new(),
                detail: None,
                normal_map: None,
                entry: if i == 0 {
                    Arc::clone(&entry)
                } else {
                    Arc::new(MeshEntry {
                        id: next_entry_id(),
                        name: format!("{} ({})", entry.name, face_label(i)),
                        ..(*entry).clone()
                    })
                },
            })
            .collect();
        Self {
            info,
            faces,
            active: 0,
            stored: Vec::new(),
        }
    }

    /// The code space of the model (the factors of its manifest).
    pub fn codes_space(&self) -> &Arc<mien_model::CodeSpace> {
        &self.info.space
    }

    pub fn active_face(&self) -> &Face {
        &self.faces[self.active.min(self.faces.len() - 1)]
    }

    /// Codes of the active slot.
    pub fn active_codes(&self) -> &Codes {
        &self.active_face().codes
    }

    pub fn face(&self, index: usize) -> Option<&Face> {
        self.faces.get(index)
    }

    /// Id of the entry that shows slot 0 (the document's primary mesh in model mode).
    pub fn entry_id(&self) -> u64 {
        self.faces[0].entry.id
    }

    /// The slot whose entry has id `entry_id`.
    pub fn face_of_entry(&self, entry_id: u64) -> Option<usize> {
        self.faces.iter().position(|f| f.entry.id == entry_id)
    }

    pub fn state(&self) -> FacesState {
        FacesState {
            codes: self.faces.iter().map(|f| f.codes.clone()).collect(),
            locked: self.faces.iter().map(|f| f.locked.clone()).collect(),
            active: self.active,
            stored: self.stored.clone(),
            details: self.faces.iter().map(|f| f.detail.clone()).collect(),
            normal_maps: self.faces.iter().map(|f| f.normal_map.clone()).collect(),
        }
    }
}

/// Randomizes the unlocked factors of `codes` (all of them when `factor` is `None`, else
/// only that one) from the prior. Returns the names of the factors that changed.
pub fn randomize_unlocked(
    codes: &mut Codes,
    locked: &BTreeSet<String>,
    factor: Option<&str>,
    options: &RandomOptions,
) -> anyhow::Result<Vec<String>> {
    let names: Vec<String> = codes
        .space()
        .factors()
        .iter()
        .map(|f| f.name.clone())
        .filter(|n| factor.is_none_or(|f| f == n))
        .collect();
    if let Some(f) = factor
        && names.is_empty()
    {
        codes.space().index_of(f)?;
    }
    let mut changed = Vec::new();
    for (k, name) in names.iter().enumerate() {
        if locked.contains(name) {
            continue;
        }
        let per_factor = RandomOptions {
            seed: options
                .seed
                .wrapping_mul(0x9E37_79B9)
                .wrapping_add(k as u64),
            ..*options
        };
        codes.randomize_factor(name, &per_factor)?;
        changed.push(name.clone());
    }
    Ok(changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn component_names_come_from_the_manifest_per_factor() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../mien-model/tests/fixtures/tiny-bundle/manifest.json"
        );
        let text = std::fs::read_to_string(path).expect("tiny manifest");
        let mut m = mien_model::Manifest::parse(&text).expect("parses");
        m.factors[1].component_names = Some(vec!["a".into(), "b".into(), "c".into()]);
        let info = ModelInfo {
            id: m.id.clone(),
            display_name: m.display_name.clone(),
            kind: m.kind.clone(),
            name: m.id.clone(),
            dir: PathBuf::from("/nowhere"),
            space: CodeSpace::from_manifest(&m).expect("space"),
            component_names: ModelInfo::component_names_of(&m),
            presets: Vec::new(),
            backend: "none".into(),
            vertex_count: m.template.vertex_count,
        };
        assert_eq!(info.component_name(1, 2), Some("c"));
        assert_eq!(info.component_name(1, 3), None, "beyond the factor");
        assert_eq!(info.component_name(0, 0), None, "identity has no names");
        assert_eq!(info.component_name(2, 0), None, "no such factor");
        let unnamed = ModelInfo {
            component_names: Vec::new(),
            ..info
        };
        assert_eq!(unnamed.component_name(1, 2), None);
    }
}
