//! The result of a registration: per-frame meshes in template topology and the compact
//! spatiotemporal representation they come from (thesis §4.2.2, "Sequence Representation").

use glam::Vec3;
use mien_mesh::{LengthUnit, RigidTransform, TriangleMesh, UnitSource};
use serde::{Deserialize, Serialize};

use crate::options::Method;

/// Whether a frame was fitted from its own scan or recovered from its neighbours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameStatus {
    /// Registered from its own scan.
    Ok,
    /// Its scan failed (unreadable, no face, localisation off, ICP diverged): pose and
    /// codes were interpolated from the nearest good frames (§4.3.4).
    Interpolated,
}

/// How well a frame's registration explains its scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameQuality {
    /// Median distance (mm) from the registered face-region vertices to the scan surface,
    /// over the vertices that have a scan point within the correspondence radius.
    pub median_scan_distance_mm: f32,
    /// Fraction of face-region vertices with a scan point within the correspondence
    /// radius (the rest lie over holes or outside the scan).
    pub matched_fraction: f32,
    pub status: FrameStatus,
    /// Why the frame failed, when it did.
    pub failure: Option<String>,
}

/// One registered frame.
#[derive(Debug, Clone)]
pub struct FrameResult {
    /// The input's name (its file name, e.g. `frame_0007.ply`).
    pub name: String,
    /// Unit of the scan file and whether it was detected or chosen.
    pub source_unit: LengthUnit,
    pub unit_source: UnitSource,
    /// Maps the model frame (mm, +y up, +z out of the face) to the scan's frame (mm).
    pub scan_from_model: RigidTransform,
    /// The identity code this frame was decoded with: the sequence's, or the frame's own
    /// under [`Method::Static`] and [`Method::EncoderOnly`].
    pub identity: Vec<f32>,
    /// This frame's expression code (the temporal model evaluated at this frame).
    pub expression: Vec<f32>,
    /// Final-refinement displacement of each template vertex along its model normal
    /// (mm, + outwards); zeros without the final refinement.
    pub displacement: Vec<f32>,
    /// The registered mesh in template order, in the scan's frame, mm.
    pub vertices: Vec<Vec3>,
    pub quality: FrameQuality,
    /// Wall time spent on this frame's own stages, s.
    pub seconds: f64,
}

/// The temporal model of a sequence (absent for a single scan): `b(t) = Σ_k Θ[t, k] c_k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemporalCodes {
    /// `k` of `d_t = ceil(F / k)`.
    pub k: usize,
    /// `d_t × d_exp` DCT coefficients of the expression code, row k = `c_k`.
    pub expression_dct: Vec<Vec<f32>>,
    /// `d'_t × n` DCT coefficients of the displacements, row k = coefficient k of every vertex.
    pub displacement_dct: Vec<Vec<f32>>,
}

/// Wall time per stage summed over frames, s.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    pub load: f64,
    pub localize: f64,
    pub initialize: f64,
    pub fit: f64,
    pub refine: f64,
    pub output: f64,
}

impl StageTimes {
    pub fn total(&self) -> f64 {
        self.load + self.localize + self.initialize + self.fit + self.refine + self.output
    }
}

/// The result of [`crate::Registrar::register`].
#[derive(Debug, Clone)]
pub struct Registration {
    pub bundle_id: String,
    pub method: Method,
    /// Template triangles (the topology of every frame's mesh).
    pub triangles: Vec<[u32; 3]>,
    /// One identity code for the whole sequence (the mean of the frames' own codes under
    /// [`Method::Static`] and [`Method::EncoderOnly`]).
    pub identity: Vec<f32>,
    /// The temporal model, for sequences of more than one frame.
    pub temporal: Option<TemporalCodes>,
    pub frames: Vec<FrameResult>,
    pub times: StageTimes,
}

impl Registration {
    /// Frame `i` as a mesh in its scan's frame (mm) with recomputed normals.
    pub fn frame_mesh(&self, i: usize) -> Option<TriangleMesh> {
        let f = self.frames.get(i)?;
        let mut mesh = TriangleMesh {
            positions: f.vertices.clone(),
            triangles: self.triangles.clone(),
            ..TriangleMesh::default()
        };
        mesh.recompute_normals().ok()?;
        Some(mesh)
    }

    /// Number of frames recovered by interpolation.
    pub fn interpolated_count(&self) -> usize {
        self.frames
            .iter()
            .filter(|f| f.quality.status == FrameStatus::Interpolated)
            .count()
    }
}
