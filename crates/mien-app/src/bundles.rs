//! The model bundles the editor can offer: the folders of `assets/models/` (next to the
//! default bundle) that hold a `manifest.json`, read cheaply (manifest only, no graphs)
//! for the Model panel's picker, and lookup of a bundle by model id (sessions).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use mien_model::{CodeSpace, Manifest};

/// One bundle folder found on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleListing {
    pub dir: PathBuf,
    /// Manifest `id` (the folder name when the manifest cannot be read).
    pub id: String,
    pub display_name: String,
    pub kind: String,
    /// `name (dim)` of every factor, in order.
    pub factors: Vec<(String, usize)>,
    /// Why the manifest could not be read, if it could not.
    pub problem: Option<String>,
}

impl BundleListing {
    /// "ict-mae — ICT multilinear autoencoder".
    pub fn label(&self) -> String {
        if self.display_name.is_empty() || self.display_name == self.id {
            self.id.clone()
        } else {
            format!("{} — {}", self.id, self.display_name)
        }
    }
}

/// The folder that holds the shipped bundles: the parent of the default bundle.
pub fn models_dir() -> Option<PathBuf> {
    let default = crate::model::find_default_bundle()?;
    let parent = default.parent()?.to_path_buf();
    parent.is_dir().then_some(parent)
}

/// Reads and checks `dir/manifest.json` (format, factors and their priors).
pub fn read_manifest(dir: &Path) -> anyhow::Result<Manifest> {
    let path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read the bundle manifest", path.display()))?;
    let manifest = Manifest::parse(&text)
        .with_context(|| format!("{}: not a valid bundle manifest", path.display()))?;
    if manifest.format != "mien-bundle" {
        anyhow::bail!(
            "{}: format is {:?}, expected \"mien-bundle\"",
            path.display(),
            manifest.format
        );
    }
    CodeSpace::from_manifest(&manifest)
        .with_context(|| format!("{}: invalid factors", path.display()))?;
    Ok(manifest)
}

/// Every sub-folder of `models_dir` with a `manifest.json`, sorted by folder name.
pub fn list_bundles(models_dir: &Path) -> Vec<BundleListing> {
    let Ok(read) = std::fs::read_dir(models_dir) else {
        return Vec::new();
    };
    let mut dirs: Vec<PathBuf> = read
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("manifest.json").is_file())
        .collect();
    dirs.sort();
    dirs.into_iter().map(|dir| listing(&dir)).collect()
}

/// What the picker shows about one bundle folder.
pub fn listing(dir: &Path) -> BundleListing {
    let folder = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string());
    match read_manifest(dir) {
        Ok(m) => BundleListing {
            dir: dir.to_path_buf(),
            id: m.id.clone(),
            display_name: m.display_name.clone(),
            kind: m.kind.clone(),
            factors: m.factors.iter().map(|f| (f.name.clone(), f.dim)).collect(),
            problem: None,
        },
        Err(e) => BundleListing {
            dir: dir.to_path_buf(),
            id: folder.clone(),
            display_name: folder,
            kind: String::new(),
            factors: Vec::new(),
            problem: Some(format!("{e:#}")),
        },
    }
}

/// The bundle folder of model `id`: `hint` if its manifest has that id, else the folder
/// of `models_dir` whose manifest does.
pub fn find_bundle(id: &str, hint: Option<&Path>, models_dir: Option<&Path>) -> Option<PathBuf> {
    let matches = |dir: &Path| read_manifest(dir).is_ok_and(|m| m.id == id);
    if let Some(h) = hint
        && matches(h)
    {
        return Some(h.to_path_buf());
    }
    let models_dir = models_dir?;
    let by_name = models_dir.join(id);
    if matches(&by_name) {
        return Some(by_name);
    }
    list_bundles(models_dir)
        .into_iter()
        .find(|b| b.id == id && b.problem.is_none())
        .map(|b| b.dir)
}
