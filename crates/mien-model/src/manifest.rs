//! `manifest.json` of a model bundle, format v1 (docs/bundle-format.md), as serde types.
//!
//! This module only parses: it maps the JSON onto Rust types and nothing else. The rules
//! (dimensions, finiteness, names) are checked in `validate.rs`.
//!
//! Units: every length in mm. Shapes are lists of `i64` where `-1` is a dynamic
//! dimension (the batch). Codes, priors and preset codes are `f32`, one value per
//! component of their factor.
//!
//! Python's `json.dump` writes `NaN`, `Infinity` and `-Infinity` as bare words, which are
//! not JSON. [`Manifest::parse`] accepts them inside number lists (as non-finite `f32`s) so
//! that validation can reject them with a message naming the field, instead of failing
//! with a bare syntax error.

use serde::{Deserialize, Serialize};

use crate::lenient_json::{lenient_floats, quote_non_finite};

/// The whole manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Must be `"mien-bundle"`.
    pub format: String,
    /// Must be `1`.
    pub format_version: u32,
    /// Bundle id (by convention the folder name).
    pub id: String,
    #[serde(default)]
    pub display_name: String,
    /// `"multilinear_autoencoder"`, `"gan"`, `"linear"`, ...
    #[serde(default)]
    pub kind: String,
    /// Must be `"mm"`.
    pub units: String,
    /// File name of the model card, relative to the bundle folder.
    #[serde(default)]
    pub model_card: Option<String>,
    pub template: TemplateSpec,
    pub factors: Vec<FactorSpec>,
    #[serde(default)]
    pub presets: Vec<PresetSpec>,
    pub graphs: Graphs,
    /// Encoder input definition (docs/heightmap.md); required when there is an encoder.
    #[serde(default)]
    pub heightmap: Option<HeightmapParams>,
    /// Optional tensors for the native (ort-free) decoder.
    #[serde(default)]
    pub native: Option<NativeSpec>,
}

/// `template`: the reference mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemplateSpec {
    /// OBJ file name, positions in mm, one `vt` per vertex.
    pub mesh: String,
    pub vertex_count: usize,
    pub triangle_count: usize,
    /// Vertex indices (68 in Multi-PIE order for ICT models).
    #[serde(default)]
    pub landmarks: Vec<u64>,
    #[serde(default)]
    pub evaluation_region: Option<EvaluationRegion>,
}

/// `template.evaluation_region`: vertices `0..vertex_count` of the template.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluationRegion {
    pub name: String,
    pub vertex_count: usize,
}

/// One latent factor (`identity`, `expression`, ...).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FactorSpec {
    pub name: String,
    pub dim: usize,
    #[serde(default)]
    pub description: String,
    pub prior: Prior,
    /// Optional names of the `dim` components, in order (non-empty, unique), e.g. the
    /// ARKit blendshape names of an expression factor whose code is the ARKit weights.
    /// The editor labels the sliders with them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub component_names: Option<Vec<String>>,
}

impl FactorSpec {
    /// The name of component `index`, when the manifest names the components.
    pub fn component_name(&self, index: usize) -> Option<&str> {
        self.component_names
            .as_ref()?
            .get(index)
            .map(String::as_str)
    }
}

/// Diagonal Gaussian prior of a factor: `dim` means and `dim` standard deviations (> 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prior {
    #[serde(deserialize_with = "lenient_floats")]
    pub mean: Vec<f32>,
    #[serde(deserialize_with = "lenient_floats")]
    pub std: Vec<f32>,
}

/// A named full code of one factor (not a delta).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PresetSpec {
    pub name: String,
    /// `"emotion"`, `"viseme"`, `"arkit"`, `"identity"`, ...
    #[serde(default)]
    pub group: String,
    pub factor: String,
    #[serde(deserialize_with = "lenient_floats")]
    pub code: Vec<f32>,
    #[serde(default)]
    pub description: String,
}

/// `graphs`: the decoder (required) and the encoder (optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Graphs {
    pub decoder: GraphSpec,
    #[serde(default)]
    pub encoder: Option<GraphSpec>,
}

/// One ONNX graph file and its declared inputs and outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphSpec {
    pub file: String,
    pub inputs: Vec<TensorSpec>,
    pub outputs: Vec<TensorSpec>,
}

/// One graph input or output: name, shape (`-1` = dynamic) and element type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TensorSpec {
    pub name: String,
    pub shape: Vec<i64>,
    /// Only `"float32"` in v1.
    pub dtype: String,
    #[serde(default)]
    pub meaning: String,
}

/// `heightmap`: the parameters of docs/heightmap.md, in mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeightmapParams {
    pub resolution: usize,
    pub center_mm: [f64; 2],
    pub extent_mm: f64,
    pub z_near_mm: f64,
    pub z_far_mm: f64,
}

/// `native`: tensors for `x = mean + U (C ×2 w_id ×3 w_exp)`, or with
/// [`NativeSpec::constant_terms`] `x = mean + U (C ×2 [1, w_id] ×3 [1, w_exp])`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NativeSpec {
    /// Only `"multilinear"` in v1.
    pub kind: String,
    pub file: String,
    /// Index 0 of both code modes of the core is a constant 1 prepended to the code
    /// (default false): `core` is `[rank, 1 + dim_0, 1 + dim_1]`, so the model holds an
    /// additive one (`C[:, 0, 0]` mean offset, `C[:, 1 + i, 0]` first-factor basis,
    /// `C[:, 0, 1 + j]` second-factor basis, `C[:, 1 + i, 1 + j]` interactions).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub constant_terms: bool,
    pub tensors: NativeTensors,
}

impl NativeSpec {
    /// `[dim_0, dim_1]` of the core's code modes for factor dims `dims`: `dims`, or
    /// `dims + 1` each with [`NativeSpec::constant_terms`].
    pub fn core_code_dims(&self, dims: [usize; 2]) -> [usize; 2] {
        let c = usize::from(self.constant_terms);
        [dims[0] + c, dims[1] + c]
    }
}

/// The three tensors of the native multilinear decoder inside `native.file`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NativeTensors {
    /// `[3 n]`, xyz interleaved, mm.
    pub mean: TensorLocation,
    /// `[3 n, rank]`, row-major.
    pub basis: TensorLocation,
    /// `[rank, dim_0, dim_1]` (`[rank, 1 + dim_0, 1 + dim_1]` with constant terms),
    /// row-major.
    pub core: TensorLocation,
}

/// Where a little-endian row-major tensor lies in a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TensorLocation {
    /// Byte offset from the start of the file.
    pub offset: u64,
    pub shape: Vec<u64>,
    /// Element type: `"float32"` (when absent) or `"float16"` (IEEE 754 binary16);
    /// see [`TensorLocation::element_type`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dtype: Option<String>,
}

/// Element type of a native tensor, little-endian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TensorDtype {
    Float32,
    /// IEEE 754 binary16, widened to float32 exactly when read.
    Float16,
}

impl TensorDtype {
    /// The manifest spellings, for messages.
    pub const NAMES: [&'static str; 2] = ["float32", "float16"];

    /// `"float32"` or `"float16"`.
    pub fn parse(name: &str) -> Option<TensorDtype> {
        match name {
            "float32" => Some(TensorDtype::Float32),
            "float16" => Some(TensorDtype::Float16),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            TensorDtype::Float32 => "float32",
            TensorDtype::Float16 => "float16",
        }
    }

    /// Bytes per element.
    pub fn size(self) -> u64 {
        match self {
            TensorDtype::Float32 => 4,
            TensorDtype::Float16 => 2,
        }
    }
}

impl TensorLocation {
    /// The element type; `None` for a `dtype` this build does not know (validation
    /// refuses such a manifest).
    pub fn element_type(&self) -> Option<TensorDtype> {
        match &self.dtype {
            None => Some(TensorDtype::Float32),
            Some(name) => TensorDtype::parse(name),
        }
    }
}

impl Manifest {
    /// Parses manifest text. Bare `NaN` / `Infinity` / `-Infinity` (Python's `json.dump`)
    /// are read as non-finite numbers; everything else must be strict JSON.
    pub fn parse(text: &str) -> Result<Manifest, serde_json::Error> {
        serde_json::from_str(&quote_non_finite(text))
    }

    /// The factor called `name`, with its index.
    pub fn factor(&self, name: &str) -> Option<(usize, &FactorSpec)> {
        self.factors
            .iter()
            .enumerate()
            .find(|(_, f)| f.name == name)
    }
}
