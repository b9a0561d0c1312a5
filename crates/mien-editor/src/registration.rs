//! A registration as the editor shows it: per frame, the registered face in template
//! topology over its scan (mm, both moved into the face frame of the first good frame,
//! so the face stands upright and looks along +z whatever the scanner's axes; a
//! sequence keeps its head motion relative to that frame), the per-vertex distance to the
//! scan (the heatmap), the frame's codes and its refinement detail; built from a
//! finished [`mien_register::Registration`] or read back from an output folder
//! (`registration.json` + one PLY per frame, as `mien register` writes it).
//!
//! Plain data without GPU or UI types. Must not depend on egui or the model worker.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context as _, anyhow, bail};
use glam::Vec3;
use mien_mesh::{RigidTransform, TriangleMesh};
use mien_model::{CodeSpace, Codes};
use mien_register::{FrameResult, FrameStatus, Method, Registration, Scan, StageTimes};

use crate::detail_layer::DetailLayer;
use crate::document::{MeshEntry, MeshSource, UnitInfo, UnitSetting, next_entry_id};

/// Scan distances are searched up to this far, mm; a vertex without scan within it (over
/// a hole, or outside the scan) gets this value, the top of the colour map.
pub const SCAN_DISTANCE_CAP_MM: f32 = 5.0;

/// Top of the scan-distance heatmap's colour range, mm (fixed, so frames compare).
pub const SCAN_DISTANCE_RANGE_MM: f32 = 2.0;

/// What the view draws of one frame; its codes, quality and name are in
/// [`RegistrationView::result`].
#[derive(Debug, Clone)]
pub struct RegisteredFrame {
    /// The registered face, template order, display frame ([`RegistrationView::display_from_scan`]), mm.
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// Per-vertex distance to the scan surface, mm, capped at [`SCAN_DISTANCE_CAP_MM`];
    /// empty when the scan is not at hand.
    pub scan_distance_mm: Vec<f32>,
    /// The scan in the display frame (absent for an unreadable frame or a folder read
    /// without its scans).
    pub scan: Option<Arc<MeshEntry>>,
}

/// A registration in the editor.
#[derive(Debug, Clone)]
pub struct RegistrationView {
    /// Unique per view (the heatmap and the viewport key on it).
    pub id: u64,
    pub bundle_id: String,
    pub method: Method,
    /// The template-topology mesh the registered frames are drawn with (frame 0).
    pub entry: Arc<MeshEntry>,
    /// Maps the scans' frame (mm) to the display frame: the model frame of the first good
    /// frame (+y up, +z out of the face).
    pub display_from_scan: RigidTransform,
    pub frames: Vec<RegisteredFrame>,
    /// The scans, in frame order (what a session stores to show them again).
    pub scan_paths: Vec<PathBuf>,
    /// How the scans' units were chosen.
    pub units: UnitSetting,
    /// The output folder holding `registration.json` and the frames' PLYs.
    pub folder: Option<PathBuf>,
    pub times: StageTimes,
    /// The registration itself (for the sequence GLB).
    pub source: Arc<Registration>,
}

impl RegistrationView {
    /// Builds the view of a finished registration; `scans[t]` is frame `t`'s scan when it
    /// could be read.
    pub fn from_registration(
        reg: Arc<Registration>,
        scans: &[Option<&Scan>],
        scan_paths: Vec<PathBuf>,
        units: UnitSetting,
        folder: Option<PathBuf>,
    ) -> anyhow::Result<Self> {
        if reg.frames.is_empty() {
            bail!("the registration has no frames");
        }
        let reference = reg
            .frames
            .iter()
            .find(|f| f.quality.status == FrameStatus::Ok)
            .unwrap_or(&reg.frames[0]);
        let display_from_scan = reference.scan_from_model.inverse();
        let mut frames = Vec::with_capacity(reg.frames.len());
        for (t, f) in reg.frames.iter().enumerate() {
            let scan = scans.get(t).copied().flatten();
            let mut positions = f.vertices.clone();
            display_from_scan.apply_in_place(&mut positions);
            let mut frame = RegisteredFrame {
                positions,
                normals: Vec::new(),
                scan_distance_mm: Vec::new(),
                scan: scan.map(|s| Arc::new(scan_entry(s, &display_from_scan))),
            };
            frame.normals = normals_of(&frame.positions, &reg.triangles)?;
            if let Some(s) = scan {
                // Distances in the scan's own frame (a rigid move keeps them).
                frame.scan_distance_mm = scan_distances(&f.vertices, s);
            }
            frames.push(frame);
        }
        Ok(Self {
            id: next_entry_id(),
            bundle_id: reg.bundle_id.clone(),
            method: reg.method,
            entry: Arc::new(template_entry(&frames[0], &reg.triangles, &reg.bundle_id)),
            display_from_scan,
            frames,
            scan_paths,
            units,
            folder,
            times: reg.times.clone(),
            source: reg,
        })
    }

    /// Reads an output folder (`registration.json` and the frames' PLYs, see
    /// [`mien_register::read_output_folder`]); the scans, `scan_paths` when given (one
    /// per frame) or else those the result file records, are loaded to show them and
    /// their distances (a scan that cannot be read any more is left out).
    pub fn read_folder(
        folder: &Path,
        scan_paths: &[PathBuf],
        units: UnitSetting,
    ) -> anyhow::Result<Self> {
        let read = mien_register::read_output_folder(folder)
            .with_context(|| format!("could not read the registration in {}", folder.display()))?;
        let reg = read.registration;
        let recorded: Vec<PathBuf> = read.sources.iter().flatten().cloned().collect();
        let scan_paths = if scan_paths.is_empty() && recorded.len() == reg.frames.len() {
            recorded
        } else {
            scan_paths.to_vec()
        };
        if !scan_paths.is_empty() && scan_paths.len() != reg.frames.len() {
            bail!(
                "{} frames in the registration, {} scans given",
                reg.frames.len(),
                scan_paths.len()
            );
        }
        // In the unit each frame was registered in, so the scan lies where it did.
        let scans: Vec<Option<Scan>> = scan_paths
            .iter()
            .zip(&reg.frames)
            .map(|(p, f)| {
                mien_register::load_scan(p, mien_mesh::UnitChoice::Fixed(f.source_unit)).ok()
            })
            .collect();
        let refs: Vec<Option<&Scan>> = scans.iter().map(Option::as_ref).collect();
        Self::from_registration(
            Arc::new(reg),
            &refs,
            scan_paths,
            units,
            Some(folder.to_path_buf()),
        )
    }

    pub fn frame(&self, t: usize) -> Option<&RegisteredFrame> {
        self.frames.get(t)
    }

    /// Frame `t` as registered: name, codes, displacements, quality, time.
    pub fn result(&self, t: usize) -> Option<&FrameResult> {
        self.source.frames.get(t)
    }

    /// Number of frames recovered by interpolation.
    pub fn interpolated_count(&self) -> usize {
        self.source.interpolated_count()
    }

    /// Median over frames of the per-frame median scan distance, mm.
    pub fn median_scan_distance_mm(&self) -> Option<f32> {
        let mut v: Vec<f32> = self
            .source
            .frames
            .iter()
            .filter_map(median_scan_distance_mm)
            .collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f32::total_cmp);
        Some(v[v.len() / 2])
    }

    /// The codes of frame `t` in `space`: its identity and expression, every other factor
    /// at the prior mean. Refused when the factors do not match the registration's model.
    pub fn codes_of_frame(
        &self,
        space: &Arc<CodeSpace>,
        t: usize,
        with_expression: bool,
        base: &Codes,
    ) -> anyhow::Result<Codes> {
        let f = self
            .result(t)
            .ok_or_else(|| anyhow!("the registration has no frame {t}"))?;
        let mut codes = if Arc::ptr_eq(base.space(), space) || base.space() == space {
            base.clone()
        } else {
            space.prior_mean()
        };
        codes
            .set_factor("identity", &f.identity)
            .context("the registered identity does not fit the open model")?;
        if with_expression {
            codes
                .set_factor("expression", &f.expression)
                .context("the registered expression does not fit the open model")?;
        }
        Ok(codes)
    }

    /// Frame `t`'s refinement displacements as a detail layer.
    pub fn detail_of_frame(&self, t: usize) -> anyhow::Result<DetailLayer> {
        let f = self
            .result(t)
            .ok_or_else(|| anyhow!("the registration has no frame {t}"))?;
        DetailLayer::new(
            format!("{} (frame {})", f.name, t + 1),
            f.displacement.clone(),
        )
        .context("the registration's detail is invalid")
    }
}

/// A frame's median scan distance, mm, when it was measured (an interpolated frame
/// without a usable scan has none).
pub fn median_scan_distance_mm(frame: &FrameResult) -> Option<f32> {
    Some(frame.quality.median_scan_distance_mm).filter(|v| v.is_finite())
}

/// Unit vertex normals of `positions` over `triangles`.
fn normals_of(positions: &[Vec3], triangles: &[[u32; 3]]) -> anyhow::Result<Vec<Vec3>> {
    let mut normals = vec![Vec3::ZERO; positions.len()];
    mien_mesh::compute_vertex_normals(positions, triangles, &mut normals)
        .context("could not compute the normals of a registered frame")?;
    Ok(normals)
}

/// Distance from each vertex to the scan surface, mm, capped at [`SCAN_DISTANCE_CAP_MM`].
pub fn scan_distances(positions: &[Vec3], scan: &Scan) -> Vec<f32> {
    let bvh = scan.target.bvh();
    positions
        .iter()
        .map(|p| {
            bvh.closest_point_within(*p, SCAN_DISTANCE_CAP_MM)
                .map_or(SCAN_DISTANCE_CAP_MM, |h| h.distance())
        })
        .collect()
}

/// The scan as a document mesh entry (mm), moved by `display_from_scan`.
fn scan_entry(scan: &Scan, display_from_scan: &RigidTransform) -> MeshEntry {
    let mut mesh = scan.mesh.clone();
    display_from_scan.apply_in_place(&mut mesh.positions);
    mesh.normals = Some(
        scan.normals
            .iter()
            .map(|n| display_from_scan.apply_to_direction(*n))
            .collect(),
    );
    let mut entry = MeshEntry::new(
        scan.name.clone(),
        MeshSource::Builtin("registered scan"),
        mesh,
        UnitInfo {
            setting: UnitSetting::Auto,
            detected: Some(scan.source_unit),
            declared_by: None,
            builtin: false,
            applied: scan.source_unit,
        },
    );
    entry.warnings = scan.warnings.clone();
    entry
}

/// The mesh entry that draws the registered frames (topology of the template).
fn template_entry(frame: &RegisteredFrame, triangles: &[[u32; 3]], bundle: &str) -> MeshEntry {
    let mesh = TriangleMesh {
        positions: frame.positions.clone(),
        normals: Some(frame.normals.clone()),
        triangles: triangles.to_vec(),
        ..TriangleMesh::default()
    };
    MeshEntry::new(
        format!("registration ({bundle})"),
        MeshSource::Builtin("registration"),
        mesh,
        UnitInfo::builtin(),
    )
}
