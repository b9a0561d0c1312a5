//! The app side of the model worker, free of egui: opening and switching bundles (the
//! open model stays until the new one has opened, so a broken bundle never loses the
//! current work), decode requests per face slot, the newest decoded positions of every
//! face, and the per-vertex difference between faces A and B (the heatmap).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Vec3;
use mien_model::Codes;
use mien_render::ScalarRange;

use crate::editor::commands::{Command, Editor, Effect};
use crate::editor::detail_layer::DetailLayer;
use crate::editor::document::MeshSource;
use crate::editor::faces::ModelInfo;
use crate::editor::faces::{FACE_COUNT, FacesState, ModelState};
use crate::model::worker::{ModelEvent, ModelOptions, ModelWorker};

/// The newest decoded positions of one face slot.
#[derive(Debug, Clone)]
pub struct FaceFrame {
    pub generation: u64,
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
}

/// Per-vertex distance between two faces, in millimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// Changes whenever the values do (the generations of the two faces).
    pub version: u64,
    pub values: Vec<f32>,
    pub range: ScalarRange,
    pub max_mm: f32,
    pub mean_mm: f32,
}

/// Per-vertex `|a − b|` (mm) with its range and statistics; `None` when the lengths
/// differ or there are no vertices.
pub fn difference(a: &[Vec3], b: &[Vec3], version: u64) -> Option<Difference> {
    if a.len() != b.len() || a.is_empty() {
        return None;
    }
    let values: Vec<f32> = a.iter().zip(b).map(|(p, q)| p.distance(*q)).collect();
    let max_mm = values.iter().copied().fold(0.0_f32, f32::max);
    let mean_mm = values.iter().sum::<f32>() / values.len() as f32;
    Some(Difference {
        version,
        range: ScalarRange {
            min: 0.0,
            max: max_mm.max(0.1),
            label: "difference (mm)".to_owned(),
        },
        values,
        max_mm,
        mean_mm,
    })
}

/// What to do once a bundle being opened is ready.
#[derive(Debug, Clone, Default)]
pub enum AfterOpen {
    /// Start every face at the prior mean.
    #[default]
    Nothing,
    /// Put these faces in (a session), as an undoable step.
    Restore {
        faces: Box<FacesState>,
        label: String,
    },
}

/// A bundle that is opening (its worker), while the current model stays usable.
#[derive(Debug)]
struct Pending {
    dir: PathBuf,
    worker: ModelWorker,
    after: AfterOpen,
}

/// What [`ModelHost::poll`] reports.
#[derive(Debug)]
pub enum HostEvent {
    /// A bundle opened and is now the model; `effects` are for the app to run.
    Opened {
        info: Arc<ModelInfo>,
        effects: Vec<Effect>,
        /// Faces were restored from a session (an edit worth autosaving).
        restored: bool,
    },
    /// A bundle could not be opened; the previous model (if any) is kept.
    OpenFailed { dir: PathBuf, error: anyhow::Error },
    /// A decode failed (the face keeps its previous shape).
    DecodeFailed { face: usize, error: anyhow::Error },
}

/// Owns the model worker(s) and the decoded faces.
pub struct ModelHost {
    options: ModelOptions,
    repaint: Arc<dyn Fn() + Send + Sync>,
    worker: Option<ModelWorker>,
    pending: Option<Pending>,
    frames: Vec<Option<FaceFrame>>,
    /// Generation of the newest failed request per face.
    failed: Vec<u64>,
    difference: Option<Difference>,
    /// Face B nudged along its normals for the overlay layout.
    overlay: Option<FaceFrame>,
}

/// How far the overlaid face is pushed along its normals (mm), so that where the two
/// faces coincide it is drawn over the other one instead of flickering through it.
pub const OVERLAY_OFFSET_MM: f32 = 0.3;

impl std::fmt::Debug for ModelHost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelHost")
            .field("worker", &self.worker.is_some())
            .field("pending", &self.pending.as_ref().map(|p| &p.dir))
            .finish_non_exhaustive()
    }
}

impl ModelHost {
    pub fn new(options: ModelOptions, repaint: impl Fn() + Send + Sync + 'static) -> Self {
        Self {
            options,
            repaint: Arc::new(repaint),
            worker: None,
            pending: None,
            frames: vec![None; FACE_COUNT],
            failed: vec![0; FACE_COUNT],
            difference: None,
            overlay: None,
        }
    }

    pub fn options(&self) -> &ModelOptions {
        &self.options
    }

    /// Starts opening the bundle in `dir`; the current model stays until it is ready.
    pub fn open(&mut self, dir: &Path, after: AfterOpen) -> anyhow::Result<()> {
        let repaint = Arc::clone(&self.repaint);
        let worker =
            ModelWorker::spawn(dir.to_path_buf(), self.options.clone(), move || repaint())?;
        self.pending = Some(Pending {
            dir: dir.to_path_buf(),
            worker,
            after,
        });
        Ok(())
    }

    /// The folder of the bundle being opened, if any.
    pub fn opening(&self) -> Option<&Path> {
        self.pending.as_ref().map(|p| p.dir.as_path())
    }

    pub fn has_model(&self) -> bool {
        self.worker.is_some()
    }

    /// Asks for face `face` to be decoded.
    pub fn request(&mut self, face: usize, codes: Codes) -> anyhow::Result<()> {
        self.request_with_detail(face, codes, None)
    }

    /// Asks for face `face` to be decoded with its detail layer.
    pub fn request_with_detail(
        &mut self,
        face: usize,
        codes: Codes,
        detail: Option<Arc<DetailLayer>>,
    ) -> anyhow::Result<()> {
        match &mut self.worker {
            Some(w) => w.request_face_with_detail(face, codes, detail).map(|_| ()),
            None => Err(anyhow::anyhow!(
                "the model is not running; the face was kept"
            )),
        }
    }

    /// The newest generation requested for `face` (0: none, or no model).
    pub fn latest_request(&self, face: usize) -> u64 {
        self.worker
            .as_ref()
            .map_or(0, |w| w.latest_generation_of(face))
    }

    /// The newest decoded positions of `face`.
    pub fn frame(&self, face: usize) -> Option<&FaceFrame> {
        self.frames.get(face).and_then(Option::as_ref)
    }

    /// Whether every requested decode has arrived (or failed) and no bundle is opening.
    pub fn settled(&self) -> bool {
        if self.pending.is_some() {
            return false;
        }
        let Some(worker) = &self.worker else {
            return true;
        };
        (0..FACE_COUNT).all(|face| {
            let latest = worker.latest_generation_of(face);
            latest == 0
                || self.frame(face).is_some_and(|f| f.generation == latest)
                || self.failed[face] == latest
        })
    }

    /// Recomputes the difference between faces 0 and 1 if their positions changed.
    pub fn update_difference(&mut self) {
        let (Some(a), Some(b)) = (self.frame(0), self.frame(1)) else {
            self.difference = None;
            return;
        };
        // Generations are unique and grow, so the pair identifies the content.
        let version = a.generation.wrapping_mul(1_000_003) ^ b.generation;
        if self.difference.as_ref().map(|d| d.version) != Some(version) {
            self.difference = difference(&a.positions, &b.positions, version);
        }
    }

    /// Recomputes the overlay copy of `face` ([`OVERLAY_OFFSET_MM`] along its normals) if
    /// its positions changed.
    pub fn update_overlay(&mut self, face: usize) {
        let Some(f) = self.frame(face) else {
            self.overlay = None;
            return;
        };
        if self.overlay.as_ref().map(|o| o.generation) == Some(f.generation) {
            return;
        }
        let positions = f
            .positions
            .iter()
            .zip(&f.normals)
            .map(|(p, n)| *p + OVERLAY_OFFSET_MM * *n)
            .collect();
        self.overlay = Some(FaceFrame {
            generation: f.generation,
            positions,
            normals: f.normals.clone(),
        });
    }

    /// The overlay copy as of the last [`Self::update_overlay`].
    pub fn current_overlay(&self) -> Option<&FaceFrame> {
        self.overlay.as_ref()
    }

    /// The difference between faces 0 and 1 as of the last [`Self::update_difference`].
    pub fn current_difference(&self) -> Option<&Difference> {
        self.difference.as_ref()
    }

    /// Takes what the workers sent. Installs a newly opened model into `editor` (its
    /// entry replaces the primary mesh when that showed the procedural face or the
    /// previous model).
    pub fn poll(&mut self, editor: &mut Editor) -> Vec<HostEvent> {
        let mut out = Vec::new();
        let mut opened = None;
        if let Some(pending) = &self.pending {
            for event in pending.worker.poll() {
                match event {
                    ModelEvent::Opened { info, entry, codes } => {
                        opened = Some((info, entry, codes));
                    }
                    ModelEvent::OpenFailed(error) => {
                        out.push(HostEvent::OpenFailed {
                            dir: pending.dir.clone(),
                            error,
                        });
                    }
                    // Nothing was requested from a pending worker yet.
                    ModelEvent::Decoded { .. } | ModelEvent::DecodeFailed { .. } => {}
                }
            }
        }
        if out
            .iter()
            .any(|e| matches!(e, HostEvent::OpenFailed { .. }))
        {
            self.pending = None;
        }
        if let Some((info, entry, codes)) = opened
            && let Some(pending) = self.pending.take()
        {
            out.push(self.install(editor, pending, info, entry, codes));
        }
        if let Some(worker) = &self.worker {
            for event in worker.poll() {
                match event {
                    ModelEvent::Decoded {
                        face,
                        generation,
                        positions,
                        normals,
                    } => {
                        if face >= self.frames.len() {
                            continue;
                        }
                        let newer = self.frames[face]
                            .as_ref()
                            .is_none_or(|f| generation >= f.generation);
                        if newer {
                            let old = self.frames[face].replace(FaceFrame {
                                generation,
                                positions,
                                normals,
                            });
                            if let Some(old) = old {
                                worker.recycle(old.positions, old.normals);
                            }
                        }
                    }
                    ModelEvent::DecodeFailed {
                        face,
                        generation,
                        error,
                    } => {
                        if let Some(f) = self.failed.get_mut(face) {
                            *f = generation;
                        }
                        if worker.latest_generation_of(face) == generation {
                            out.push(HostEvent::DecodeFailed { face, error });
                        }
                    }
                    ModelEvent::Opened { .. } | ModelEvent::OpenFailed(_) => {}
                }
            }
        }
        out
    }

    fn install(
        &mut self,
        editor: &mut Editor,
        pending: Pending,
        info: Arc<ModelInfo>,
        entry: crate::editor::document::MeshEntry,
        codes: Codes,
    ) -> HostEvent {
        let entry = Arc::new(entry);
        let previous_entry = editor.model.as_ref().map(ModelState::entry_id);
        editor.install_model(ModelState::new(
            Arc::clone(&info),
            codes,
            Arc::clone(&entry),
        ));
        self.worker = Some(pending.worker);
        self.frames = vec![None; FACE_COUNT];
        self.failed = vec![0; FACE_COUNT];
        self.difference = None;
        self.overlay = None;
        // The model replaces the procedural face or the previous model; a file the user
        // opened meanwhile stays.
        let replace = editor.document.primary.as_ref().is_none_or(|e| {
            matches!(e.source, MeshSource::Builtin(_)) || Some(e.id) == previous_entry
        });
        let mut effects = Vec::new();
        if replace {
            editor.document.primary = Some(entry);
            effects.push(Effect::MeshChanged(crate::editor::document::Slot::Primary));
        }
        effects.extend(editor.decode_all_faces());
        let restored = matches!(pending.after, AfterOpen::Restore { .. });
        if let AfterOpen::Restore { faces, label } = pending.after {
            effects.extend(editor.apply(Command::RestoreFaces {
                state: faces,
                label,
            }));
        }
        HostEvent::Opened {
            info,
            effects,
            restored,
        }
    }
}
