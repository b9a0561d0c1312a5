//! Session files (`*.mien.json`, `docs/session-format.md`): the model id, the codes,
//! locks, detail and normal maps of every face slot, the active slot, the camera and the
//! view settings, so that work can be saved and
//! reopened (File › Save session, Ctrl+S; File › Open, Ctrl+O; `mien x.mien.json`), and
//! the autosave format ([`crate::autosave`]).
//!
//! ```json
//! { "format": "mien-session", "format_version": 1,
//!   "model": "ict-mae", "bundle": "/path/to/assets/models/ict-mae",
//!   "active_face": 0,
//!   "faces": [ { "codes": { "format": "mien-codes", "format_version": 1, "model": "ict-mae",
//!                           "codes": { "identity": [...], "expression": [...] } },
//!                "locked": ["identity"],
//!                "normal_map": { "name": "photo.jpg", "png_base64": "iVBORw0KGgo..." } }, ... ],
//!   "camera": { "target": [0, 0, 0], "distance": 600, "yaw": 0, "pitch": 0, "fov_y_deg": 30 },
//!   "view": { "layout": "side_by_side", "show_difference": false, "wireframe": false,
//!             "normal_map": true, "normal_map_strength": 1.0 } }
//! ```
//!
//! A face's normal map (a photo's detail, [`crate::normal_map_layer`]) is stored inside the
//! session as its 16-bit RGB PNG in base64, not as a file beside it: the session (and the
//! autosave) stays one file written with one atomic rename, and it can be moved or mailed
//! on its own. The PNG and its base64 are encoded once per layer (the photo job does it),
//! so autosave only copies the text. A PNG that does not decode is a [`SessionError::NormalMap`].
//!
//! The codes of each face are a code file (`mien_model::CodeFile`, docs/code-file.md) and
//! are validated by it. Reading is strict and never touches the open document: a file
//! that is not JSON, a session of another model, a code of the wrong length, a NaN
//! (`null` / `"NaN"`) or a locked factor the model does not have give a
//! [`SessionError`], and the caller keeps the current work.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mien_model::{CodeFile, CodeFileError, CodeSpace};
use mien_render::OrbitCamera;
use serde::{Deserialize, Serialize};

use crate::commands::{Command, Editor, Effect};
use crate::detail_layer::DetailLayer;
use crate::faces::ModelInfo;
use crate::faces::{FaceLayout, FacesState, StoredCode, face_label};
use crate::normal_map_layer::NormalMapLayer;

/// `format` of a session file.
pub const SESSION_FORMAT: &str = "mien-session";
/// `format_version` written (and the only one read).
pub const SESSION_VERSION: u32 = 1;
/// File-name suffix of sessions.
pub const SESSION_SUFFIX: &str = ".mien.json";

/// Whether `path` names a session file (`*.mien.json`).
pub fn is_session_path(path: &Path) -> bool {
    path.file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .is_some_and(|n| n.ends_with(SESSION_SUFFIX))
}

/// Why a session could not be read or does not fit the open model.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not JSON, truncated, or not the structure of a session.
    #[error("not a valid session file: {0}")]
    Syntax(String),
    /// Another format or version.
    #[error("{0}")]
    Format(String),
    /// The session was saved with another model.
    #[error("the session is for model {session_model:?}, but the open model is {open_model:?}")]
    OtherModel {
        session_model: String,
        open_model: String,
    },
    /// No model is open to apply the session to.
    #[error("no model is open (the session is for model {0:?})")]
    NoModel(String),
    /// The codes of a face do not fit the model: wrong length, NaN, unknown or missing
    /// factor (the code-file validator's error).
    #[error("face {face}: {source}")]
    Codes {
        face: String,
        #[source]
        source: Box<CodeFileError>,
    },
    /// A stored code that does not fit the model.
    #[error("stored code {name:?}: {source}")]
    StoredCode {
        name: String,
        #[source]
        source: Box<CodeFileError>,
    },
    /// A locked factor the model does not have.
    #[error("face {face}: {message}")]
    Factors { face: String, message: String },
    /// A face's normal map that is not valid base64 or not a readable PNG.
    #[error("face {face}: normal map {name:?}: {message}")]
    NormalMap {
        face: String,
        name: String,
        message: String,
    },
    /// No faces, or an active slot that does not exist.
    #[error("{0}")]
    Faces(String),
}

/// The camera as stored in a session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraFile {
    pub target: [f32; 3],
    pub distance: f32,
    pub yaw: f32,
    pub pitch: f32,
    pub fov_y_deg: f32,
}

impl CameraFile {
    pub fn from_camera(c: &OrbitCamera) -> Self {
        Self {
            target: c.target.to_array(),
            distance: c.distance,
            yaw: c.yaw,
            pitch: c.pitch,
            fov_y_deg: c.fov_y.to_degrees(),
        }
    }

    /// The camera, or `None` when a value is not finite or out of range.
    pub fn to_camera(&self) -> Option<OrbitCamera> {
        let all = [
            self.target[0],
            self.target[1],
            self.target[2],
            self.distance,
            self.yaw,
            self.pitch,
            self.fov_y_deg,
        ];
        if all.iter().any(|v| !v.is_finite())
            || self.distance <= 0.0
            || !(1.0..=170.0).contains(&self.fov_y_deg)
        {
            return None;
        }
        Some(OrbitCamera {
            target: glam::Vec3::from_array(self.target),
            distance: self.distance,
            yaw: self.yaw,
            pitch: self.pitch,
            fov_y: self.fov_y_deg.to_radians(),
        })
    }
}

/// View settings stored in a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewFile {
    #[serde(default)]
    pub layout: String,
    #[serde(default)]
    pub show_difference: bool,
    #[serde(default)]
    pub wireframe: bool,
    /// Draw the normal maps; absent in older files (the default stays).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_map: Option<bool>,
    /// Strength of the normal maps (0..=2); absent in older files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_map_strength: Option<f32>,
}

/// One face of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaceFile {
    /// A code file (docs/code-file.md), validated by [`CodeFile::codes`].
    pub codes: CodeFile,
    #[serde(default)]
    pub locked: Vec<String>,
    /// The face's detail layer (a registered scan's refinement), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<DetailFile>,
    /// The face's normal-map layer (a photo's detail), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_map: Option<NormalMapFile>,
}

/// A normal-map layer as stored: its name and its 16-bit RGB PNG in base64 (standard
/// alphabet, padded).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NormalMapFile {
    pub name: String,
    pub png_base64: String,
}

impl NormalMapFile {
    /// The stored form of `layer` (encodes its PNG and base64 if that was not done yet).
    pub fn from_layer(layer: &NormalMapLayer) -> Result<Self, mien_photo::PhotoError> {
        Ok(Self {
            name: layer.name.clone(),
            png_base64: layer.png16_base64()?.to_string(),
        })
    }

    /// The layer, or why not (`face` names the slot in the error).
    pub fn to_layer(&self, face: &str) -> Result<NormalMapLayer, SessionError> {
        let error = |message: String| SessionError::NormalMap {
            face: face.to_owned(),
            name: self.name.clone(),
            message,
        };
        let png = base64::decode(self.png_base64.trim())
            .map_err(|e| error(format!("not base64: {e}")))?;
        NormalMapLayer::from_png(self.name.clone(), &png).map_err(|e| error(e.to_string()))
    }
}

/// A detail layer as stored: one displacement per template vertex along the face's
/// normals, mm, + outwards.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetailFile {
    pub name: String,
    pub displacement_mm: Vec<f32>,
}

/// The registration a session shows: its output folder and the scans it was made from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegistrationFile {
    /// The folder with `registration.json` and the frames' PLYs.
    pub folder: PathBuf,
    /// The scans, one per frame (shown under the registration).
    #[serde(default)]
    pub scans: Vec<PathBuf>,
    /// How their units were chosen ("auto", "mm", "cm", "m").
    #[serde(default)]
    pub units: Option<String>,
    /// The frame on the timeline.
    #[serde(default)]
    pub frame: usize,
}

/// A stored interpolation end point of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredFile {
    pub name: String,
    /// A code file (docs/code-file.md), validated like the faces' codes.
    pub codes: CodeFile,
}

/// A session file as read from disk (not yet checked against a model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionFile {
    pub format: String,
    pub format_version: u32,
    /// Model id.
    pub model: String,
    /// Where the bundle was when the session was saved (a hint for reopening).
    #[serde(default)]
    pub bundle: Option<PathBuf>,
    #[serde(default)]
    pub active_face: usize,
    pub faces: Vec<FaceFile>,
    /// Codes kept with "Store code" (interpolation end points); absent in older files.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stored: Vec<StoredFile>,
    #[serde(default)]
    pub camera: Option<CameraFile>,
    #[serde(default)]
    pub view: Option<ViewFile>,
    /// The registration shown with the session, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub registration: Option<RegistrationFile>,
    /// When it was written (seconds since the Unix epoch), informational.
    #[serde(default)]
    pub saved_at: Option<u64>,
}

/// A session checked against the open model: ready to apply.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSession {
    pub faces: FacesState,
    pub camera: Option<OrbitCamera>,
    pub layout: Option<FaceLayout>,
    pub show_difference: Option<bool>,
    pub wireframe: Option<bool>,
    pub normal_map: Option<bool>,
    pub normal_map_strength: Option<f32>,
    /// The registration to show again (read in the background by the app).
    pub registration: Option<RegistrationFile>,
}

impl SessionFile {
    /// The session of the editor's current state (`None` without a model).
    pub fn from_editor(editor: &Editor, camera: Option<&OrbitCamera>) -> Option<Self> {
        let model = editor.model.as_ref()?;
        let id = &model.info.id;
        Some(Self {
            format: SESSION_FORMAT.to_owned(),
            format_version: SESSION_VERSION,
            model: id.clone(),
            bundle: Some(model.info.dir.clone()),
            active_face: model.active,
            faces: model
                .faces
                .iter()
                .map(|f| FaceFile {
                    codes: CodeFile::from_codes(id, &f.codes),
                    locked: f.locked.iter().cloned().collect(),
                    detail: f.detail.as_ref().map(|d| DetailFile {
                        name: d.name.clone(),
                        displacement_mm: d.displacement_mm().to_vec(),
                    }),
                    normal_map: f.normal_map.as_ref().and_then(|m| {
                        NormalMapFile::from_layer(m)
                            .inspect_err(|e| {
                                log::error!("the normal map {} is not saved: {e}", m.name)
                            })
                            .ok()
                    }),
                })
                .collect(),
            stored: model
                .stored
                .iter()
                .map(|s| StoredFile {
                    name: s.name.clone(),
                    codes: CodeFile::from_codes(id, &s.codes),
                })
                .collect(),
            camera: camera.map(CameraFile::from_camera),
            view: Some(ViewFile {
                layout: editor.view.layout.key().to_owned(),
                show_difference: editor.view.show_difference,
                wireframe: editor.view.wireframe,
                normal_map: Some(editor.view.normal_map),
                normal_map_strength: Some(editor.view.normal_map_strength),
            }),
            registration: editor.registration.as_ref().and_then(|r| {
                Some(RegistrationFile {
                    folder: r.folder.clone()?,
                    scans: r.scan_paths.clone(),
                    units: Some(r.units.label().to_ascii_lowercase()),
                    frame: editor.registration_frame,
                })
            }),
            saved_at: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .ok()
                .map(|d| d.as_secs()),
        })
    }

    /// Pretty JSON text.
    pub fn to_json(&self) -> Result<String, SessionError> {
        serde_json::to_string_pretty(self).map_err(|e| SessionError::Syntax(e.to_string()))
    }

    /// Parses session text and checks its format (not the model).
    pub fn parse(text: &str) -> Result<Self, SessionError> {
        let file: SessionFile = serde_json::from_str(text).map_err(|e| {
            let hint = if e.is_eof() {
                " (the file ends too early: truncated?)"
            } else if text.contains("NaN") || text.contains("Infinity") {
                " (NaN and Infinity are not JSON numbers)"
            } else {
                ""
            };
            SessionError::Syntax(format!("{e}{hint}"))
        })?;
        if file.format != SESSION_FORMAT {
            return Err(SessionError::Format(format!(
                "format is {:?}, expected {SESSION_FORMAT:?}",
                file.format
            )));
        }
        if file.format_version != SESSION_VERSION {
            return Err(SessionError::Format(format!(
                "session format version {} is not supported (this mien reads {SESSION_VERSION})",
                file.format_version
            )));
        }
        Ok(file)
    }

    /// Reads and parses a session file.
    pub fn read(path: &Path) -> Result<Self, SessionError> {
        let text = std::fs::read_to_string(path).map_err(|source| SessionError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text)
    }

    /// Checks the session against a model with `face_count` slots.
    pub fn validate(
        &self,
        info: &ModelInfo,
        face_count: usize,
    ) -> Result<ValidSession, SessionError> {
        if self.model != info.id {
            return Err(SessionError::OtherModel {
                session_model: self.model.clone(),
                open_model: info.id.clone(),
            });
        }
        self.validate_space(&info.space, face_count)
    }

    /// Checks the codes against a code space (the model id is not checked).
    pub fn validate_space(
        &self,
        space: &std::sync::Arc<CodeSpace>,
        face_count: usize,
    ) -> Result<ValidSession, SessionError> {
        if self.faces.is_empty() {
            return Err(SessionError::Faces("the session has no faces".into()));
        }
        if self.faces.len() > face_count {
            return Err(SessionError::Faces(format!(
                "the session has {} faces, this editor has {face_count} slots",
                self.faces.len()
            )));
        }
        if self.active_face >= face_count {
            return Err(SessionError::Faces(format!(
                "active face {} does not exist ({face_count} slots)",
                self.active_face
            )));
        }
        let mut codes = Vec::with_capacity(face_count);
        let mut locked = Vec::with_capacity(face_count);
        let mut details = Vec::with_capacity(face_count);
        let mut normal_maps = Vec::with_capacity(face_count);
        for (i, face) in self.faces.iter().enumerate() {
            let label = face_label(i);
            if face.codes.model != self.model {
                return Err(SessionError::Faces(format!(
                    "face {label}: the codes are for model {:?}, the session for {:?}",
                    face.codes.model, self.model
                )));
            }
            let c = face
                .codes
                .codes(&self.model, space)
                .map_err(|source| SessionError::Codes {
                    face: label.clone(),
                    source: Box::new(source),
                })?;
            codes.push(c);
            let mut set = BTreeSet::new();
            for name in &face.locked {
                if space.index_of(name).is_err() {
                    return Err(SessionError::Factors {
                        face: label.clone(),
                        message: format!("locked factor {name:?} is not a factor of the model"),
                    });
                }
                set.insert(name.clone());
            }
            locked.push(set);
            let detail = match &face.detail {
                Some(d) => Some(Arc::new(
                    DetailLayer::new(d.name.clone(), d.displacement_mm.clone()).map_err(|e| {
                        SessionError::Faces(format!("face {label}: detail layer: {e}"))
                    })?,
                )),
                None => None,
            };
            details.push(detail);
            let normal_map = match &face.normal_map {
                Some(m) => Some(Arc::new(m.to_layer(&label)?)),
                None => None,
            };
            normal_maps.push(normal_map);
        }
        let mut stored = Vec::with_capacity(self.stored.len());
        for entry in &self.stored {
            if entry.codes.model != self.model {
                return Err(SessionError::Faces(format!(
                    "stored code {:?}: the codes are for model {:?}, the session for {:?}",
                    entry.name, entry.codes.model, self.model
                )));
            }
            let codes = entry.codes.codes(&self.model, space).map_err(|source| {
                SessionError::StoredCode {
                    name: entry.name.clone(),
                    source: Box::new(source),
                }
            })?;
            stored.push(StoredCode {
                name: entry.name.clone(),
                codes,
            });
        }
        // Slots the session does not mention start at the prior mean.
        while codes.len() < face_count {
            codes.push(space.prior_mean());
            locked.push(BTreeSet::new());
            details.push(None);
            normal_maps.push(None);
        }
        let view = self.view.as_ref();
        Ok(ValidSession {
            faces: FacesState {
                codes,
                locked,
                active: self.active_face,
                stored,
                details,
                normal_maps,
            },
            camera: self.camera.as_ref().and_then(CameraFile::to_camera),
            layout: view.and_then(|v| FaceLayout::from_key(&v.layout)),
            show_difference: view.map(|v| v.show_difference),
            wireframe: view.map(|v| v.wireframe),
            normal_map: view.and_then(|v| v.normal_map),
            normal_map_strength: view
                .and_then(|v| v.normal_map_strength)
                .filter(|s| s.is_finite())
                .map(|s| s.clamp(0.0, crate::commands::MAX_NORMAL_MAP_STRENGTH)),
            registration: self.registration.clone(),
        })
    }
}

/// Checks `file` against the editor's open model and, when it fits, applies its faces as
/// one undoable step ([`Command::RestoreFaces`]) and its view settings. On error nothing
/// changes. Returns the session (its camera is for the caller) and the effects to run.
pub fn restore_into(
    editor: &mut Editor,
    file: &SessionFile,
    label: &str,
) -> Result<(ValidSession, Vec<Effect>), SessionError> {
    let Some(model) = &editor.model else {
        return Err(SessionError::NoModel(file.model.clone()));
    };
    let valid = file.validate(&model.info, model.faces.len())?;
    apply_view(editor, &valid);
    let effects = editor.apply(Command::RestoreFaces {
        state: Box::new(valid.faces.clone()),
        label: label.to_owned(),
    });
    Ok((valid, effects))
}

/// Puts the session's layout, heatmap, wireframe and normal-map settings into the editor.
pub fn apply_view(editor: &mut Editor, valid: &ValidSession) {
    if let Some(layout) = valid.layout {
        editor.view.layout = layout;
    }
    if let Some(on) = valid.show_difference {
        editor.view.show_difference = on;
    }
    if let Some(on) = valid.wireframe {
        editor.view.wireframe = on;
    }
    if let Some(on) = valid.normal_map {
        editor.view.normal_map = on;
    }
    if let Some(strength) = valid.normal_map_strength {
        editor.view.normal_map_strength = strength;
    }
}

/// Writes the session atomically (temporary file + rename: a crash never leaves a
/// half-written session).
pub fn write_session(path: &Path, session: &SessionFile) -> anyhow::Result<()> {
    use anyhow::Context as _;
    let text = session.to_json()?;
    if let Some(parent) = path.parent()
        && !parent.as_os_str().is_empty()
    {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("could not create {}", parent.display()))?;
    }
    write_text_atomically(path, &text)
        .with_context(|| format!("could not write {}", path.display()))
}

/// Writes `text` to `path` through [`mien_mesh::io::write_atomically`].
pub fn write_text_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    use mien_mesh::io::AtomicWriteError;
    mien_mesh::io::write_atomically(path, |w| std::io::Write::write_all(w, text.as_bytes()))
        .map_err(|e| match e {
            AtomicWriteError::Io(e) | AtomicWriteError::Content(e) => e,
        })
}
