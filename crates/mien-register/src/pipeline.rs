//! The registration pipeline (thesis §4.2.2, Figure 4.1), per sequence of F frames:
//!
//! 1. localisation in time order ([`crate::localize`]): each frame tracks the previous
//!    frame's pose and falls back to the full search;
//! 2. per frame: crop, heightmap, encoder codes, rigid ICP onto the decoded face
//!    ([`crate::encoder_init`]); frames whose localisation or ICP failed, whose pose jumps,
//!    or that show much less of the face than the others are flagged ([`crate::failure`])
//!    and get poses interpolated from good neighbours;
//! 3. the fit: one identity code (initialised with the mean of the regressed codes, as in
//!    the thesis) and expression codes on the DCT basis, `d_t = ceil(F / k)`. Each
//!    iteration finds correspondences from the model to every scan, projects them
//!    point-to-plane into the model per frame ([`FaceModel::point_to_plane_system`]),
//!    projects the per-frame expression codes onto the temporal basis (eq. 4.9) and
//!    re-estimates the identity from all frames. Where the thesis alternates the eq. 4.8
//!    refinement with a point-to-point projection, we project the correspondences
//!    point-to-plane directly: the point-to-point target freezes the tangential error of
//!    the initialisation. Every iteration also takes a joint Gauss–Newton step on each
//!    frame's rigid pose ([`crate::pose_update`]: the pose is eliminated from the frame's
//!    system by a Schur complement, the codes are solved with it free, and the pose step
//!    follows from them), and the poses are smoothed on the temporal basis;
//! 4. the final refinement: eq. 4.8 with the final α on every frame, its displacements
//!    projected onto a second DCT basis of `d'_t` components;
//! 5. per-frame meshes `pose(x(w, b_t) + δ_t n_t)` in each scan's frame, with quality.
//!
//! A single scan is the same pipeline with F = 1. [`Method::Static`] and
//! [`Method::EncoderOnly`] register every frame on its own. Frames run on
//! `options.threads` worker threads where they are independent (in the fit: the
//! per-frame systems, expression solves and identity terms).

use std::borrow::Cow;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use glam::Vec3;
use mien_mesh::RigidTransform;
use mien_model::{Bundle, CodeSpace, Encoder};

use crate::correspondences::{self, Correspondences};
use crate::dct_basis::{DctBasis, temporal_dims};
use crate::encoder_init::{self, Crop};
use crate::face_model::{FaceModel, IdentityTerms};
use crate::failure::{self, FailureOptions};
use crate::localize::{self, FaceCore, LocalizeOptions};
use crate::normal_refinement::NormalRefinement;
use crate::pose_update::{self, PoseBlock};
use crate::progress::{Progress, Stage};
use crate::registration::{
    FrameQuality, FrameResult, FrameStatus, Registration, StageTimes, TemporalCodes,
};
use crate::scan::{FrameInput, Scan};
use crate::spatiotemporal_fit::{
    FrameTarget, project_expressions, project_identity, smooth_expressions,
};
use crate::{Method, RegisterError, RegisterOptions};

/// A bundle prepared for registration; reusable across scans and sequences, shareable
/// between threads.
pub struct Registrar {
    model: FaceModel,
    /// Fit-region vertices entering the projection (every `PROJECTION_STRIDE`-th).
    projection_vertices: Vec<usize>,
    /// All fit-region vertices (the quality measures use only these).
    region_vertices: Vec<usize>,
    core: FaceCore,
    space: Arc<CodeSpace>,
    encoder: Mutex<Encoder>,
    localize: LocalizeOptions,
    failure: FailureOptions,
}

/// Scan points used by the rigid alignments.
const ICP_POINTS: usize = 1200;
/// Rigid alignment after the encoder: ICP radius (mm) and iterations.
const INIT_ICP: (f32, u32) = (10.0, 12);
/// Every this many fit-region vertices enter the projection.
const PROJECTION_STRIDE: usize = 4;
/// Correspondence radius of the first (pose-updating) iterations, × the refinement's.
const COARSE_RADIUS_FACTOR: f32 = 2.0;
/// Expression/identity alternations per correspondence search.
const PROJECTION_ROUNDS: usize = 4;
/// Fit iterations with the coarse correspondence radius.
const COARSE_ITERATIONS: u32 = 3;
/// An initial alignment worse than this RMSE (mm) means ICP diverged.
const MAX_INIT_RMSE_MM: f64 = 4.0;

/// The state of one frame through the pipeline.
struct FrameState<'a> {
    name: String,
    /// The input scan, borrowed; owned only when localisation had to flip its winding.
    scan: Option<Cow<'a, Scan>>,
    failure: Option<String>,
    pose: RigidTransform,
    /// The pose step of the current iteration's projection, when it updates the pose.
    pose_block: Option<PoseBlock>,
    /// This iteration's least-squares expression code, before the temporal projection.
    fitted_expression: Option<Vec<f64>>,
    /// This iteration's share of the identity normal equations.
    identity_terms: Option<IdentityTerms>,
    encoded: Option<(Vec<f64>, Vec<f64>)>,
    identity: Vec<f64>,
    expression: Vec<f64>,
    target: FrameTarget,
    displacement: Vec<f32>,
    coverage: f32,
    times: StageTimes,
}

impl FrameState<'_> {
    fn good(&self) -> bool {
        self.failure.is_none() && self.scan.is_some()
    }
}

/// Runs `f` on every element of `items` on up to `threads` scoped threads (contiguous
/// chunks); the first error wins.
fn parallel<T: Send, E: Send>(
    items: &mut [T],
    threads: usize,
    f: impl Fn(usize, &mut T) -> Result<(), E> + Sync,
) -> Result<(), E> {
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        for (i, item) in items.iter_mut().enumerate() {
            f(i, item)?;
        }
        return Ok(());
    }
    let chunk = items.len().div_ceil(threads);
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .chunks_mut(chunk)
            .enumerate()
            .map(|(c, part)| {
                let f = &f;
                s.spawn(move || {
                    for (i, item) in part.iter_mut().enumerate() {
                        f(c * chunk + i, item)?;
                    }
                    Ok(())
                })
            })
            .collect();
        let mut result = Ok(());
        for h in handles {
            match h.join() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    if result.is_ok() {
                        result = Err(e);
                    }
                }
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        result
    })
}

fn to_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

impl Registrar {
    /// Prepares `bundle` (it needs native multilinear tensors, an encoder, a heightmap
    /// spec and template landmarks).
    pub fn new(mut bundle: Bundle) -> Result<Registrar, RegisterError> {
        let model = FaceModel::new(&bundle)?;
        let space = bundle.code_space().clone();
        let id = model.bundle_id.clone();
        let (_decoder, encoder, _native) = bundle.take_evaluators();
        let encoder = encoder.ok_or_else(|| RegisterError::Bundle {
            bundle: id,
            reason: "it has no encoder (heightmap → codes); register with ict-mae".into(),
        })?;
        let localize = LocalizeOptions::default();
        let core = FaceCore::new(&model, &localize)?;
        let projection_vertices = (0..model.region_count).step_by(PROJECTION_STRIDE).collect();
        Ok(Registrar {
            projection_vertices,
            region_vertices: (0..model.region_count).collect(),
            model,
            core,
            space,
            encoder: Mutex::new(encoder),
            localize,
            failure: FailureOptions::default(),
        })
    }

    /// The prepared model.
    pub fn model(&self) -> &FaceModel {
        &self.model
    }

    /// Registers `frames`: one scan (F = 1) or a sequence in time order. Under
    /// [`Method::Static`] and [`Method::EncoderOnly`] every frame is registered on its
    /// own; otherwise frames share one identity and the temporal model.
    pub fn register(
        &self,
        frames: &[FrameInput],
        options: &RegisterOptions,
        progress: &Progress<'_>,
    ) -> Result<Registration, RegisterError> {
        if frames.is_empty() {
            return Err(RegisterError::Invalid("no scan to register".into()));
        }
        validate(options)?;
        let threads = if options.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            options.threads
        };
        let mut states: Vec<FrameState<'_>> =
            frames.iter().map(|f| self.initial_state(f)).collect();
        let f = states.len();
        let mut times = StageTimes::default();

        // 1. Localisation, in time order so that each frame tracks the previous one.
        let mut previous: Option<RigidTransform> = None;
        for (t, s) in states.iter_mut().enumerate() {
            progress.check()?;
            let start = Instant::now();
            let per_frame = matches!(options.method, Method::Static | Method::EncoderOnly);
            self.localize_frame(s, if per_frame { None } else { previous.as_ref() });
            if s.good() {
                previous = Some(s.pose);
            }
            s.times.localize = start.elapsed().as_secs_f64();
            let status = match &s.failure {
                None => "face found".to_string(),
                Some(r) => format!("failed: {r}"),
            };
            progress.emit(
                0.15 * (t + 1) as f32 / f as f32,
                Stage::Localize,
                Some(t),
                format!("{}: {status}", s.name),
            );
        }
        if f == 1
            && let Some(reason) = &states[0].failure
        {
            return Err(single_failure(&states[0], reason));
        }

        // 2. Encoder initialisation and rigid alignment, per frame.
        parallel(&mut states, threads, |t, s| {
            progress.check()?;
            let start = Instant::now();
            if s.good() {
                self.initialize_frame(s, options)?;
            }
            s.times.initialize = start.elapsed().as_secs_f64();
            progress.emit(
                0.15 + 0.2 * (t + 1) as f32 / f as f32,
                Stage::Initialize,
                Some(t),
                format!("{}: initialised", s.name),
            );
            Ok::<(), RegisterError>(())
        })?;
        self.detect_failures(&mut states);
        let good: Vec<bool> = states.iter().map(FrameState::good).collect();
        if !good.iter().any(|&g| g) {
            let failed = states.len();
            if f == 1 {
                let reason = states[0].failure.clone().unwrap_or_default();
                return Err(single_failure(&states[0], &reason));
            }
            return Err(RegisterError::SequenceLost { failed });
        }
        let mut poses: Vec<RigidTransform> = states.iter().map(|s| s.pose).collect();
        failure::interpolate_poses(&mut poses, &good);
        for (s, p) in states.iter_mut().zip(&poses) {
            s.pose = *p;
        }

        // 3. Fit: per-frame codes (static, encoder) or the spatiotemporal model.
        let temporal = match options.method {
            Method::Static | Method::EncoderOnly => {
                self.fit_frames_independently(&mut states, options, threads, progress)?;
                None
            }
            Method::Full | Method::NoFinalRefinement => {
                Some(self.fit_sequence(&mut states, options, threads, progress)?)
            }
        };

        // 4. Output meshes in the scans' frames and their quality.
        let mut results: Vec<Option<FrameResult>> = (0..f).map(|_| None).collect();
        let mut pairs: Vec<(&mut FrameState<'_>, &mut Option<FrameResult>)> =
            states.iter_mut().zip(results.iter_mut()).collect();
        parallel(&mut pairs, threads, |_, (s, out)| {
            let start = Instant::now();
            let r = self.output_frame(s, options)?;
            s.times.output = start.elapsed().as_secs_f64();
            **out = Some(r);
            Ok::<(), RegisterError>(())
        })?;
        progress.emit(1.0, Stage::Output, None, "done".into());
        let mut frames_out = Vec::with_capacity(f);
        for (s, r) in states.iter().zip(results) {
            add_times(&mut times, &s.times);
            if let Some(mut r) = r {
                r.seconds = s.times.total();
                frames_out.push(r);
            }
        }
        let identity = mean_identity(&states);
        let temporal = temporal.filter(|_| f > 1);
        Ok(Registration {
            bundle_id: self.model.bundle_id.clone(),
            method: options.method,
            triangles: self.model.triangles.clone(),
            identity: to_f32(&identity),
            temporal,
            frames: frames_out,
            times,
        })
    }

    fn initial_state<'a>(&self, input: &'a FrameInput) -> FrameState<'a> {
        let (scan, failure) = match input {
            FrameInput::Scan(s) => (Some(Cow::Borrowed(&**s)), None),
            FrameInput::Unusable { reason, .. } => (None, Some(reason.clone())),
        };
        FrameState {
            name: input.name().to_string(),
            scan,
            failure,
            pose: RigidTransform::default(),
            pose_block: None,
            fitted_expression: None,
            identity_terms: None,
            encoded: None,
            identity: self.model.id_mean.clone(),
            expression: self.model.exp_mean.clone(),
            target: FrameTarget {
                system: None,
                weight: 0.0,
            },
            displacement: vec![0.0; self.model.vertex_count],
            coverage: 0.0,
            times: StageTimes::default(),
        }
    }

    fn localize_frame(&self, s: &mut FrameState, previous: Option<&RigidTransform>) {
        let Some(scan) = s.scan.as_ref() else {
            return;
        };
        if let Some(p) = previous
            && let Some(pose) = localize::track(scan, &self.core, p, &self.localize)
        {
            s.pose = pose.scan_from_model;
            return;
        }
        match localize::localize(scan, &self.core, &self.localize) {
            Ok((pose, flipped)) => {
                s.pose = pose.scan_from_model;
                if let Some(f) = flipped {
                    s.scan = Some(Cow::Owned(f));
                }
            }
            Err(e) => s.failure = Some(e.to_string()),
        }
    }

    fn initialize_frame(
        &self,
        s: &mut FrameState,
        options: &RegisterOptions,
    ) -> Result<(), RegisterError> {
        let Some(scan) = s.scan.as_ref() else {
            return Ok(());
        };
        let crop: Crop =
            encoder_init::crop(scan, &s.pose, self.core.nose_tip, options.crop_radius_mm);
        if crop.triangles.len() < 100 {
            s.failure = Some("the face crop is nearly empty".into());
            return Ok(());
        }
        let (id, exp) = {
            let mut encoder = self
                .encoder
                .lock()
                .map_err(|_| RegisterError::Invalid("the encoder lock is poisoned".into()))?;
            encoder_init::encode(&mut encoder, &self.space, &self.model, &crop)?
        };
        let (points, normals) = encoder_init::icp_points(scan, &crop, ICP_POINTS);
        let x = self.model.decode(&id, &exp);
        let (pose, rmse, inliers) = encoder_init::align_to_model(
            &points,
            &normals,
            &self.model,
            &x,
            &s.pose,
            INIT_ICP.0,
            INIT_ICP.1,
        )?;
        if !rmse.is_finite() || rmse > MAX_INIT_RMSE_MM {
            s.failure = Some(format!(
                "rigid alignment diverged (RMSE {rmse:.1} mm over {inliers} points)"
            ));
            return Ok(());
        }
        s.pose = pose;
        s.identity = id.clone();
        s.expression = exp.clone();
        s.encoded = Some((id, exp));
        // Coverage of the encoder's face, for the half-face test: the matched fraction of
        // the projection vertices (an even third of the region).
        let n = self.model.normals(&x)?;
        let mut c = Correspondences::default();
        let r = &options.refinement;
        correspondences::find_for(
            scan,
            &s.pose,
            &x,
            &n,
            &self.projection_vertices,
            r.max_distance_mm,
            r.max_normal_angle_deg,
            &mut c,
        );
        s.coverage = correspondences::quality(&c, self.projection_vertices.len()).1;
        Ok(())
    }

    fn detect_failures(&self, states: &mut [FrameState]) {
        let good: Vec<bool> = states.iter().map(FrameState::good).collect();
        let poses: Vec<RigidTransform> = states.iter().map(|s| s.pose).collect();
        let pose_flags = failure::pose_outliers(&poses, &good, &self.failure);
        let coverage: Vec<f32> = states.iter().map(|s| s.coverage).collect();
        let coverage_flags = failure::coverage_outliers(&coverage, &good, &self.failure);
        for ((s, p), c) in states.iter_mut().zip(pose_flags).zip(coverage_flags) {
            if s.failure.is_none() {
                s.failure = p.or(c);
            }
        }
    }

    /// One fitting step for one frame: point-to-plane correspondences of the projection
    /// vertices and their pose-marginalised projection system (the pose step is kept).
    fn fit_step(
        &self,
        s: &mut FrameState,
        identity: &[f64],
        options: &RegisterOptions,
        coarse: bool,
    ) -> Result<(), RegisterError> {
        let Some(scan) = s.scan.as_ref() else {
            return Ok(());
        };
        let x = self.model.decode(identity, &s.expression);
        let n = self.model.normals(&x)?;
        let r = &options.refinement;
        // The first iterations, far from the solution, accept farther scan points.
        let radius = if coarse {
            COARSE_RADIUS_FACTOR * r.max_distance_mm
        } else {
            r.max_distance_mm
        };
        let mut c = Correspondences::default();
        correspondences::find_for(
            scan,
            &s.pose,
            &x,
            &n,
            &self.projection_vertices,
            radius,
            r.max_normal_angle_deg,
            &mut c,
        );
        let rows = self.model.point_to_plane_rows(
            &x,
            &n,
            &self.projection_vertices,
            &c.residual,
            &c.weight,
        );
        // The rigid pose is solved jointly with the codes (pose_update).
        let system = match pose_update::posed_system(&rows, &x, &n) {
            Some((system, block)) => {
                s.pose_block = Some(block);
                system
            }
            None => {
                s.pose_block = None;
                rows.system()
            }
        };
        s.target = FrameTarget {
            system: Some(system),
            weight: 1.0,
        };
        Ok(())
    }

    /// Applies the pose step of the last projection (if any) for the frame's new codes.
    fn update_pose(&self, s: &mut FrameState) {
        if let Some(block) = s.pose_block.take() {
            let z = self.model.latent(&s.identity, &s.expression);
            s.pose = block.apply(&s.pose, &z);
        }
    }

    /// The geometric refinement of eq. 4.8 on the frame's current model mesh: returns the
    /// displacement of every vertex along its normal (mm).
    fn refine_frame(
        &self,
        s: &FrameState,
        alpha: f64,
        options: &RegisterOptions,
        refiner: &mut NormalRefinement,
    ) -> Result<Vec<f32>, RegisterError> {
        let Some(scan) = s.scan.as_ref() else {
            return Ok(vec![0.0; self.model.vertex_count]);
        };
        let x = self.model.decode(&s.identity, &s.expression);
        let n = self.model.normals(&x)?;
        let r = &options.refinement;
        let mut c = Correspondences::default();
        correspondences::find(
            scan,
            &s.pose,
            &x,
            &n,
            r.max_distance_mm,
            r.max_normal_angle_deg,
            &mut c,
        );
        let mut delta = vec![0.0_f32; x.len()];
        refiner.solve(&c.residual, &c.weight, alpha, r.beta, &mut delta)?;
        Ok(delta)
    }

    fn fit_frames_independently(
        &self,
        states: &mut [FrameState],
        options: &RegisterOptions,
        threads: usize,
        progress: &Progress<'_>,
    ) -> Result<(), RegisterError> {
        let f = states.len();
        let single = DctBasis::new(1, 1)?;
        parallel(states, threads, |t, s| {
            progress.check()?;
            if !s.good() {
                return Ok(());
            }
            let start = Instant::now();
            if options.method == Method::Static {
                let mut refiner =
                    NormalRefinement::new(&self.model.mean_face, &self.model.triangles)?;
                for it in 0..options.iterations {
                    let id = s.identity.clone();
                    self.fit_step(s, &id, options, it < COARSE_ITERATIONS)?;
                    let targets = [s.target.clone()];
                    // Alternations on the fixed system, as in the sequence fit.
                    for _ in 0..PROJECTION_ROUNDS {
                        let b = project_expressions(
                            &self.model,
                            &s.identity,
                            &targets,
                            &single,
                            options.expression_ridge,
                        )?
                        .codes;
                        s.expression = b[0].clone();
                        s.identity =
                            project_identity(&self.model, &b, &targets, options.identity_ridge)?;
                    }
                    self.update_pose(s);
                }
                s.times.fit = start.elapsed().as_secs_f64();
                let start = Instant::now();
                s.displacement =
                    self.refine_frame(s, options.refinement.final_alpha, options, &mut refiner)?;
                s.times.refine = start.elapsed().as_secs_f64();
            } else {
                s.times.fit = start.elapsed().as_secs_f64();
            }
            progress.emit(
                0.35 + 0.6 * (t + 1) as f32 / f as f32,
                Stage::Fit,
                Some(t),
                format!("{}: fitted", s.name),
            );
            Ok::<(), RegisterError>(())
        })?;
        // Failed frames take the nearest good frame's codes.
        let good: Vec<bool> = states.iter().map(FrameState::good).collect();
        for t in 0..f {
            if good[t] {
                continue;
            }
            let nearest = (0..f).filter(|&s| good[s]).min_by_key(|&s| s.abs_diff(t));
            if let Some(g) = nearest {
                let (id, exp) = (states[g].identity.clone(), states[g].expression.clone());
                states[t].identity = id;
                states[t].expression = exp;
            }
        }
        Ok(())
    }

    fn fit_sequence(
        &self,
        states: &mut [FrameState],
        options: &RegisterOptions,
        threads: usize,
        progress: &Progress<'_>,
    ) -> Result<TemporalCodes, RegisterError> {
        let f = states.len();
        let basis = DctBasis::new(f, temporal_dims(f, options.temporal_k))?;
        let weights: Vec<f64> = states
            .iter()
            .map(|s| if s.good() { 1.0 } else { 0.0 })
            .collect();
        // Initial identity: the mean of the regressed codes (thesis); expressions: the
        // regressed codes projected on the temporal basis.
        let mut identity = mean_identity(states);
        let encoded: Vec<Vec<f32>> = states.iter().map(|s| to_f32(&s.expression)).collect();
        let c0 = basis.fit(&encoded, Some(&weights))?;
        let mut buf = vec![0.0_f32; self.model.dims[1]];
        for (t, s) in states.iter_mut().enumerate() {
            basis.evaluate(&c0, t, &mut buf)?;
            s.expression = buf.iter().map(|&v| f64::from(v)).collect();
        }
        let mut coefficients = c0;
        let refiners = (0..threads.clamp(1, f))
            .map(|_| {
                NormalRefinement::new(&self.model.mean_face, &self.model.triangles).map(Mutex::new)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let chunk = f.div_ceil(refiners.len());
        let iterations = options.iterations.max(1);
        for it in 0..iterations {
            progress.check()?;
            let id = identity.clone();
            // Per frame, in parallel: correspondences and the projection system.
            parallel(states, threads, |_, s| {
                if !s.good() {
                    return Ok(());
                }
                let start = Instant::now();
                self.fit_step(s, &id, options, it < COARSE_ITERATIONS)?;
                s.times.fit += start.elapsed().as_secs_f64();
                Ok::<(), RegisterError>(())
            })?;
            // Alternate expression and identity on the fixed systems: the bilinear model
            // converges slowly when each correspondence search gets only one alternation.
            for _ in 0..PROJECTION_ROUNDS {
                coefficients =
                    self.project_round(states, &mut identity, &basis, &weights, options, threads)?;
            }
            let id = identity.clone();
            parallel(states, threads, |_, s| {
                let start = Instant::now();
                s.identity.clone_from(&id);
                self.update_pose(s);
                s.times.fit += start.elapsed().as_secs_f64();
                Ok::<(), RegisterError>(())
            })?;
            smooth_poses(states, &basis, &weights)?;
            progress.emit(
                0.35 + 0.45 * (it + 1) as f32 / iterations as f32,
                Stage::Fit,
                None,
                format!("iteration {} of {iterations}", it + 1),
            );
        }
        // Final refinement, displacements compressed into a second DCT basis.
        let dims = options.displacement_dims.clamp(1, f);
        let displacement_basis = DctBasis::new(f, dims)?;
        let mut displacement_dct = Vec::new();
        if options.method == Method::Full {
            parallel(states, threads, |t, s| {
                if !s.good() {
                    return Ok(());
                }
                let start = Instant::now();
                let mut refiner = refiners[t / chunk]
                    .lock()
                    .map_err(|_| RegisterError::Invalid("a refiner lock is poisoned".into()))?;
                s.displacement =
                    self.refine_frame(s, options.refinement.final_alpha, options, &mut refiner)?;
                s.times.refine = start.elapsed().as_secs_f64();
                Ok::<(), RegisterError>(())
            })?;
            let samples: Vec<Vec<f32>> = states.iter().map(|s| s.displacement.clone()).collect();
            displacement_dct = displacement_basis.fit(&samples, Some(&weights))?;
            let mut d = vec![0.0_f32; self.model.vertex_count];
            for (t, s) in states.iter_mut().enumerate() {
                displacement_basis.evaluate(&displacement_dct, t, &mut d)?;
                s.displacement.clone_from(&d);
            }
        }
        progress.emit(0.95, Stage::Refine, None, "refined".into());
        Ok(TemporalCodes {
            k: options.temporal_k,
            expression_dct: coefficients,
            displacement_dct,
        })
    }

    /// One alternation on the frames' current systems: per-frame expression solves (in
    /// parallel) projected on the temporal basis, then the identity from every frame's
    /// normal-equation terms (in parallel). Returns the expression DCT coefficients.
    fn project_round(
        &self,
        states: &mut [FrameState<'_>],
        identity: &mut Vec<f64>,
        basis: &DctBasis,
        weights: &[f64],
        options: &RegisterOptions,
        threads: usize,
    ) -> Result<Vec<Vec<f32>>, RegisterError> {
        // The identity's expression-to-latent map is the same for every frame.
        let map = self.model.identity_map(identity);
        parallel(states, threads, |_, s| {
            let start = Instant::now();
            s.fitted_expression = match (s.good(), &s.target.system) {
                (true, Some(system)) => Some(self.model.solve_expression_mapped(
                    &map,
                    system,
                    options.expression_ridge,
                )?),
                _ => None,
            };
            s.times.fit += start.elapsed().as_secs_f64();
            Ok::<(), RegisterError>(())
        })?;
        let per_frame: Vec<Option<Vec<f64>>> = states
            .iter_mut()
            .map(|s| s.fitted_expression.take())
            .collect();
        let trajectory = smooth_expressions(&self.model, &per_frame, weights, basis)?;
        for (s, bt) in states.iter_mut().zip(trajectory.codes) {
            s.expression = bt;
        }
        parallel(states, threads, |_, s| {
            let start = Instant::now();
            s.identity_terms = match (s.good(), &s.target.system) {
                (true, Some(system)) => Some(self.model.identity_terms(&s.expression, system)),
                _ => None,
            };
            s.times.fit += start.elapsed().as_secs_f64();
            Ok::<(), RegisterError>(())
        })?;
        let terms: Vec<(IdentityTerms, f64)> = states
            .iter_mut()
            .filter_map(|s| s.identity_terms.take().map(|t| (t, 1.0)))
            .collect();
        *identity = self
            .model
            .solve_identity_terms(&terms, options.identity_ridge)?;
        Ok(trajectory.coefficients)
    }

    fn output_frame(
        &self,
        s: &FrameState,
        options: &RegisterOptions,
    ) -> Result<FrameResult, RegisterError> {
        let (id, exp) = match (options.method, &s.encoded) {
            (Method::EncoderOnly, Some((id, exp))) => (id.clone(), exp.clone()),
            _ => (s.identity.clone(), s.expression.clone()),
        };
        let x = self.model.decode(&id, &exp);
        let n = self.model.normals(&x)?;
        let model_vertices: Vec<Vec3> = x
            .iter()
            .zip(&n)
            .zip(&s.displacement)
            .map(|((p, nn), d)| *p + *nn * *d)
            .collect();
        let vertices: Vec<Vec3> = model_vertices.iter().map(|p| s.pose.apply(*p)).collect();
        let (median, fraction) = match &s.scan {
            Some(scan) => {
                let nn = self.model.normals(&model_vertices)?;
                let mut c = Correspondences::default();
                let r = &options.refinement;
                correspondences::find_for(
                    scan,
                    &s.pose,
                    &model_vertices,
                    &nn,
                    &self.region_vertices,
                    r.max_distance_mm,
                    r.max_normal_angle_deg,
                    &mut c,
                );
                correspondences::quality(&c, self.model.region_count)
            }
            None => (f32::NAN, 0.0),
        };
        let (source_unit, unit_source) = s.scan.as_ref().map_or(
            (
                mien_mesh::LengthUnit::Millimetre,
                mien_mesh::UnitSource::Detected,
            ),
            |sc| (sc.source_unit, sc.unit_source),
        );
        Ok(FrameResult {
            name: s.name.clone(),
            source_unit,
            unit_source,
            scan_from_model: s.pose,
            identity: to_f32(&id),
            expression: to_f32(&exp),
            displacement: s.displacement.clone(),
            vertices,
            quality: FrameQuality {
                median_scan_distance_mm: median,
                matched_fraction: fraction,
                status: if s.good() {
                    FrameStatus::Ok
                } else {
                    FrameStatus::Interpolated
                },
                failure: s.failure.clone(),
            },
            seconds: 0.0,
        })
    }
}

/// Projects the frames' rigid poses onto the temporal basis (rotation vectors about the
/// first good frame's rotation, and translations), so the head moves smoothly like the
/// expression does.
fn smooth_poses(
    states: &mut [FrameState],
    basis: &DctBasis,
    weights: &[f64],
) -> Result<(), RegisterError> {
    let Some(reference) = states.iter().find(|s| s.good()).map(|s| s.pose.rotation) else {
        return Ok(());
    };
    let samples: Vec<Vec<f32>> = states
        .iter()
        .map(|s| {
            let rv = (reference.inverse() * s.pose.rotation).to_scaled_axis();
            let t = s.pose.translation;
            [rv.x, rv.y, rv.z, t.x, t.y, t.z]
                .iter()
                .map(|&v| v as f32)
                .collect()
        })
        .collect();
    let c = basis.fit(&samples, Some(weights))?;
    let mut v = vec![0.0_f32; 6];
    for (t, s) in states.iter_mut().enumerate() {
        basis.evaluate(&c, t, &mut v)?;
        let rv = glam::DVec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
        let rotation = reference * glam::DQuat::from_scaled_axis(rv);
        let translation = glam::DVec3::new(f64::from(v[3]), f64::from(v[4]), f64::from(v[5]));
        s.pose = RigidTransform::from_rotation_translation(rotation.normalize(), translation);
    }
    Ok(())
}

fn add_times(total: &mut StageTimes, t: &StageTimes) {
    total.load += t.load;
    total.localize += t.localize;
    total.initialize += t.initialize;
    total.fit += t.fit;
    total.refine += t.refine;
    total.output += t.output;
}

fn mean_identity(states: &[FrameState]) -> Vec<f64> {
    let good: Vec<&FrameState> = states.iter().filter(|s| s.good()).collect();
    let Some(first) = good.first() else {
        return states
            .first()
            .map(|s| s.identity.clone())
            .unwrap_or_default();
    };
    let mut m = vec![0.0; first.identity.len()];
    for s in &good {
        for (a, b) in m.iter_mut().zip(&s.identity) {
            *a += b / good.len() as f64;
        }
    }
    m
}

fn validate(o: &RegisterOptions) -> Result<(), RegisterError> {
    let r = &o.refinement;
    let finite = [
        r.alpha,
        r.final_alpha,
        r.beta,
        o.identity_ridge,
        o.expression_ridge,
    ];
    if finite.iter().any(|v| !v.is_finite() || *v < 0.0)
        || !(r.max_distance_mm.is_finite() && r.max_distance_mm > 0.0)
        || !(o.crop_radius_mm.is_finite() && o.crop_radius_mm > 0.0)
    {
        return Err(RegisterError::Invalid(
            "registration weights, radii and ridges must be finite and non-negative".into(),
        ));
    }
    Ok(())
}

/// The error of a single scan that failed (an unreadable file's reason, or why no face
/// was found or aligned in it).
fn single_failure(s: &FrameState, reason: &str) -> RegisterError {
    RegisterError::UnusableScan {
        what: s.name.clone(),
        reason: reason.to_string(),
    }
}
