//! The coarse face of a photo: the multilinear model fitted to its 468 MediaPipe
//! landmarks — pose, identity and expression (thesis §6.3: a coarse shape from the image,
//! as PRN gives in Figure 6.5, onto which the estimated normals add the detail).
//!
//! Camera: scaled orthographic, in photo pixels. The camera frame has X = photo x (right),
//! Y = −photo y (up) and Z = −MediaPipe z (toward the viewer), so a model point `x` (mm,
//! model frame: +y up, +z out of the face) is at `c = s R x + t` (`s` px per mm, `R` a
//! rotation, `t` px) and at photo pixel `(c_x, −c_y)`.
//!
//! Objective, over `s, R, t, w_id, w_exp`, with `x = x(w_id, w_exp)` the model mesh:
//! `Σ_ℓ ω_ℓ [ ‖Π c_{v(ℓ)} − u_ℓ‖² + β (c_{v(ℓ),z} − ζ_ℓ)² ] / s²
//!  + λ_id ‖(w_id − μ_id)/σ_id‖² + λ_exp ‖(w_exp − μ_exp)/σ_exp‖²`,
//! `v(ℓ)` the template vertex of landmark ℓ ([`LandmarkMapping`]), `u_ℓ` its (X, Y) and
//! `ζ_ℓ` its Z in the camera frame. Dividing by `s` puts residuals in mm, so the ridges are
//! in mm² per σ² as in registration. `ω_ℓ = 1 / (1 + e_ℓ²)` from the landmark's mapping
//! residual `e_ℓ` (mm), scaled to mean 1. MediaPipe's depth is relative and coarse, hence
//! its small weight `β`; its scale and offset are re-estimated against the model's depth
//! before every round (`ζ_ℓ = κ z_ℓ + z₀`).
//!
//! Method: block coordinate descent from the prior-mean face. Pose: weighted Umeyama
//! ([`mien_mesh::kabsch`]) onto targets `(u_ℓ, (1 − β) ĉ_z + β ζ_ℓ)` with `ĉ_z` the current
//! depth of the vertex — the depth-completion iteration of orthographic Procrustes, which
//! cannot raise the objective; the first round uses MediaPipe's depth alone. Codes: with
//! the pose fixed every residual is linear in `x`, one plane per camera axis whose normal
//! is that axis in the model frame, so expression then identity are the point-to-plane
//! least squares of [`mien_register::face_model::FaceModel`] (eq. 4.3–4.5).

use std::path::Path;

use glam::{DMat3, DQuat, DVec3, Vec3};
use mien_mesh::{KabschOptions, kabsch};
use mien_register::face_model::{FaceModel, ProjectionSystem};

use crate::PhotoError;
use crate::landmarks::NUM_LANDMARKS as LANDMARK_COUNT;

/// File name of the landmark → vertex table inside the face-normal bundle.
pub const MAPPING_FILE: &str = "mediapipe_landmarks.json";

/// Which template vertex each MediaPipe landmark lies on, and how well (established once
/// by `python -m mien_training.landmarks.template_vertices`; `docs/face-normals.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkMapping {
    /// `[468]`: template vertex of landmark ℓ.
    pub vertices: Vec<usize>,
    /// `[468]`: median image distance between vertex and landmark over the renders, mm.
    pub errors_mm: Vec<f32>,
}

impl LandmarkMapping {
    /// Reads `mediapipe_landmarks.json`.
    pub fn read(path: &Path) -> Result<LandmarkMapping, PhotoError> {
        let bad = |message: String| PhotoError::BadNetwork {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|source| PhotoError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let json: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
        let entries = json
            .get("landmarks")
            .and_then(|l| l.as_array())
            .ok_or_else(|| bad("no \"landmarks\" list".into()))?;
        let mut vertices = vec![usize::MAX; LANDMARK_COUNT];
        let mut errors_mm = vec![0.0_f32; LANDMARK_COUNT];
        for entry in entries {
            let field = |name: &str| entry.get(name).and_then(|v| v.as_f64());
            let (Some(index), Some(vertex), Some(error)) =
                (field("index"), field("vertex"), field("median_error_mm"))
            else {
                return Err(bad(
                    "a landmark lacks \"index\", \"vertex\" or \"median_error_mm\"".into(),
                ));
            };
            let i = index as usize;
            if index < 0.0 || i >= LANDMARK_COUNT || vertices[i] != usize::MAX {
                return Err(bad(format!(
                    "landmark index {index} is out of range or repeated"
                )));
            }
            if vertex < 0.0 || !error.is_finite() || error < 0.0 {
                return Err(bad(format!("landmark {i} has a bad vertex or error")));
            }
            vertices[i] = vertex as usize;
            errors_mm[i] = error as f32;
        }
        if vertices.contains(&usize::MAX) {
            return Err(bad(format!(
                "{} landmarks listed, {LANDMARK_COUNT} needed",
                entries.len()
            )));
        }
        Ok(LandmarkMapping {
            vertices,
            errors_mm,
        })
    }

    /// Checks that every vertex exists in a template of `vertex_count` vertices.
    pub fn check_fits(&self, vertex_count: usize) -> Result<(), PhotoError> {
        match self.vertices.iter().max() {
            Some(&v) if v < vertex_count => Ok(()),
            _ => Err(PhotoError::Fit(format!(
                "the landmark table names vertices up to {}, but the face model has {vertex_count}",
                self.vertices.iter().max().copied().unwrap_or(0)
            ))),
        }
    }
}

/// Everything [`fit_landmarks`] can be told.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkFitOptions {
    /// Rounds of pose → expression → identity.
    pub rounds: usize,
    /// Depth-completion iterations of the pose step.
    pub pose_iterations: usize,
    /// Weight `β` of MediaPipe's depth against the image coordinates.
    pub depth_weight: f64,
    /// `λ_id`, mm² per σ².
    pub identity_ridge: f64,
    /// `λ_exp`, mm² per σ².
    pub expression_ridge: f64,
    /// Fit the expression code (else it stays at the prior mean).
    pub fit_expression: bool,
}

impl Default for LandmarkFitOptions {
    fn default() -> Self {
        Self {
            rounds: 6,
            pose_iterations: 3,
            depth_weight: 0.3,
            identity_ridge: 20.0,
            expression_ridge: 10.0,
            fit_expression: true,
        }
    }
}

/// The scaled orthographic camera of a fit: `c = scale · rotation · x + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitPose {
    /// `s`, photo pixels per mm.
    pub scale: f64,
    /// `R`: camera frame from model frame.
    pub rotation: DQuat,
    /// `t`, camera frame, px.
    pub translation: DVec3,
}

impl FitPose {
    /// `c = s R x + t`: camera frame, px (X right, Y up, Z toward the viewer).
    pub fn camera(&self, x: Vec3) -> DVec3 {
        self.scale * (self.rotation * x.as_dvec3()) + self.translation
    }

    /// Photo pixel (x right, y down) and depth toward the viewer (px) of model point `x`.
    pub fn project(&self, x: Vec3) -> (f64, f64, f64) {
        let c = self.camera(x);
        (c.x, -c.y, c.z)
    }

    /// A model-frame direction in the camera frame.
    pub fn rotate(&self, d: Vec3) -> Vec3 {
        (self.rotation * d.as_dvec3()).as_vec3()
    }

    /// A camera-frame direction in the model frame.
    pub fn unrotate(&self, d: Vec3) -> Vec3 {
        (self.rotation.inverse() * d.as_dvec3()).as_vec3()
    }

    /// Yaw, pitch, roll of the head in degrees (intrinsic Y, X, Z of `R`).
    pub fn euler_deg(&self) -> [f64; 3] {
        let (y, x, z) = self.rotation.to_euler(glam::EulerRot::YXZ);
        [y.to_degrees(), x.to_degrees(), z.to_degrees()]
    }
}

/// The fitted coarse face.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkFit {
    /// Identity code (the bundle's first factor).
    pub identity: Vec<f32>,
    /// Expression code (the bundle's second factor).
    pub expression: Vec<f32>,
    pub pose: FitPose,
    /// The fitted mesh, template topology, model frame, mm.
    pub vertices: Vec<Vec3>,
    /// Root-mean-square image distance between landmarks and their vertices, px.
    pub rms_px: f64,
    /// The same, in mm on the face (`rms_px / scale`).
    pub rms_mm: f64,
    /// Objective value of each round (mm², without ridge terms), for diagnosis.
    pub data_term_per_round: Vec<f64>,
}

/// Fits `model` to `landmarks` (468 points: photo x, y and MediaPipe z, px).
///
/// Errors ([`PhotoError::Fit`]): a wrong number of landmarks, non-finite coordinates, a
/// mapping that does not fit the model, a degenerate pose or a failed solve.
pub fn fit_landmarks(
    model: &FaceModel,
    mapping: &LandmarkMapping,
    landmarks: &[Vec3],
    options: &LandmarkFitOptions,
) -> Result<LandmarkFit, PhotoError> {
    if landmarks.len() != mapping.vertices.len() {
        return Err(PhotoError::Fit(format!(
            "{} landmarks given, the table has {}",
            landmarks.len(),
            mapping.vertices.len()
        )));
    }
    if landmarks.iter().any(|p| !p.is_finite()) {
        return Err(PhotoError::Fit("a landmark is not finite".into()));
    }
    mapping.check_fits(model.vertex_count)?;
    let targets: Vec<DVec3> = landmarks
        .iter()
        .map(|p| DVec3::new(f64::from(p.x), -f64::from(p.y), -f64::from(p.z)))
        .collect();
    let mut problem = Problem {
        mapping,
        raw_depth: targets.iter().map(|t| t.z).collect(),
        targets,
        weights: landmark_weights(mapping),
        beta: options.depth_weight.clamp(0.0, 1.0),
    };

    let mut w_id = model.id_mean.clone();
    let mut w_exp = model.exp_mean.clone();
    let mut x = model.decode(&w_id, &w_exp);
    let mut pose = problem.solve_pose(&x, None)?;
    let mut data_terms = Vec::with_capacity(options.rounds);
    for _ in 0..options.rounds {
        problem.calibrate_depth(&x, &pose);
        for _ in 0..options.pose_iterations {
            pose = problem.solve_pose(&x, Some(&pose))?;
        }
        if options.fit_expression {
            let system = problem.axis_system(model, &x, &pose);
            w_exp = model
                .solve_expression(&w_id, &system, options.expression_ridge)
                .map_err(|e| PhotoError::Fit(format!("expression: {e}")))?;
            x = model.decode(&w_id, &w_exp);
        }
        let system = problem.axis_system(model, &x, &pose);
        w_id = model
            .solve_identity(&[(&w_exp, &system, 1.0)], options.identity_ridge)
            .map_err(|e| PhotoError::Fit(format!("identity: {e}")))?;
        x = model.decode(&w_id, &w_exp);
        data_terms.push(problem.data_term(&x, &pose));
    }
    for _ in 0..options.pose_iterations {
        pose = problem.solve_pose(&x, Some(&pose))?;
    }
    let targets = &problem.targets;
    let mut sq = 0.0;
    for (l, t) in targets.iter().enumerate() {
        let c = pose.camera(x[mapping.vertices[l]]);
        sq += (c.x - t.x).powi(2) + (c.y - t.y).powi(2);
    }
    let rms_px = (sq / targets.len() as f64).sqrt();
    Ok(LandmarkFit {
        identity: w_id.iter().map(|&v| v as f32).collect(),
        expression: w_exp.iter().map(|&v| v as f32).collect(),
        pose,
        vertices: x,
        rms_px,
        rms_mm: rms_px / pose.scale,
        data_term_per_round: data_terms,
    })
}

/// `ω_ℓ = 1 / (1 + e_ℓ²)`, scaled to mean 1.
fn landmark_weights(mapping: &LandmarkMapping) -> Vec<f64> {
    let raw: Vec<f64> = mapping
        .errors_mm
        .iter()
        .map(|&e| 1.0 / (1.0 + f64::from(e).powi(2)))
        .collect();
    let mean = raw.iter().sum::<f64>() / raw.len().max(1) as f64;
    raw.iter().map(|w| w / mean.max(1e-12)).collect()
}

/// The fit's data: landmark targets in the camera frame (px; z calibrated each round),
/// MediaPipe's raw depth, the landmark weights `ω` and the depth weight `β`.
struct Problem<'a> {
    mapping: &'a LandmarkMapping,
    targets: Vec<DVec3>,
    raw_depth: Vec<f64>,
    weights: Vec<f64>,
    beta: f64,
}

impl Problem<'_> {
    /// Maps MediaPipe's relative depth onto the model's: `ζ_ℓ = κ z_ℓ + z₀` with `κ ≥ 0`,
    /// `z₀` the weighted least squares against the current camera-frame depths of the
    /// landmark vertices (MediaPipe's depth scale is only roughly that of x and y).
    fn calibrate_depth(&mut self, x: &[Vec3], pose: &FitPose) {
        let (raw, weights) = (&self.raw_depth, &self.weights);
        let depth: Vec<f64> = self
            .mapping
            .vertices
            .iter()
            .map(|&v| pose.camera(x[v]).z)
            .collect();
        let sw: f64 = weights.iter().sum();
        let mean = |v: &[f64]| v.iter().zip(weights).map(|(a, w)| a * w).sum::<f64>() / sw;
        let (mr, md) = (mean(raw), mean(&depth));
        let (mut cov, mut var) = (0.0, 0.0);
        for ((r, d), w) in raw.iter().zip(&depth).zip(weights) {
            cov += w * (r - mr) * (d - md);
            var += w * (r - mr) * (r - mr);
        }
        let kappa = if var > 1e-12 {
            (cov / var).max(0.0)
        } else {
            0.0
        };
        for (t, r) in self.targets.iter_mut().zip(raw) {
            t.z = md + kappa * (r - mr);
        }
    }

    /// One pose step: Umeyama onto the landmarks with completed depth (see the module doc);
    /// `previous: None` takes MediaPipe's depth alone.
    fn solve_pose(&self, x: &[Vec3], previous: Option<&FitPose>) -> Result<FitPose, PhotoError> {
        let beta = self.beta;
        let source: Vec<Vec3> = self.mapping.vertices.iter().map(|&v| x[v]).collect();
        let target: Vec<Vec3> = source
            .iter()
            .zip(&self.targets)
            .map(|(&p, t)| {
                let z = match previous {
                    Some(pose) => (1.0 - beta) * pose.camera(p).z + beta * t.z,
                    None => t.z,
                };
                DVec3::new(t.x, t.y, z).as_vec3()
            })
            .collect();
        let w: Vec<f32> = self.weights.iter().map(|&w| w as f32).collect();
        let fit = kabsch(
            &source,
            &target,
            Some(&w),
            &KabschOptions { allow_scale: true },
        )
        .map_err(|e| PhotoError::Fit(format!("pose: {e}")))?;
        let t = fit.target_from_source;
        if !(t.scale.is_finite() && t.scale > 1e-6) {
            return Err(PhotoError::Fit(format!(
                "pose: degenerate scale {} px/mm",
                t.scale
            )));
        }
        Ok(FitPose {
            scale: t.scale,
            rotation: t.rotation,
            translation: t.translation,
        })
    }

    /// The point-to-plane normal equations of the pose-fixed objective: for each camera axis
    /// `k` one plane per landmark, normal `d_k = Rᵀ e_k` (model frame) at offset
    /// `(target_k − t_k)/s − d_k · x` (mm); the depth axis carries weight `β`.
    fn axis_system(&self, model: &FaceModel, x: &[Vec3], pose: &FitPose) -> ProjectionSystem {
        let (mapping, weights) = (self.mapping, &self.weights);
        let r = DMat3::from_quat(pose.rotation);
        let axis = |k: usize, axis_weight: f64| {
            let d = r.row(k);
            let normals = vec![d.as_vec3(); x.len()];
            let offsets: Vec<f32> = mapping
                .vertices
                .iter()
                .zip(&self.targets)
                .map(|(&v, t)| {
                    let goal = (t[k] - pose.translation[k]) / pose.scale;
                    (goal - d.dot(x[v].as_dvec3())) as f32
                })
                .collect();
            let w: Vec<f32> = weights.iter().map(|&w| (w * axis_weight) as f32).collect();
            model.point_to_plane_system(x, &normals, &mapping.vertices, &offsets, &w)
        };
        let mut total = axis(0, 1.0);
        let mut add = |system: ProjectionSystem| {
            total.h += &system.h;
            for (a, b) in total.q.iter_mut().zip(&system.q) {
                *a += b;
            }
        };
        add(axis(1, 1.0));
        if self.beta > 0.0 {
            add(axis(2, self.beta));
        }
        total
    }

    /// The data term of the objective (mm²).
    fn data_term(&self, x: &[Vec3], pose: &FitPose) -> f64 {
        let (mapping, beta) = (self.mapping, self.beta);
        let mut sum = 0.0;
        for ((&v, t), w) in mapping
            .vertices
            .iter()
            .zip(&self.targets)
            .zip(&self.weights)
        {
            let c = pose.camera(x[v]);
            sum += w * ((c.x - t.x).powi(2) + (c.y - t.y).powi(2) + beta * (c.z - t.z).powi(2));
        }
        sum / pose.scale.powi(2)
    }
}
