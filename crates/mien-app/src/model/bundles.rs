//! Where the model bundles are and which ones there are: the one search for the
//! `assets/models` folder ([`models_dir_candidates`], used by [`models_dir`],
//! [`find_default_bundle`] and [`resolve_bundle`]), the bundles it holds read cheaply
//! (manifest only, no graphs) for the Model panel's picker, and lookup of a bundle by
//! model id (sessions).
//!
//! Plain file-system code: must not depend on egui or the editor.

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

/// Folder of the shipped bundles, relative to the repository root.
pub const MODELS_DIR: &str = "assets/models";

/// Id (folder name) of the bundle the editor opens at start.
pub const DEFAULT_BUNDLE_ID: &str = "ict-mae";

/// Folder of the default bundle, relative to the repository root.
pub const DEFAULT_BUNDLE: &str = "assets/models/ict-mae";

/// Environment variable naming another bundle folder to open instead of the default.
pub const MODEL_DIR_VAR: &str = "MIEN_DEFAULT_MODEL";

/// Environment variable naming the folder of the bundles (instead of searching for
/// `assets/models`).
pub const MODELS_DIR_VAR: &str = "MIEN_MODELS_DIR";

/// `assets/models` of the source tree this binary was built from, so that an installed
/// `mien` (`cargo install --path crates/mien-app`) still finds the shipped bundles.
const SOURCE_MODELS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/models");

/// Every folder that may hold the bundles, in the order they are searched:
/// `$MIEN_MODELS_DIR` if set, `assets/models` in the current directory and each of its
/// ancestors, then in the executable's folder and its ancestors, and last the source
/// tree's `assets/models`. Folders are listed whether or not they exist.
pub fn models_dir_candidates() -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = Vec::new();
    let mut push = |dir: PathBuf| {
        if !out.contains(&dir) {
            out.push(dir);
        }
    };
    if let Some(dir) = env_path(MODELS_DIR_VAR) {
        push(dir);
    }
    let current_dir = std::env::current_dir().ok();
    let exe_dir = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf));
    for root in [current_dir, exe_dir].iter().flatten() {
        for dir in root.ancestors() {
            push(dir.join(MODELS_DIR));
        }
    }
    push(PathBuf::from(SOURCE_MODELS_DIR));
    out
}

/// The first of [`models_dir_candidates`] that holds the bundle folder `name` (a
/// sub-folder with a `manifest.json`).
fn search(name: &Path) -> Option<PathBuf> {
    models_dir_candidates()
        .into_iter()
        .map(|dir| dir.join(name))
        .find(|dir| dir.join("manifest.json").is_file())
}

/// The folder that holds the bundles (the Model panel's picker lists it, sessions look
/// a model up in it): `$MIEN_MODELS_DIR` if set; else the folder of
/// `$MIEN_DEFAULT_MODEL` if set; else the first of [`models_dir_candidates`] with the
/// default bundle in it, else the first with any bundle in it.
pub fn models_dir() -> Option<PathBuf> {
    if let Some(dir) = env_path(MODELS_DIR_VAR) {
        return dir.is_dir().then_some(dir);
    }
    if let Some(default) = env_path(MODEL_DIR_VAR) {
        return default
            .parent()
            .filter(|p| p.is_dir())
            .map(Path::to_path_buf);
    }
    if let Some(default) = search(Path::new(DEFAULT_BUNDLE_ID)) {
        return default.parent().map(Path::to_path_buf);
    }
    models_dir_candidates()
        .into_iter()
        .find(|dir| !list_bundles(dir).is_empty())
}

/// The value of the environment variable `var` as a path, unless unset or empty.
fn env_path(var: &str) -> Option<PathBuf> {
    std::env::var_os(var)
        .filter(|d| !d.is_empty())
        .map(PathBuf::from)
}

/// Finds the default bundle: `$MIEN_DEFAULT_MODEL` if set (returned as is, so a wrong
/// folder gives a clear error when opened), else `ict-mae` in [`models_dir`]'s search.
pub fn find_default_bundle() -> Option<PathBuf> {
    env_path(MODEL_DIR_VAR).or_else(|| search(Path::new(DEFAULT_BUNDLE_ID)))
}

/// The bundle folder a command-line `BUNDLE` argument names: an existing folder, or a
/// path of more than one component, as is; else the bundle of that folder name in the
/// search of [`models_dir_candidates`]; else the argument as is (so that opening it
/// gives a clear error naming it).
pub fn resolve_bundle(id_or_path: &Path) -> PathBuf {
    if id_or_path.is_dir() || id_or_path.components().count() != 1 {
        return id_or_path.to_path_buf();
    }
    search(id_or_path).unwrap_or_else(|| id_or_path.to_path_buf())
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

/// Every sub-folder of `models_dir` with a `manifest.json`, sorted by folder name, but
/// those whose manifest declares another `format` than `"mien-bundle"` (a network such as
/// `face-normals`, `"mien-network"`, is no face model). A manifest that cannot be read
/// as JSON is listed (with its problem), since it may be a damaged face model.
pub fn list_bundles(models_dir: &Path) -> Vec<BundleListing> {
    let Ok(read) = std::fs::read_dir(models_dir) else {
        return Vec::new();
    };
    let mut dirs: Vec<PathBuf> = read
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("manifest.json").is_file())
        .filter(|p| !is_other_format(p))
        .collect();
    dirs.sort();
    dirs.into_iter().map(|dir| listing(&dir)).collect()
}

/// Whether `dir/manifest.json` is JSON with a `format` string other than `"mien-bundle"`.
fn is_other_format(dir: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("manifest.json")) else {
        return false;
    };
    let Ok(json) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    json.get("format")
        .and_then(serde_json::Value::as_str)
        .is_some_and(|f| f != "mien-bundle")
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
