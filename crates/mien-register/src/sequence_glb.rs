//! A registered sequence as one GLB: the per-frame meshes compressed onto the DCT-II
//! temporal basis as morph targets, a weight animation that plays them back, and the
//! rigid head motion as the node's rotation and translation animation
//! (`docs/registration-format.md`, "Sequence GLB", gives the exact form).
//!
//! For frames `t = 0..F−1` let `X_t` be frame `t`'s mesh in the model frame,
//! `X_t = scan_from_model_t⁻¹(vertices_t) = x_t(identity, b(t)) + δ_t n_t`, and `Θ` the
//! orthonormal DCT-II basis (`Θ[t,k] = s_k cos(π (t + ½) k / F)`). Its coefficients
//! `Y_k = Σ_t Θ[t,k] X_t` give `X_t = Σ_{k<F} Θ[t,k] Y_k` exactly; the GLB keeps the first
//! `K` (the temporal model's `max(d_t, d'_t)` by default, all `F` without one):
//! `X_t ≈ X̄ + Σ_{k=1}^{K−1} w_k(t) s_k Y_k` with `X̄` the mean mesh and
//! `w_k(t) = cos(π (t + ½) k / F)`. Blender (3.4) clamps a shape key's value to its slider
//! range, which its glTF importer widens only from the first key, so negative weights
//! would be lost: each component is therefore written over its range,
//! `u_k(t) = (w_k(t) − lo_k) / (hi_k − lo_k) ∈ [0, 1]` with `lo_k`/`hi_k` the least and
//! largest `w_k(t)`, morph delta `M_k = (hi_k − lo_k) s_k Y_k`, and base
//! `P = X̄ + Σ_k lo_k s_k Y_k` (the mesh with every weight zero); the mesh's default
//! weights are frame 0's, so a viewer that ignores the animation shows frame 0. The node
//! carries `scan_from_model_t` (frame 0's as its rest pose), so the GLB plays in the
//! scans' frame; [`SequenceGlbOptions::rigid_motion`] off leaves it in the model frame.
//!
//! A single scan (F = 1) is the static registered mesh in its scan's frame: no target, no
//! animation. [`SequenceMorphs::reconstruction_error`] measures what the morph
//! representation loses against the per-frame meshes.

use std::path::Path;

use glam::{DVec3, Quat, Vec3};
use mien_gltf::{
    GltfError, GltfExport, GltfOptions, MorphTarget, NodeAnimation, NodePose, WeightAnimation,
};
use mien_mesh::{RigidTransform, TriangleMesh};

use crate::registration::Registration;
use crate::result_file::dct_theta;

/// Options of [`write_sequence_glb`].
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceGlbOptions {
    /// Frames per second of the animation: frame `t` is keyed at `t / fps` s.
    pub fps: f32,
    /// DCT components `K` kept (the base plus `K − 1` morph targets); `None`: the
    /// temporal model's `max(d_t, d'_t)`, or every frame without a temporal model. At
    /// most F.
    pub components: Option<usize>,
    /// Animate the node with the rigid head motion (`scan_from_model`), so the GLB plays
    /// in the scans' frame; off: the face stays in the model frame (+y up, +z forward).
    pub rigid_motion: bool,
    /// Name of the glTF mesh, node and animation.
    pub name: String,
    /// Material and storage settings (mien-gltf's defaults).
    pub gltf: GltfOptions,
}

impl Default for SequenceGlbOptions {
    fn default() -> Self {
        SequenceGlbOptions {
            fps: 30.0,
            components: None,
            rigid_motion: true,
            name: "mien_registration".to_owned(),
            gltf: GltfOptions::default(),
        }
    }
}

/// Why the GLB could not be built or written.
#[derive(Debug, thiserror::Error)]
pub enum SequenceGlbError {
    #[error("the registration has no frames")]
    NoFrames,
    #[error("frame {frame} has {found} vertices, frame 0 has {expected}")]
    VertexCount {
        frame: usize,
        expected: usize,
        found: usize,
    },
    #[error("invalid option: {0}")]
    Option(String),
    #[error("cannot export the sequence GLB: {0}")]
    Gltf(#[from] GltfError),
}

/// The morph representation of a sequence, in the model frame (mm).
#[derive(Debug, Clone)]
pub struct SequenceMorphs {
    /// The base mesh `P` (every weight zero), model frame, mm; for F = 1 the frame's mesh
    /// in its scan's frame.
    pub base: TriangleMesh,
    /// `K − 1` targets (absolute positions `P + M_k`), named `dct_01`, `dct_02`...
    pub targets: Vec<MorphTarget>,
    /// `F × (K − 1)` weights `u_k(t)`, each in [0, 1].
    pub weights: Vec<Vec<f32>>,
    /// The node pose of each frame (`scan_from_model_t`, or identity without rigid
    /// motion).
    pub poses: Vec<RigidTransform>,
    /// Components kept (K).
    pub components: usize,
}

/// Reconstruction error of the morph representation against the per-frame meshes, mm,
/// over every vertex of every frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReconstructionError {
    pub max_mm: f32,
    pub median_mm: f32,
}

/// What [`write_sequence_glb`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceGlbReport {
    pub frames: usize,
    pub components: usize,
    pub morph_targets: usize,
    pub error: ReconstructionError,
}

/// The default K of `registration` (see [`SequenceGlbOptions::components`]).
pub fn default_components(registration: &Registration) -> usize {
    let f = registration.frames.len();
    match &registration.temporal {
        Some(tm) => tm
            .expression_dct
            .len()
            .max(tm.displacement_dct.len())
            .clamp(1, f.max(1)),
        None => f,
    }
}

/// Builds the morph representation of `registration` (see the module documentation).
pub fn sequence_morphs(
    registration: &Registration,
    options: &SequenceGlbOptions,
) -> Result<SequenceMorphs, SequenceGlbError> {
    let f = registration.frames.len();
    if f == 0 {
        return Err(SequenceGlbError::NoFrames);
    }
    let n = registration.frames[0].vertices.len();
    for (t, frame) in registration.frames.iter().enumerate() {
        if frame.vertices.len() != n {
            return Err(SequenceGlbError::VertexCount {
                frame: t,
                expected: n,
                found: frame.vertices.len(),
            });
        }
    }
    if !(options.fps.is_finite() && options.fps > 0.0) {
        return Err(SequenceGlbError::Option(format!(
            "fps must be a positive number, got {}",
            options.fps
        )));
    }
    let mesh = |positions: Vec<Vec3>| TriangleMesh {
        positions,
        triangles: registration.triangles.clone(),
        ..TriangleMesh::default()
    };
    if f == 1 {
        return Ok(SequenceMorphs {
            base: mesh(registration.frames[0].vertices.clone()),
            targets: Vec::new(),
            weights: vec![Vec::new()],
            poses: vec![RigidTransform::IDENTITY],
            components: 1,
        });
    }
    let k_total = options
        .components
        .unwrap_or_else(|| default_components(registration));
    if k_total == 0 || k_total > f {
        return Err(SequenceGlbError::Option(format!(
            "components must be between 1 and the frame count {f}, got {k_total}"
        )));
    }
    // Model-frame meshes X_t, in f64.
    let model_frame: Vec<Vec<DVec3>> = registration
        .frames
        .iter()
        .map(|fr| {
            let model_from_scan = fr.scan_from_model.inverse();
            fr.vertices
                .iter()
                .map(|&v| model_from_scan.apply_f64(v.as_dvec3()))
                .collect()
        })
        .collect();
    // Y_k = Σ_t Θ[t,k] X_t.
    let coefficient = |k: usize| -> Vec<DVec3> {
        let mut y = vec![DVec3::ZERO; n];
        for (t, x) in model_frame.iter().enumerate() {
            let w = dct_theta(t, k, f);
            for (yj, &xj) in y.iter_mut().zip(x) {
                *yj += w * xj;
            }
        }
        y
    };
    let s = (2.0 / f as f64).sqrt();
    let mean: Vec<DVec3> = coefficient(0)
        .into_iter()
        .map(|y| y / (f as f64).sqrt())
        .collect();
    let mut base = mean;
    let mut deltas: Vec<Vec<DVec3>> = Vec::with_capacity(k_total - 1);
    let mut weights = vec![Vec::with_capacity(k_total - 1); f];
    for k in 1..k_total {
        let w: Vec<f64> = (0..f).map(|t| dct_theta(t, k, f) / s).collect();
        let lo = w.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let range = hi - lo;
        let y = coefficient(k);
        for (b, &yj) in base.iter_mut().zip(&y) {
            *b += lo * s * yj;
        }
        deltas.push(y.into_iter().map(|yj| range * s * yj).collect());
        for (t, wt) in w.iter().enumerate() {
            weights[t].push(((wt - lo) / range).clamp(0.0, 1.0) as f32);
        }
    }
    let targets = deltas
        .iter()
        .enumerate()
        .map(|(i, d)| MorphTarget {
            name: format!("dct_{:02}", i + 1),
            positions: base
                .iter()
                .zip(d)
                .map(|(&b, &dj)| (b + dj).as_vec3())
                .collect(),
        })
        .collect();
    let poses = registration
        .frames
        .iter()
        .map(|fr| {
            if options.rigid_motion {
                fr.scan_from_model
            } else {
                RigidTransform::IDENTITY
            }
        })
        .collect();
    Ok(SequenceMorphs {
        base: mesh(base.into_iter().map(DVec3::as_vec3).collect()),
        targets,
        weights,
        poses,
        components: k_total,
    })
}

impl SequenceMorphs {
    /// Frame `t` as the GLB plays it (model frame mesh through the node pose), mm.
    pub fn reconstruct(&self, t: usize) -> Option<Vec<Vec3>> {
        let weights = self.weights.get(t)?;
        let pose = self.poses.get(t)?;
        let mut out: Vec<Vec3> = self.base.positions.clone();
        for (target, &w) in self.targets.iter().zip(weights) {
            for ((o, &p), &b) in out
                .iter_mut()
                .zip(&target.positions)
                .zip(&self.base.positions)
            {
                *o += w * (p - b);
            }
        }
        pose.apply_in_place(&mut out);
        Some(out)
    }

    /// The error of [`Self::reconstruct`] against each frame's registered vertices (in
    /// the scan's frame; without rigid motion, against the model-frame meshes).
    pub fn reconstruction_error(&self, registration: &Registration) -> ReconstructionError {
        let mut errors: Vec<f32> = Vec::new();
        for (t, frame) in registration.frames.iter().enumerate() {
            let Some(got) = self.reconstruct(t) else {
                continue;
            };
            let single = self.targets.is_empty() && registration.frames.len() == 1;
            let to_node = if single || self.poses[t] != RigidTransform::IDENTITY {
                RigidTransform::IDENTITY
            } else {
                frame.scan_from_model.inverse()
            };
            errors.extend(
                got.iter()
                    .zip(&frame.vertices)
                    .map(|(&g, &v)| g.distance(to_node.apply(v))),
            );
        }
        if errors.is_empty() {
            return ReconstructionError {
                max_mm: 0.0,
                median_mm: 0.0,
            };
        }
        let max_mm = errors.iter().copied().fold(0.0, f32::max);
        let mid = errors.len() / 2;
        let median_mm = *errors.select_nth_unstable_by(mid, f32::total_cmp).1;
        ReconstructionError { max_mm, median_mm }
    }

    /// The `mien-gltf` export (borrows the base mesh).
    pub fn export(&self, options: &SequenceGlbOptions) -> GltfExport<'_> {
        let mut export = GltfExport::new(options.name.clone(), &self.base);
        let pose = |p: &RigidTransform| NodePose {
            rotation: Quat::from_xyzw(
                p.rotation.x as f32,
                p.rotation.y as f32,
                p.rotation.z as f32,
                p.rotation.w as f32,
            ),
            translation_mm: p.translation.as_vec3(),
        };
        let frames = self.weights.len();
        let times_s: Vec<f32> = (0..frames).map(|t| t as f32 / options.fps).collect();
        if !self.targets.is_empty() {
            export.morph_targets = self.targets.clone();
            export.default_weights = self.weights.first().cloned();
            export.animation = Some(WeightAnimation {
                name: options.name.clone(),
                times_s: times_s.clone(),
                weights: self.weights.clone(),
            });
        }
        let moving = self.poses.iter().any(|p| *p != RigidTransform::IDENTITY);
        if moving {
            export.node_pose = self.poses.first().map(pose);
            if frames > 1 {
                export.node_animation = Some(NodeAnimation {
                    name: options.name.clone(),
                    times_s,
                    poses: self.poses.iter().map(pose).collect(),
                });
            }
        }
        export
    }
}

/// Writes `registration` as a GLB at `path` (atomically; nothing is written on error)
/// and reports the reconstruction error of its morph representation.
pub fn write_sequence_glb(
    path: &Path,
    registration: &Registration,
    options: &SequenceGlbOptions,
) -> Result<SequenceGlbReport, SequenceGlbError> {
    let morphs = sequence_morphs(registration, options)?;
    let error = morphs.reconstruction_error(registration);
    mien_gltf::write_glb(path, &morphs.export(options), &options.gltf)?;
    Ok(SequenceGlbReport {
        frames: registration.frames.len(),
        components: morphs.components,
        morph_targets: morphs.targets.len(),
        error,
    })
}
