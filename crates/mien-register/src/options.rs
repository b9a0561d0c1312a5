//! Options of a registration ([`RegisterOptions`]), with the thesis' defaults where it
//! gives them (§4.3, "Implementation details").

use mien_mesh::UnitChoice;
use serde::{Deserialize, Serialize};

/// Which parts of the chapter-4 pipeline run (the benchmark's ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Encoder initialisation, spatiotemporal fit, final refinement (§4.2.2).
    #[default]
    Full,
    /// Every frame registered on its own (F = 1 per frame): no temporal model.
    Static,
    /// The encoder's codes and the rigid alignment only (§4.2.2, "Frame-wise Initialization").
    EncoderOnly,
    /// The full method without the final refinement: the result stays inside the model.
    NoFinalRefinement,
}

impl Method {
    pub const ALL: [Method; 4] = [
        Method::Full,
        Method::Static,
        Method::EncoderOnly,
        Method::NoFinalRefinement,
    ];

    /// The name used on the command line and in result files.
    pub fn name(self) -> &'static str {
        match self {
            Method::Full => "full",
            Method::Static => "static",
            Method::EncoderOnly => "encoder",
            Method::NoFinalRefinement => "no-refine",
        }
    }

    /// Parses [`Method::name`].
    pub fn from_name(name: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// Weights of the geometric refinement, eq. 4.8: `α Σ w_j |v_j + δ_j n_j − p_j|² + β Σ |L δ|²`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RefinementOptions {
    /// α during the iterations (thesis 0.9).
    pub alpha: f64,
    /// α of the final refinement (thesis 0.8; smaller = smoother).
    pub final_alpha: f64,
    /// β (thesis 1).
    pub beta: f64,
    /// Closest points farther than this are discarded (thesis 5 mm).
    pub max_distance_mm: f32,
    /// Closest points whose normal deviates more than this are discarded (thesis 45°).
    pub max_normal_angle_deg: f32,
}

impl Default for RefinementOptions {
    fn default() -> Self {
        RefinementOptions {
            alpha: 0.9,
            final_alpha: 0.8,
            beta: 1.0,
            max_distance_mm: 5.0,
            max_normal_angle_deg: 45.0,
        }
    }
}

/// Options of [`crate::register_static`] and [`crate::register_sequence`].
#[derive(Debug, Clone, PartialEq)]
pub struct RegisterOptions {
    /// Units of the scan files: detected from the bounding box, or fixed.
    pub units: UnitChoice,
    pub method: Method,
    /// Correspondence searches of the fit, each followed by a few expression/identity
    /// alternations and a pose step (thesis 5; 6 here: on the registration benchmark
    /// 8 gains 0.02 mm median error for a third more fit time).
    pub iterations: u32,
    /// Temporal basis size `d_t = ceil(F / k)`. The thesis uses k = 5 for its 25 fps
    /// emotion sequences; speech at 25–60 fps moves faster, and k = 2 keeps it.
    pub temporal_k: usize,
    /// Displacement DCT size `d'_t` of the final refinement (thesis 5), at most F.
    pub displacement_dims: usize,
    pub refinement: RefinementOptions,
    /// Radius of the face crop around the nose tip, mm (thesis 100).
    pub crop_radius_mm: f32,
    /// Ridge weight of the identity code in the projection (mm² per unit σ²).
    pub identity_ridge: f64,
    /// Ridge weight of the expression code in the projection (mm² per prior σ²; 20 was
    /// the most accurate of 2.5, 5, 10 and 20 on the registration benchmark).
    pub expression_ridge: f64,
    /// Worker threads for sequences (0: all cores).
    pub threads: usize,
}

impl Default for RegisterOptions {
    fn default() -> Self {
        RegisterOptions {
            units: UnitChoice::Auto,
            method: Method::Full,
            iterations: 6,
            temporal_k: 2,
            displacement_dims: 5,
            refinement: RefinementOptions::default(),
            crop_radius_mm: 100.0,
            identity_ridge: 20.0,
            expression_ridge: 20.0,
            threads: 0,
        }
    }
}
