//! The output folder of a registration, as `mien register` writes it and the editor
//! reads it back: one binary PLY per frame in template topology, in the frame's scan
//! frame (mm), named after the input (`frame_0007.ply` → `frame_0007.ply`), then the
//! result file (`registration.json` + sidecar, `docs/registration-format.md`), last, so
//! that a complete `registration.json` means a complete folder.
//! [`read_output_folder`] reads such a folder back into a [`Registration`].

use std::path::{Path, PathBuf};

use mien_mesh::{LengthUnit, LoadOptions, PlyEncoding, PlyWriteOptions, UnitChoice, UnitSource};

use crate::registration::{FrameQuality, FrameResult, Registration, TemporalCodes};
use crate::result_file::{self, RESULT_JSON, ResultFileError};

/// Why an output folder could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum OutputFolderError {
    #[error("cannot create the output folder {path}: {source}")]
    CreateFolder {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("frame {frame} has no valid mesh")]
    Frame { frame: usize },
    #[error("cannot write {path}: {message}")]
    Mesh { path: PathBuf, message: String },
    #[error("cannot read {path}: {message}")]
    ReadMesh { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Mismatch { path: PathBuf, message: String },
    #[error(transparent)]
    Result(#[from] ResultFileError),
}

/// The PLY file name of input `name` (its stem + `.ply`).
pub fn frame_file_name(name: &str) -> String {
    let stem = Path::new(name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "frame".to_owned());
    format!("{stem}.ply")
}

/// Writes every frame's mesh and then the result file into `out`, recording `sources[t]`
/// as frame `t`'s scan file (may be empty); returns the path of `registration.json`.
/// The result is checked first: an invalid result writes nothing.
pub fn write_output_folder(
    out: &Path,
    reg: &Registration,
    sources: &[PathBuf],
) -> Result<PathBuf, OutputFolderError> {
    result_file::check_result(reg)?;
    std::fs::create_dir_all(out).map_err(|source| OutputFolderError::CreateFolder {
        path: out.to_path_buf(),
        source,
    })?;
    let ply = PlyWriteOptions {
        encoding: PlyEncoding::BinaryLittleEndian,
        units: LengthUnit::Millimetre,
    };
    for (i, frame) in reg.frames.iter().enumerate() {
        let mesh = reg
            .frame_mesh(i)
            .ok_or(OutputFolderError::Frame { frame: i })?;
        let target = out.join(frame_file_name(&frame.name));
        mien_mesh::save_ply(&target, &mesh, &ply).map_err(|e| OutputFolderError::Mesh {
            path: target.clone(),
            message: e.to_string(),
        })?;
    }
    Ok(result_file::write_result_with_sources(out, reg, sources)?)
}

/// An output folder read back.
#[derive(Debug, Clone)]
pub struct OutputFolder {
    pub registration: Registration,
    /// Each frame's scan file, where the result file records it.
    pub sources: Vec<Option<PathBuf>>,
}

/// Reads an output folder back: `registration.json` (validated, with its sidecar) and
/// every frame's PLY, which must hold the file's vertex count in frame 0's topology.
pub fn read_output_folder(dir: &Path) -> Result<OutputFolder, OutputFolderError> {
    let json = dir.join(RESULT_JSON);
    let loaded = result_file::read_result(&json)?;
    let file = &loaded.file;
    let mismatch = |path: &Path, message: String| OutputFolderError::Mismatch {
        path: path.to_path_buf(),
        message,
    };
    let mut frames = Vec::with_capacity(file.frames.len());
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for (t, record) in file.frames.iter().enumerate() {
        let ply = dir.join(frame_file_name(&record.name));
        let mesh = mien_mesh::load_mesh(
            &ply,
            &LoadOptions {
                units: UnitChoice::Fixed(LengthUnit::Millimetre),
                ..LoadOptions::default()
            },
        )
        .map_err(|e| OutputFolderError::ReadMesh {
            path: ply.clone(),
            message: e.to_string(),
        })?
        .mesh;
        if mesh.positions.len() != file.vertex_count {
            return Err(mismatch(
                &ply,
                format!(
                    "{} vertices, the result file says {}",
                    mesh.positions.len(),
                    file.vertex_count
                ),
            ));
        }
        if t == 0 {
            triangles = mesh.triangles.clone();
        } else if mesh.triangles != triangles {
            return Err(mismatch(&ply, "not in the topology of frame 0".into()));
        }
        let missing = |what: &str| mismatch(&json, format!("frame {t} has no {what}"));
        frames.push(FrameResult {
            name: record.name.clone(),
            source_unit: result_file::parse_unit(&record.source_unit)
                .ok_or_else(|| missing("known source unit"))?,
            unit_source: match record.unit_source.as_str() {
                "format" => UnitSource::FormatSpecification,
                "override" => UnitSource::Override,
                _ => UnitSource::Detected,
            },
            scan_from_model: record.scan_from_model.transform(),
            identity: loaded
                .identity_at(t)
                .ok_or_else(|| missing("identity"))?
                .to_vec(),
            expression: loaded
                .expression_at(t)
                .ok_or_else(|| missing("expression"))?,
            displacement: loaded
                .displacement_at(t)
                .ok_or_else(|| missing("displacement"))?,
            vertices: mesh.positions,
            quality: FrameQuality {
                median_scan_distance_mm: record.quality.median_scan_distance_mm.unwrap_or(f32::NAN),
                matched_fraction: record.quality.matched_fraction.unwrap_or(f32::NAN),
                status: record.quality.status,
                failure: record.quality.failure.clone(),
            },
            seconds: record.seconds,
        });
    }
    let sources = file.frames.iter().map(|f| f.source.clone()).collect();
    let registration = Registration {
        bundle_id: file.bundle.clone(),
        method: file.method,
        triangles,
        identity: file.identity.clone(),
        temporal: file.temporal.as_ref().map(|tm| TemporalCodes {
            k: tm.k,
            expression_dct: tm.expression_dct.clone(),
            displacement_dct: loaded.displacement_dct.clone().unwrap_or_default(),
        }),
        frames,
        times: file.times.clone(),
    };
    Ok(OutputFolder {
        registration,
        sources,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_files_are_named_after_the_input() {
        assert_eq!(frame_file_name("frame_0007.obj"), "frame_0007.ply");
        assert_eq!(frame_file_name("scan.ply"), "scan.ply");
        assert_eq!(frame_file_name(""), "frame.ply");
    }
}
