//! The open document: the loaded meshes (primary and overlay) and their unit state.
//!
//! Everything here is plain data, free of GPU and UI types, so that commands, loading
//! and tests can work on it without a window.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

pub use mien_mesh::LengthUnit;
use mien_mesh::{Aabb, TriangleMesh, UnitChoice};

/// How the length unit of a file is chosen: detected automatically or forced. The
/// editor's own setting (parsed from the command line, listed in the units menu in this
/// order); [`UnitSetting::choice`] gives `mien-mesh`'s [`UnitChoice`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum UnitSetting {
    #[default]
    Auto,
    Fixed(LengthUnit),
}

impl UnitSetting {
    /// All choices, in the order the UI lists them.
    pub const ALL: [UnitSetting; 4] = [
        UnitSetting::Auto,
        UnitSetting::Fixed(LengthUnit::Metre),
        UnitSetting::Fixed(LengthUnit::Centimetre),
        UnitSetting::Fixed(LengthUnit::Millimetre),
    ];

    /// Parses "auto", "m", "cm" or "mm" (case-insensitive; long names accepted too).
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Some(UnitSetting::Auto),
            "m" | "meter" | "meters" | "metre" | "metres" => {
                Some(UnitSetting::Fixed(LengthUnit::Metre))
            }
            "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => {
                Some(UnitSetting::Fixed(LengthUnit::Centimetre))
            }
            "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => {
                Some(UnitSetting::Fixed(LengthUnit::Millimetre))
            }
            _ => None,
        }
    }

    /// Label for combo boxes.
    pub fn label(self) -> &'static str {
        match self {
            UnitSetting::Auto => "Auto",
            UnitSetting::Fixed(u) => u.symbol(),
        }
    }

    /// The setting as `mien-mesh` takes it when loading.
    pub fn choice(self) -> UnitChoice {
        match self {
            UnitSetting::Auto => UnitChoice::Auto,
            UnitSetting::Fixed(u) => UnitChoice::Fixed(u),
        }
    }

    /// The unit this setting resolves to, given what detection found.
    pub fn resolve(self, detected: Option<LengthUnit>) -> Option<LengthUnit> {
        match self {
            UnitSetting::Auto => detected,
            UnitSetting::Fixed(u) => Some(u),
        }
    }
}

/// The unit state of one loaded mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnitInfo {
    /// The setting the mesh was loaded (or rescaled) with.
    pub setting: UnitSetting,
    /// What "Auto" resolves to for this file: the unit declared by the format, or else
    /// the one the size heuristic detected (`None` when not known).
    pub detected: Option<LengthUnit>,
    /// The format that declares the unit (glTF is metres by specification), if any.
    pub declared_by: Option<&'static str>,
    /// Generated in memory in millimetres (no file, nothing to detect).
    pub builtin: bool,
    /// The unit the file was interpreted in; positions were multiplied by its
    /// [`LengthUnit::mm_per_unit`] to get millimetres.
    pub applied: LengthUnit,
}

impl UnitInfo {
    /// A mesh generated in memory in millimetres (the default face, a model's face).
    pub fn builtin() -> Self {
        Self {
            setting: UnitSetting::Auto,
            detected: Some(LengthUnit::Millimetre),
            declared_by: None,
            builtin: true,
            applied: LengthUnit::Millimetre,
        }
    }

    /// One-line human description, e.g. "detected: cm → converted to mm".
    pub fn describe(&self) -> String {
        if self.builtin {
            return "built-in, millimetres".to_owned();
        }
        let found = match self.declared_by {
            Some(format) => format!("{format} declares"),
            None => "detected:".to_owned(),
        };
        let to_mm = |u: LengthUnit| {
            if u == LengthUnit::Millimetre {
                "(no conversion)".to_owned()
            } else {
                "→ converted to mm".to_owned()
            }
        };
        match (self.setting, self.detected) {
            (UnitSetting::Auto, Some(d)) => format!("{found} {} {}", d.symbol(), to_mm(d)),
            (UnitSetting::Auto, None) => {
                format!("assumed: {} {}", self.applied.symbol(), to_mm(self.applied))
            }
            (UnitSetting::Fixed(u), Some(d)) if d != u => format!(
                "override: {} ({found} {}) {}",
                u.symbol(),
                d.symbol(),
                to_mm(u)
            ),
            (UnitSetting::Fixed(u), _) => format!("override: {} {}", u.symbol(), to_mm(u)),
        }
    }
}

/// Which mesh of the document.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Slot {
    /// The mesh being edited / inspected.
    Primary,
    /// A second mesh drawn translucently on top, e.g. a scan to compare with.
    Overlay,
}

impl Slot {
    pub fn label(self) -> &'static str {
        match self {
            Slot::Primary => "mesh",
            Slot::Overlay => "overlay",
        }
    }
}

/// Where a mesh came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MeshSource {
    /// Generated in memory (the default face).
    Builtin(&'static str),
    /// Read from this file.
    File(PathBuf),
    /// Decoded from the model bundle in this folder.
    Model(PathBuf),
}

/// One loaded mesh with everything the UI shows about it. Immutable once built; edits
/// replace the whole entry (cheap: the mesh is shared).
#[derive(Debug, Clone)]
pub struct MeshEntry {
    /// Unique per entry, so the viewport knows when to re-upload.
    pub id: u64,
    /// Display name (file name).
    pub name: String,
    pub source: MeshSource,
    /// Positions in millimetres.
    pub mesh: Arc<TriangleMesh>,
    /// Bounds in millimetres (computed once off the UI thread).
    pub bounds: Option<Aabb>,
    pub units: UnitInfo,
    /// Non-fatal loader messages.
    pub warnings: Vec<String>,
    /// How long reading + preparing took.
    pub load_time: Duration,
}

static NEXT_ENTRY_ID: AtomicU64 = AtomicU64::new(1);

/// A fresh, process-unique id for a [`MeshEntry`].
pub fn next_entry_id() -> u64 {
    NEXT_ENTRY_ID.fetch_add(1, Ordering::Relaxed)
}

impl MeshEntry {
    /// Wraps a mesh that is already in millimetres.
    pub fn new(name: String, source: MeshSource, mesh: TriangleMesh, units: UnitInfo) -> Self {
        let bounds = mesh.bounds();
        Self {
            id: next_entry_id(),
            name,
            source,
            mesh: Arc::new(mesh),
            bounds,
            units,
            warnings: Vec::new(),
            load_time: Duration::ZERO,
        }
    }

    /// The file this entry was read from, if any.
    pub fn path(&self) -> Option<&Path> {
        match &self.source {
            MeshSource::File(p) => Some(p),
            MeshSource::Builtin(_) | MeshSource::Model(_) => None,
        }
    }

    /// A copy with positions rescaled so the file is interpreted in `to` instead of the
    /// currently applied unit. Gets a new id.
    pub fn rescaled(&self, setting: UnitSetting, to: LengthUnit) -> Self {
        let factor = to.mm_per_unit() / self.units.applied.mm_per_unit();
        let mut mesh = (*self.mesh).clone();
        if factor != 1.0 {
            mesh.scale(factor);
        }
        let bounds = mesh.bounds();
        Self {
            id: next_entry_id(),
            name: self.name.clone(),
            source: self.source.clone(),
            mesh: Arc::new(mesh),
            bounds,
            units: UnitInfo {
                setting,
                detected: self.units.detected,
                declared_by: self.units.declared_by,
                builtin: self.units.builtin,
                applied: to,
            },
            warnings: self.warnings.clone(),
            load_time: self.load_time,
        }
    }
}

/// The loaded meshes.
#[derive(Debug, Clone, Default)]
pub struct Document {
    pub primary: Option<Arc<MeshEntry>>,
    pub overlay: Option<Arc<MeshEntry>>,
}

impl Document {
    /// A document showing the built-in default face.
    pub fn with_default_face() -> Self {
        Self {
            primary: Some(Arc::new(default_face_entry())),
            overlay: None,
        }
    }

    pub fn get(&self, slot: Slot) -> Option<&Arc<MeshEntry>> {
        match slot {
            Slot::Primary => self.primary.as_ref(),
            Slot::Overlay => self.overlay.as_ref(),
        }
    }

    pub fn slot_mut(&mut self, slot: Slot) -> &mut Option<Arc<MeshEntry>> {
        match slot {
            Slot::Primary => &mut self.primary,
            Slot::Overlay => &mut self.overlay,
        }
    }
}

/// The mesh shown when mien starts without a file.
pub fn default_face_entry() -> MeshEntry {
    let (name, mesh) = crate::mesh_io::default_face();
    MeshEntry::new(
        name.to_owned(),
        MeshSource::Builtin(name),
        mesh,
        UnitInfo::builtin(),
    )
}
