//! The compact result file of a registration, `registration.json` with its little-endian
//! float32 sidecar `registration.bin` (format `mien-registration` v1, normative
//! description in `docs/registration-format.md`).
//!
//! [`write_result`] writes both files atomically (`mien_mesh::write_atomically`), the
//! sidecar first and the JSON last, so a folder whose `registration.json` reads back
//! ([`read_result`], [`is_complete`]) holds a finished registration: a batch run resumes by
//! skipping such folders. [`read_result`] validates everything it reads (format name,
//! version, shapes, finiteness, pose consistency, sidecar size) and returns a typed
//! [`ResultFileError`]; [`LoadedRegistration`] rebuilds a frame's expression code and
//! displacements from the DCT coefficients.
//!
//! The JSON holds the per-frame rigid pose (`scan_from_model`: quaternion xyzw,
//! translation in mm and the row-major 4×4 matrix), the per-frame expression code and
//! quality, the identity code, the temporal model (`k`, `d_t`, the expression DCT
//! coefficients inline, `d'_t` and a reference into the sidecar for the `d'_t × n`
//! displacement DCT coefficients) and the per-stage times. Without a temporal model
//! (single scans, `--method static`) the per-frame displacements themselves go to the
//! sidecar; all-zero displacements (no final refinement) are not stored.

use std::path::{Path, PathBuf};

use glam::{DMat4, DQuat, DVec3};
use mien_mesh::io::{AtomicWriteError, write_atomically};
use mien_mesh::{LengthUnit, RigidTransform, UnitSource};
use serde::{Deserialize, Serialize};

use crate::options::Method;
use crate::registration::{FrameQuality, FrameStatus, Registration, StageTimes};

/// `format` of a result file.
pub const FORMAT_NAME: &str = "mien-registration";
/// The `format_version` this crate writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// File name of the JSON part.
pub const RESULT_JSON: &str = "registration.json";
/// File name of the float32 sidecar.
pub const RESULT_BIN: &str = "registration.bin";
/// `dtype` of every sidecar array: IEEE-754 binary32, little-endian.
pub const DTYPE_F32_LE: &str = "float32-le";
/// The `units` note written into every file.
pub const UNITS_NOTE: &str = "lengths in millimetres; scan_from_model maps the model frame \
    (mm, +y up, +z out of the face) to the scan's own frame converted to mm; codes and DCT \
    coefficients are dimensionless; displacements in mm along the model mesh's unit vertex \
    normals (+ outwards); times in seconds";

/// Why a result file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ResultFileError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} is not a registration result file: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: format is {found:?}, expected {FORMAT_NAME:?}")]
    Format { path: PathBuf, found: String },
    #[error("{path}: format_version {found} is not supported (this mien reads {FORMAT_VERSION})")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: {what} has {found}, expected {expected}")]
    Shape {
        path: PathBuf,
        what: String,
        expected: String,
        found: String,
    },
    #[error("{path}: {what} is not a finite number")]
    NonFinite { path: PathBuf, what: String },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
    #[error("sidecar {path}: {reason}")]
    Sidecar { path: PathBuf, reason: String },
}

/// The rigid pose of one frame, three ways (they agree; the reader checks it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    /// Unit quaternion `[x, y, z, w]` of the rotation.
    pub rotation_xyzw: [f64; 4],
    /// Translation in mm, applied after the rotation.
    pub translation_mm: [f64; 3],
    /// The same transform as a row-major 4×4 matrix: `p_scan = matrix · [p_model, 1]`.
    pub matrix: [[f64; 4]; 4],
}

impl PoseRecord {
    pub fn from_transform(t: &RigidTransform) -> PoseRecord {
        let q = t.rotation.normalize();
        let m = RigidTransform::from_rotation_translation(q, t.translation).to_dmat4();
        let mut matrix = [[0.0; 4]; 4];
        for (r, row) in matrix.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = m.col(c)[r];
            }
        }
        PoseRecord {
            rotation_xyzw: [q.x, q.y, q.z, q.w],
            translation_mm: t.translation.to_array(),
            matrix,
        }
    }

    /// The rigid transform (from the quaternion and translation).
    pub fn transform(&self) -> RigidTransform {
        let [x, y, z, w] = self.rotation_xyzw;
        RigidTransform::from_rotation_translation(
            DQuat::from_xyzw(x, y, z, w),
            DVec3::from_array(self.translation_mm),
        )
    }
}

/// One frame of the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The input's file name (`frame_0007.ply`).
    pub name: String,
    /// Unit of the scan file: `"mm"`, `"cm"` or `"m"`.
    pub source_unit: String,
    /// Whether that unit was detected from the scan's size (`false`: given or declared).
    pub unit_detected: bool,
    /// Where the unit came from: `"detected"`, `"format"` (glTF is metres) or `"override"`.
    pub unit_source: String,
    pub scan_from_model: PoseRecord,
    /// The identity code this frame was decoded with, when it differs from the file's
    /// `identity` (per-frame methods `static` and `encoder`); absent: the file's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identity: Option<Vec<f32>>,
    /// The frame's expression code `b(t)`.
    pub expression: Vec<f32>,
    /// The scan file the frame was registered from (absolute when it could be made
    /// so), for tools that show the registration over it; absent when not recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<PathBuf>,
    pub quality: QualityRecord,
    /// Wall time of the frame's own stages, s.
    pub seconds: f64,
}

/// [`FrameQuality`] as stored: a measure that does not exist (an interpolated frame has
/// no scan to measure against) is `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityRecord {
    pub median_scan_distance_mm: Option<f32>,
    pub matched_fraction: Option<f32>,
    pub status: FrameStatus,
    pub failure: Option<String>,
}

impl QualityRecord {
    pub fn from_quality(q: &FrameQuality) -> QualityRecord {
        QualityRecord {
            median_scan_distance_mm: Some(q.median_scan_distance_mm).filter(|v| v.is_finite()),
            matched_fraction: Some(q.matched_fraction).filter(|v| v.is_finite()),
            status: q.status,
            failure: q.failure.clone(),
        }
    }
}

/// A `rows × cols` float32 array in the sidecar.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ArrayRef {
    /// Byte offset from the start of the sidecar (a multiple of 4).
    pub offset: u64,
    /// `[rows, cols]`, row-major.
    pub shape: [usize; 2],
    /// Always [`DTYPE_F32_LE`].
    pub dtype: String,
}

impl ArrayRef {
    fn byte_len(&self) -> u64 {
        (self.shape[0] as u64) * (self.shape[1] as u64) * 4
    }
}

/// The temporal model of a sequence (§4.2.1): `b(t) = Σ_k Θ[t, k] c_k`,
/// `δ(t) = Σ_k Θ[t, k] e_k` with the orthonormal DCT-II basis `Θ` (F × F).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemporalRecord {
    /// `k` of `d_t = ceil(F / k)`.
    pub k: usize,
    /// Number of expression DCT components `d_t` (rows of `expression_dct`).
    pub d_t: usize,
    /// `d_t × d_exp` coefficients, row k = `c_k`.
    pub expression_dct: Vec<Vec<f32>>,
    /// Number of displacement DCT components `d'_t`.
    pub displacement_d_t: usize,
    /// `d'_t × n` coefficients in the sidecar, row k = `e_k` (one value per vertex).
    pub displacement_dct: ArrayRef,
}

/// The JSON document, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultFile {
    /// Always [`FORMAT_NAME`].
    pub format: String,
    /// Always [`FORMAT_VERSION`].
    pub format_version: u32,
    /// The bundle id (`ict-mae`).
    pub bundle: String,
    pub method: Method,
    /// [`UNITS_NOTE`].
    pub units: String,
    /// Template vertices `n` (9409 for ict-mae).
    pub vertex_count: usize,
    /// Frames `F`.
    pub frame_count: usize,
    /// The sidecar's file name (next to the JSON) and its exact size in bytes; absent when
    /// nothing is stored there.
    pub sidecar: Option<SidecarRecord>,
    /// The sequence's identity code.
    pub identity: Vec<f32>,
    pub frames: Vec<FrameRecord>,
    /// The temporal model, for sequences registered with one.
    pub temporal: Option<TemporalRecord>,
    /// Without a temporal model: `F × n` per-frame displacements (mm) in the sidecar;
    /// absent when every displacement is zero.
    pub displacements: Option<ArrayRef>,
    /// Wall time per stage summed over frames, s.
    pub times: StageTimes,
}

/// Where the sidecar is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SidecarRecord {
    pub file: String,
    pub byte_length: u64,
}

/// A validated result file with its sidecar arrays loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedRegistration {
    pub file: ResultFile,
    /// `d'_t × n` displacement DCT coefficients (with a temporal model).
    pub displacement_dct: Option<Vec<Vec<f32>>>,
    /// `F × n` per-frame displacements (without a temporal model, when stored).
    pub displacements: Option<Vec<Vec<f32>>>,
}

/// `Θ[t, k]` of the orthonormal DCT-II basis of `frames` samples:
/// `s_k cos(π (t + ½) k / F)`, `s_0 = √(1/F)`, `s_k = √(2/F)`.
pub fn dct_theta(t: usize, k: usize, frames: usize) -> f64 {
    let f = frames as f64;
    let s = if k == 0 {
        (1.0 / f).sqrt()
    } else {
        (2.0 / f).sqrt()
    };
    s * (std::f64::consts::PI * (t as f64 + 0.5) * k as f64 / f).cos()
}

/// `Σ_k Θ[t, k] rows[k]`.
fn dct_eval(rows: &[Vec<f32>], t: usize, frames: usize) -> Vec<f32> {
    let len = rows.first().map_or(0, Vec::len);
    let mut out = vec![0.0f64; len];
    for (k, row) in rows.iter().enumerate() {
        let w = dct_theta(t, k, frames);
        for (o, &v) in out.iter_mut().zip(row) {
            *o += w * v as f64;
        }
    }
    out.into_iter().map(|v| v as f32).collect()
}

impl LoadedRegistration {
    /// Frame `t`'s expression code from the DCT coefficients (`b(t) = Σ_k Θ[t,k] c_k`), or
    /// the stored per-frame code without a temporal model.
    pub fn expression_at(&self, t: usize) -> Option<Vec<f32>> {
        let frame = self.file.frames.get(t)?;
        Some(match &self.file.temporal {
            Some(tm) => dct_eval(&tm.expression_dct, t, self.file.frame_count),
            None => frame.expression.clone(),
        })
    }

    /// Frame `t`'s displacement along the normals (mm, one per vertex):
    /// `δ(t) = Σ_k Θ[t,k] e_k`, the stored per-frame values, or zeros.
    pub fn displacement_at(&self, t: usize) -> Option<Vec<f32>> {
        if t >= self.file.frame_count {
            return None;
        }
        let n = self.file.vertex_count;
        Some(match (&self.displacement_dct, &self.displacements) {
            (Some(rows), _) => dct_eval(rows, t, self.file.frame_count),
            (None, Some(per_frame)) => per_frame[t].clone(),
            (None, None) => vec![0.0; n],
        })
    }

    /// The identity code of frame `t` (its own, or the sequence's).
    pub fn identity_at(&self, t: usize) -> Option<&[f32]> {
        let frame = self.file.frames.get(t)?;
        Some(frame.identity.as_deref().unwrap_or(&self.file.identity))
    }

    /// Frame `t`'s `scan_from_model`.
    pub fn scan_from_model(&self, t: usize) -> Option<RigidTransform> {
        Some(self.file.frames.get(t)?.scan_from_model.transform())
    }
}

fn unit_source_name(source: UnitSource) -> &'static str {
    match source {
        UnitSource::Detected => "detected",
        UnitSource::FormatSpecification => "format",
        UnitSource::Override => "override",
    }
}

/// The unit of a [`FrameRecord::source_unit`] symbol.
pub fn parse_unit(symbol: &str) -> Option<LengthUnit> {
    LengthUnit::ALL.into_iter().find(|u| u.symbol() == symbol)
}

/// Builds the JSON document and the sidecar bytes of `registration` (what
/// [`write_result`] writes).
pub fn to_result_file(registration: &Registration) -> (ResultFile, Vec<u8>) {
    let n = registration
        .frames
        .first()
        .map_or(0, |f| f.vertices.len().max(f.displacement.len()));
    let frame_count = registration.frames.len();
    let mut bin: Vec<u8> = Vec::new();
    let mut push = |rows: &mut dyn Iterator<Item = &[f32]>, cols: usize| -> ArrayRef {
        let offset = bin.len() as u64;
        let mut count = 0;
        for row in rows {
            for &v in row {
                bin.extend_from_slice(&v.to_le_bytes());
            }
            count += 1;
        }
        ArrayRef {
            offset,
            shape: [count, cols],
            dtype: DTYPE_F32_LE.to_owned(),
        }
    };
    let temporal = registration.temporal.as_ref().map(|tm| TemporalRecord {
        k: tm.k,
        d_t: tm.expression_dct.len(),
        expression_dct: tm.expression_dct.clone(),
        displacement_d_t: tm.displacement_dct.len(),
        displacement_dct: push(&mut tm.displacement_dct.iter().map(Vec::as_slice), n),
    });
    let any_displacement = registration
        .frames
        .iter()
        .any(|f| f.displacement.iter().any(|&d| d != 0.0));
    let displacements = (temporal.is_none() && any_displacement).then(|| {
        push(
            &mut registration
                .frames
                .iter()
                .map(|f| f.displacement.as_slice()),
            n,
        )
    });
    let frames = registration
        .frames
        .iter()
        .map(|f| FrameRecord {
            name: f.name.clone(),
            source_unit: f.source_unit.symbol().to_owned(),
            unit_detected: f.unit_source == UnitSource::Detected,
            unit_source: unit_source_name(f.unit_source).to_owned(),
            scan_from_model: PoseRecord::from_transform(&f.scan_from_model),
            identity: (f.identity != registration.identity).then(|| f.identity.clone()),
            expression: f.expression.clone(),
            source: None,
            quality: QualityRecord::from_quality(&f.quality),
            seconds: f.seconds,
        })
        .collect();
    let sidecar = (!bin.is_empty()).then(|| SidecarRecord {
        file: RESULT_BIN.to_owned(),
        byte_length: bin.len() as u64,
    });
    let file = ResultFile {
        format: FORMAT_NAME.to_owned(),
        format_version: FORMAT_VERSION,
        bundle: registration.bundle_id.clone(),
        method: registration.method,
        units: UNITS_NOTE.to_owned(),
        vertex_count: n,
        frame_count,
        sidecar,
        identity: registration.identity.clone(),
        frames,
        temporal,
        displacements,
        times: registration.times.clone(),
    };
    (file, bin)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ResultFileError> {
    write_atomically(path, |w| w.write_all(bytes)).map_err(|e| ResultFileError::Write {
        path: path.to_path_buf(),
        source: match e {
            AtomicWriteError::Io(source) | AtomicWriteError::Content(source) => source,
        },
    })
}

/// Checks that `registration` can be written (what [`write_result`] checks first),
/// without writing anything: lets a caller refuse a result before writing other files.
pub fn check_result(registration: &Registration) -> Result<(), ResultFileError> {
    let (file, bin) = to_result_file(registration);
    let json_path = Path::new(RESULT_JSON);
    validate(&file, json_path)?;
    check_arrays(&file, &bin, Path::new(RESULT_BIN))?;
    check_finite_bin(&bin, Path::new(RESULT_BIN))
}

fn check_finite_bin(bin: &[u8], path: &Path) -> Result<(), ResultFileError> {
    match bin
        .chunks_exact(4)
        .position(|c| !f32::from_le_bytes([c[0], c[1], c[2], c[3]]).is_finite())
    {
        Some(i) => Err(ResultFileError::NonFinite {
            path: path.to_path_buf(),
            what: format!("displacement value {i}"),
        }),
        None => Ok(()),
    }
}

/// Writes `dir/registration.bin` (when there is something to store) and then
/// `dir/registration.json`, each atomically; returns the JSON's path. The result is
/// validated as the reader would first, so an unreadable file is never written.
pub fn write_result(dir: &Path, registration: &Registration) -> Result<PathBuf, ResultFileError> {
    write_result_with_sources(dir, registration, &[])
}

/// [`write_result`], recording `sources[t]` as frame `t`'s scan file (`source`).
pub fn write_result_with_sources(
    dir: &Path,
    registration: &Registration,
    sources: &[PathBuf],
) -> Result<PathBuf, ResultFileError> {
    let (mut file, bin) = to_result_file(registration);
    for (record, source) in file.frames.iter_mut().zip(sources) {
        record.source = Some(std::path::absolute(source).unwrap_or_else(|_| source.clone()));
    }
    let json_path = dir.join(RESULT_JSON);
    validate(&file, &json_path)?;
    check_arrays(&file, &bin, &dir.join(RESULT_BIN))?;
    check_finite_bin(&bin, &dir.join(RESULT_BIN))?;
    let json = serde_json::to_vec_pretty(&file).map_err(|source| ResultFileError::Json {
        path: json_path.clone(),
        source,
    })?;
    if !bin.is_empty() {
        write_file(&dir.join(RESULT_BIN), &bin)?;
    }
    write_file(&json_path, &json)?;
    Ok(json_path)
}

/// Reads and validates a result file (the JSON at `json_path` and its sidecar next to it).
pub fn read_result(json_path: &Path) -> Result<LoadedRegistration, ResultFileError> {
    let text = std::fs::read(json_path).map_err(|source| ResultFileError::Read {
        path: json_path.to_path_buf(),
        source,
    })?;
    // Format and version first, so a newer file is refused as such, not as a syntax error.
    #[derive(Deserialize)]
    struct Head {
        format: Option<String>,
        format_version: Option<u32>,
    }
    let json_err = |source| ResultFileError::Json {
        path: json_path.to_path_buf(),
        source,
    };
    let head: Head = serde_json::from_slice(&text).map_err(json_err)?;
    let format = head.format.unwrap_or_default();
    if format != FORMAT_NAME {
        return Err(ResultFileError::Format {
            path: json_path.to_path_buf(),
            found: format,
        });
    }
    let version = head.format_version.unwrap_or(0);
    if version != FORMAT_VERSION {
        return Err(ResultFileError::Version {
            path: json_path.to_path_buf(),
            found: version,
        });
    }
    let file: ResultFile = serde_json::from_slice(&text).map_err(json_err)?;
    validate(&file, json_path)?;

    let bin = match &file.sidecar {
        None => Vec::new(),
        Some(s) => {
            let name = Path::new(&s.file);
            if name.components().count() != 1 || name.file_name().is_none() {
                return Err(ResultFileError::Invalid {
                    path: json_path.to_path_buf(),
                    reason: format!("sidecar.file {:?} is not a plain file name", s.file),
                });
            }
            let path = json_path
                .parent()
                .unwrap_or_else(|| Path::new("."))
                .join(name);
            let bytes =
                std::fs::read(&path).map_err(|source| ResultFileError::Read { path, source })?;
            if bytes.len() as u64 != s.byte_length {
                return Err(ResultFileError::Sidecar {
                    path: json_path.with_file_name(&s.file),
                    reason: format!(
                        "it has {} bytes, the result file says {}",
                        bytes.len(),
                        s.byte_length
                    ),
                });
            }
            bytes
        }
    };
    let bin_path = json_path.with_file_name(
        file.sidecar
            .as_ref()
            .map_or(RESULT_BIN, |s| s.file.as_str()),
    );
    check_arrays(&file, &bin, &bin_path)?;
    let read_rows = |a: &ArrayRef, what: &str| -> Result<Vec<Vec<f32>>, ResultFileError> {
        let start = a.offset as usize;
        let [rows, cols] = a.shape;
        let mut out = Vec::with_capacity(rows);
        for r in 0..rows {
            let row: Vec<f32> = bin[start + 4 * r * cols..start + 4 * (r + 1) * cols]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                return Err(ResultFileError::NonFinite {
                    path: bin_path.clone(),
                    what: format!("{what}[{r}][{j}]"),
                });
            }
            out.push(row);
        }
        Ok(out)
    };
    let displacement_dct = match &file.temporal {
        Some(tm) if tm.displacement_d_t > 0 => Some(read_rows(
            &tm.displacement_dct,
            "temporal.displacement_dct",
        )?),
        _ => None,
    };
    let displacements = match &file.displacements {
        Some(a) => Some(read_rows(a, "displacements")?),
        None => None,
    };
    Ok(LoadedRegistration {
        file,
        displacement_dct,
        displacements,
    })
}

/// Whether `dir` holds a complete result (its `registration.json` and sidecar read back
/// and validate): what a resumed batch run skips.
pub fn is_complete(dir: &Path) -> bool {
    read_result(&dir.join(RESULT_JSON)).is_ok()
}

/// Checks the sidecar references of `file` against the sidecar bytes.
fn check_arrays(file: &ResultFile, bin: &[u8], bin_path: &Path) -> Result<(), ResultFileError> {
    let mut arrays: Vec<(&str, &ArrayRef, usize, usize)> = Vec::new();
    if let Some(tm) = &file.temporal {
        arrays.push((
            "temporal.displacement_dct",
            &tm.displacement_dct,
            tm.displacement_d_t,
            file.vertex_count,
        ));
    }
    if let Some(a) = &file.displacements {
        arrays.push(("displacements", a, file.frame_count, file.vertex_count));
    }
    let shape_err = |what: &str, expected: String, found: String| ResultFileError::Shape {
        path: bin_path.to_path_buf(),
        what: what.to_owned(),
        expected,
        found,
    };
    for (what, a, rows, cols) in arrays {
        if a.dtype != DTYPE_F32_LE {
            return Err(shape_err(
                what,
                format!("dtype {DTYPE_F32_LE:?}"),
                format!("dtype {:?}", a.dtype),
            ));
        }
        if a.shape != [rows, cols] {
            return Err(shape_err(
                what,
                format!("shape [{rows}, {cols}]"),
                format!("shape {:?}", a.shape),
            ));
        }
        let end = a.offset.checked_add(a.byte_len());
        if !a.offset.is_multiple_of(4) || end.is_none_or(|e| e > bin.len() as u64) {
            return Err(ResultFileError::Sidecar {
                path: bin_path.to_path_buf(),
                reason: format!(
                    "{what} (offset {}, {} bytes) lies outside its {} bytes",
                    a.offset,
                    a.byte_len(),
                    bin.len()
                ),
            });
        }
    }
    Ok(())
}

/// Everything of the JSON part that can be checked without the sidecar.
fn validate(file: &ResultFile, path: &Path) -> Result<(), ResultFileError> {
    let shape = |what: String, expected: String, found: String| ResultFileError::Shape {
        path: path.to_path_buf(),
        what,
        expected,
        found,
    };
    let non_finite = |what: String| ResultFileError::NonFinite {
        path: path.to_path_buf(),
        what,
    };
    let invalid = |reason: String| ResultFileError::Invalid {
        path: path.to_path_buf(),
        reason,
    };
    let finite32 = |what: &str, v: &[f32]| match v.iter().position(|x| !x.is_finite()) {
        Some(j) => Err(non_finite(format!("{what}[{j}]"))),
        None => Ok(()),
    };
    if file.frame_count == 0 || file.frames.len() != file.frame_count {
        return Err(shape(
            "frames".into(),
            format!("frame_count = {} (at least 1) entries", file.frame_count),
            format!("{} entries", file.frames.len()),
        ));
    }
    if file.vertex_count == 0 {
        return Err(invalid("vertex_count is 0".into()));
    }
    finite32("identity", &file.identity)?;
    let d_exp = file.frames[0].expression.len();
    for (t, f) in file.frames.iter().enumerate() {
        let what = |field: &str| format!("frames[{t}].{field}");
        if f.expression.len() != d_exp {
            return Err(shape(
                what("expression"),
                format!("{d_exp} values (as frame 0)"),
                format!("{} values", f.expression.len()),
            ));
        }
        finite32(&what("expression"), &f.expression)?;
        if let Some(id) = &f.identity {
            if id.len() != file.identity.len() {
                return Err(shape(
                    what("identity"),
                    format!("{} values (as the file's identity)", file.identity.len()),
                    format!("{} values", id.len()),
                ));
            }
            finite32(&what("identity"), id)?;
        }
        if parse_unit(&f.source_unit).is_none() {
            return Err(invalid(format!(
                "{} = {:?} is not mm, cm or m",
                what("source_unit"),
                f.source_unit
            )));
        }
        if !["detected", "format", "override"].contains(&f.unit_source.as_str())
            || f.unit_detected != (f.unit_source == "detected")
        {
            return Err(invalid(format!(
                "{} = {:?} disagrees with unit_detected = {} (or is not detected, format or override)",
                what("unit_source"),
                f.unit_source,
                f.unit_detected
            )));
        }
        let pose = &f.scan_from_model;
        let numbers = pose
            .rotation_xyzw
            .iter()
            .chain(&pose.translation_mm)
            .chain(pose.matrix.iter().flatten());
        if numbers.into_iter().any(|v| !v.is_finite()) {
            return Err(non_finite(what("scan_from_model")));
        }
        let q = DQuat::from_array(pose.rotation_xyzw);
        if (q.length() - 1.0).abs() > 1e-4 {
            return Err(invalid(format!(
                "{} is not a unit quaternion (norm {})",
                what("scan_from_model.rotation_xyzw"),
                q.length()
            )));
        }
        let expected = pose.transform().to_dmat4();
        let given = DMat4::from_cols_array_2d(&pose.matrix).transpose();
        let worst = (expected - given)
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let scale = 1.0 + DVec3::from_array(pose.translation_mm).abs().max_element();
        if worst > 1e-6 * scale {
            return Err(invalid(format!(
                "{} disagrees with its rotation and translation (by {worst:.3e})",
                what("scan_from_model.matrix")
            )));
        }
        let q_ = &f.quality;
        if q_.median_scan_distance_mm.is_some_and(|v| !v.is_finite())
            || q_.matched_fraction.is_some_and(|v| !v.is_finite())
            || !f.seconds.is_finite()
        {
            return Err(non_finite(what("quality or seconds")));
        }
        if let Some(m) = q_.matched_fraction.filter(|m| !(0.0..=1.0).contains(m)) {
            return Err(invalid(format!(
                "{} = {m} is outside [0, 1]",
                what("quality.matched_fraction"),
            )));
        }
    }
    let t = &file.times;
    if [t.load, t.localize, t.initialize, t.fit, t.refine, t.output]
        .iter()
        .any(|v| !v.is_finite())
    {
        return Err(non_finite("times".into()));
    }
    if let Some(tm) = &file.temporal {
        if tm.k == 0 {
            return Err(invalid("temporal.k is 0".into()));
        }
        if tm.d_t == 0 || tm.d_t > file.frame_count || tm.expression_dct.len() != tm.d_t {
            return Err(shape(
                "temporal.expression_dct".into(),
                format!("d_t = {} rows, 1 ≤ d_t ≤ F = {}", tm.d_t, file.frame_count),
                format!("{} rows", tm.expression_dct.len()),
            ));
        }
        for (k, row) in tm.expression_dct.iter().enumerate() {
            if row.len() != d_exp {
                return Err(shape(
                    format!("temporal.expression_dct[{k}]"),
                    format!("{d_exp} values (the expression dimension)"),
                    format!("{} values", row.len()),
                ));
            }
            finite32(&format!("temporal.expression_dct[{k}]"), row)?;
        }
        if tm.displacement_d_t > file.frame_count {
            return Err(shape(
                "temporal.displacement_d_t".into(),
                format!("at most F = {}", file.frame_count),
                tm.displacement_d_t.to_string(),
            ));
        }
        if file.displacements.is_some() {
            return Err(invalid(
                "a file with a temporal model stores displacements as DCT coefficients only".into(),
            ));
        }
    }
    // A temporal model without the final refinement has d'_t = 0: nothing in the sidecar.
    let needs_sidecar = file
        .temporal
        .as_ref()
        .is_some_and(|tm| tm.displacement_d_t > 0)
        || file.displacements.is_some();
    if needs_sidecar != file.sidecar.is_some() {
        return Err(invalid(if needs_sidecar {
            "the file refers to sidecar arrays but names no sidecar".into()
        } else {
            "the file names a sidecar but refers to no array in it".into()
        }));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::{FrameResult, FrameStatus, TemporalCodes};
    use glam::Vec3;

    const N: usize = 7;

    fn registration(frames: usize, temporal: bool) -> Registration {
        let frames_v: Vec<FrameResult> = (0..frames)
            .map(|t| FrameResult {
                name: format!("frame_{t:04}.ply"),
                source_unit: LengthUnit::Centimetre,
                unit_source: if t == 0 {
                    UnitSource::Override
                } else {
                    UnitSource::Detected
                },
                scan_from_model: RigidTransform::from_rotation_translation(
                    DQuat::from_euler(glam::EulerRot::XYZ, 0.1 * t as f64, 2.0, -0.3),
                    DVec3::new(10.0, -250.0 + t as f64, 1200.5),
                ),
                identity: if temporal {
                    vec![0.5, -1.5e-7, 3.25]
                } else {
                    vec![0.5, t as f32, 3.25]
                },
                expression: vec![0.1 * t as f32, -0.25, 1.0 / 3.0],
                displacement: (0..N).map(|j| 0.01 * (j * (t + 1)) as f32).collect(),
                vertices: vec![Vec3::ZERO; N],
                quality: FrameQuality {
                    median_scan_distance_mm: if t == 1 { f32::NAN } else { 0.31 },
                    matched_fraction: 0.93,
                    status: if t == 1 {
                        FrameStatus::Interpolated
                    } else {
                        FrameStatus::Ok
                    },
                    failure: (t == 1).then(|| "ICP diverged".to_owned()),
                },
                seconds: 0.12,
            })
            .collect();
        Registration {
            bundle_id: "ict-mae".into(),
            method: if temporal {
                Method::Full
            } else {
                Method::Static
            },
            triangles: vec![[0, 1, 2]],
            identity: vec![0.5, -1.5e-7, 3.25],
            temporal: temporal.then(|| TemporalCodes {
                k: 5,
                expression_dct: vec![vec![1.0, 2.0, 3.0]],
                displacement_dct: vec![
                    (0..N).map(|j| j as f32).collect(),
                    (0..N).map(|j| -(j as f32) * 0.5).collect(),
                ],
            }),
            frames: frames_v,
            times: StageTimes {
                load: 0.5,
                fit: 1.25,
                ..Default::default()
            },
        }
    }

    fn scratch(name: &str) -> PathBuf {
        mien_tests::scratch_in(&std::env::temp_dir(), &format!("mien-register-{name}"))
    }

    #[test]
    fn sequence_round_trip_is_exact() {
        let dir = scratch("result-seq");
        let reg = registration(3, true);
        let path = write_result(&dir, &reg).expect("write");
        assert!(dir.join(RESULT_BIN).is_file());
        let loaded = read_result(&path).expect("read");
        let (expected, _) = to_result_file(&reg);
        // f32 arrays read back exactly; f64 pose values to the last bit or so.
        let mut file = loaded.file.clone();
        for (got, want) in file.frames.iter_mut().zip(&expected.frames) {
            let (g, w) = (&got.scan_from_model, &want.scan_from_model);
            let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
            assert!(close(&g.rotation_xyzw, &w.rotation_xyzw));
            assert!(close(&g.translation_mm, &w.translation_mm));
            assert!(close(g.matrix.as_flattened(), w.matrix.as_flattened()));
            got.scan_from_model = w.clone();
        }
        assert_eq!(file, expected);
        assert_eq!(
            loaded.displacement_dct.as_ref(),
            Some(&reg.temporal.as_ref().unwrap().displacement_dct)
        );
        assert!(loaded.displacements.is_none());
        assert!(loaded.file.frames.iter().all(|f| f.identity.is_none()));
        for (t, f) in reg.frames.iter().enumerate() {
            let back = loaded.scan_from_model(t).unwrap();
            assert!(
                (back.to_dmat4() - f.scan_from_model.to_dmat4()).abs_diff_eq(DMat4::ZERO, 1e-9)
            );
            // b(t) = Θ[t,0] c_0 with Θ[t,0] = 1/√3.
            let b = loaded.expression_at(t).unwrap();
            assert!((b[0] - 1.0 / 3f32.sqrt()).abs() < 1e-6);
            let d = loaded.displacement_at(t).unwrap();
            let want = dct_theta(t, 0, 3) * 6.0 - dct_theta(t, 1, 3) * 3.0;
            assert!((d[6] as f64 - want).abs() < 1e-5);
        }
        assert_eq!(
            loaded.file.frames[1].quality.status,
            FrameStatus::Interpolated
        );
        assert_eq!(loaded.file.frames[1].quality.median_scan_distance_mm, None);
        assert_eq!(
            loaded.file.frames[0].quality.median_scan_distance_mm,
            Some(0.31)
        );
        assert!(!loaded.file.frames[0].unit_detected);
        assert!(loaded.file.frames[2].unit_detected);
        assert!(is_complete(&dir));
    }

    #[test]
    fn static_round_trip_keeps_per_frame_displacements() {
        let dir = scratch("result-static");
        let reg = registration(2, false);
        let path = write_result(&dir, &reg).expect("write");
        let loaded = read_result(&path).expect("read");
        assert!(loaded.file.temporal.is_none());
        for (t, f) in reg.frames.iter().enumerate() {
            assert_eq!(loaded.identity_at(t).unwrap(), f.identity.as_slice());
            assert_eq!(loaded.displacement_at(t).unwrap(), f.displacement);
            assert_eq!(loaded.expression_at(t).unwrap(), f.expression);
        }
    }

    #[test]
    fn zero_displacements_need_no_sidecar() {
        let dir = scratch("result-zero");
        let mut reg = registration(1, false);
        reg.frames[0].displacement = vec![0.0; N];
        let path = write_result(&dir, &reg).expect("write");
        assert!(!dir.join(RESULT_BIN).exists());
        let loaded = read_result(&path).expect("read");
        assert_eq!(loaded.displacement_at(0).unwrap(), vec![0.0; N]);
    }

    #[test]
    fn a_temporal_model_without_refinement_needs_no_sidecar() {
        let dir = scratch("result-no-refine");
        let mut reg = registration(3, true);
        for f in &mut reg.frames {
            f.displacement = vec![0.0; N];
        }
        if let Some(tm) = reg.temporal.as_mut() {
            tm.displacement_dct.clear();
        }
        let path = write_result(&dir, &reg).expect("write");
        assert!(!dir.join(RESULT_BIN).exists());
        let loaded = read_result(&path).expect("read");
        for t in 0..3 {
            assert_eq!(loaded.displacement_at(t).unwrap(), vec![0.0; N]);
        }
    }

    #[test]
    fn dct_basis_is_orthonormal() {
        for f in [1, 2, 5, 17] {
            for a in 0..f {
                for b in 0..f {
                    let dot: f64 = (0..f)
                        .map(|t| dct_theta(t, a, f) * dct_theta(t, b, f))
                        .sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((dot - want).abs() < 1e-12, "F={f} {a},{b}: {dot}");
                }
            }
        }
    }

    fn edit_json(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
        let path = dir.join(RESULT_JSON);
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        edit(&mut v);
        std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
        path
    }

    #[test]
    fn damaged_files_are_refused_with_typed_errors() {
        let fresh = |name: &str| {
            let dir = scratch(name);
            write_result(&dir, &registration(3, true)).unwrap();
            dir
        };
        let dir = fresh("bad-version");
        let p = edit_json(&dir, |v| v["format_version"] = 2.into());
        assert!(matches!(
            read_result(&p),
            Err(ResultFileError::Version { found: 2, .. })
        ));
        assert!(!is_complete(&dir));

        let dir = fresh("bad-format");
        let p = edit_json(&dir, |v| v["format"] = "mien-codes".into());
        assert!(matches!(
            read_result(&p),
            Err(ResultFileError::Format { .. })
        ));

        let dir = fresh("bad-shape");
        let p = edit_json(&dir, |v| {
            v["frames"][2]["expression"].as_array_mut().unwrap().pop();
        });
        assert!(matches!(
            read_result(&p),
            Err(ResultFileError::Shape { .. })
        ));

        let dir = fresh("bad-dct-shape");
        let p = edit_json(&dir, |v| {
            v["temporal"]["displacement_dct"]["shape"][1] = 8.into()
        });
        assert!(matches!(
            read_result(&p),
            Err(ResultFileError::Shape { .. })
        ));

        let dir = fresh("bad-matrix");
        let p = edit_json(&dir, |v| {
            v["frames"][0]["scan_from_model"]["matrix"][0][3] = 0.0.into()
        });
        assert!(matches!(
            read_result(&p),
            Err(ResultFileError::Invalid { .. })
        ));

        let dir = fresh("bad-null");
        let p = edit_json(&dir, |v| v["identity"][1] = serde_json::Value::Null);
        assert!(matches!(read_result(&p), Err(ResultFileError::Json { .. })));

        let dir = fresh("short-bin");
        let bin = dir.join(RESULT_BIN);
        let bytes = std::fs::read(&bin).unwrap();
        std::fs::write(&bin, &bytes[..bytes.len() - 4]).unwrap();
        assert!(matches!(
            read_result(&dir.join(RESULT_JSON)),
            Err(ResultFileError::Sidecar { .. })
        ));

        let dir = fresh("nan-bin");
        let bin = dir.join(RESULT_BIN);
        let mut bytes = std::fs::read(&bin).unwrap();
        bytes[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
        std::fs::write(&bin, &bytes).unwrap();
        assert!(matches!(
            read_result(&dir.join(RESULT_JSON)),
            Err(ResultFileError::NonFinite { .. })
        ));

        let dir = fresh("missing-bin");
        std::fs::remove_file(dir.join(RESULT_BIN)).unwrap();
        assert!(matches!(
            read_result(&dir.join(RESULT_JSON)),
            Err(ResultFileError::Read { .. })
        ));

        let dir = scratch("empty-json");
        std::fs::write(dir.join(RESULT_JSON), b"").unwrap();
        assert!(matches!(
            read_result(&dir.join(RESULT_JSON)),
            Err(ResultFileError::Json { .. })
        ));
    }

    #[test]
    fn a_non_finite_result_is_not_written() {
        let dir = scratch("result-nan");
        let mut reg = registration(2, true);
        reg.identity[0] = f32::NAN;
        assert!(matches!(
            write_result(&dir, &reg),
            Err(ResultFileError::NonFinite { .. })
        ));
        assert!(!dir.join(RESULT_JSON).exists() && !dir.join(RESULT_BIN).exists());
    }
}
