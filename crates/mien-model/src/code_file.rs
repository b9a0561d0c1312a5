//! The code file: latent codes of one face saved as JSON (docs/code-file.md).
//!
//! ```json
//! { "format": "mien-codes", "format_version": 1, "model": "ict-mae",
//!   "codes": { "identity": [0.12, ...], "expression": [...] } }
//! ```
//!
//! [`CodeFile`] is the file as read or written: a model (bundle) id and one value list per
//! factor, in the order of the file (written in the model's factor order). It parses
//! leniently on purpose — `null`, `NaN`, `Infinity`, `-Infinity` (bare words as Python's
//! `json.dump` writes them, or strings) are read as non-finite values — so that
//! [`CodeFile::validate`] / [`CodeFile::codes`] can refuse them with a message that names
//! the factor and the component instead of a bare JSON syntax error.
//!
//! Validation against a model, in this order, each a [`CodeFileErrorKind`]: the model id
//! equals the bundle's (`OtherModel`); every factor of the file exists in the model
//! (`UnknownFactor`); every factor of the model is in the file (`MissingFactor`); each
//! list has the factor's dim (`Length`, expected vs got); every value is finite
//! (`NonFinite`, factor and index); every value is within [`MAX_CODE_SIGMA`] prior
//! standard deviations of the prior mean (`FarFromPrior`, factor, index and how far).
//! Errors carry the file path when there is one. Sessions and the autosave hold their
//! codes as code files and are validated the same way.
//!
//! Saving goes through [`mien_mesh::io::write_atomically`]: a failed save leaves the
//! previous file untouched. Codes are dimensionless; `f32` values round-trip exactly
//! (shortest representation that parses back to the same `f32`).

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::codes::{CodeSpace, Codes, FactorPrior, MAX_CODE_SIGMA};
use crate::lenient_json::{lenient_floats, quote_non_finite};
use crate::manifest::Manifest;

/// Value of the `format` field.
pub const CODE_FILE_FORMAT: &str = "mien-codes";
/// The `format_version` this crate reads and writes.
pub const CODE_FILE_VERSION: u32 = 1;

/// A code file: the latent codes of one face for one model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CodeFile {
    /// Must be [`CODE_FILE_FORMAT`].
    pub format: String,
    /// Must be [`CODE_FILE_VERSION`].
    pub format_version: u32,
    /// Id of the bundle the codes belong to (`manifest.json` `id`).
    pub model: String,
    /// One value list per factor, in file order.
    pub codes: FactorValues,
}

/// Factor name → values, kept in order (serialised as a JSON object).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FactorValues(pub Vec<(String, Vec<f32>)>);

impl FactorValues {
    /// The values of factor `name`, if present.
    pub fn get(&self, name: &str) -> Option<&[f32]> {
        self.0
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }
}

/// Why a code file could not be read, written or used; `path` is the file, when known.
#[derive(Debug, thiserror::Error)]
#[error("{}{kind}", path_prefix(.path))]
pub struct CodeFileError {
    pub path: Option<PathBuf>,
    pub kind: CodeFileErrorKind,
}

fn path_prefix(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .map(|p| format!("{}: ", p.display()))
        .unwrap_or_default()
}

/// What is wrong with a code file.
#[derive(Debug, thiserror::Error)]
pub enum CodeFileErrorKind {
    #[error("cannot read the code file: {0}")]
    Read(#[source] std::io::Error),
    #[error("cannot write the code file: {0}")]
    Write(#[source] std::io::Error),
    /// Not JSON, or not the structure of docs/code-file.md.
    #[error("not a valid mien code file: {0}")]
    Syntax(String),
    #[error("\"format\" is {found:?}, expected \"{CODE_FILE_FORMAT}\" (not a mien code file)")]
    Format { found: String },
    #[error(
        "format_version {found} is not supported (this version of mien reads {CODE_FILE_VERSION})"
    )]
    Version { found: u32 },
    /// The file is for another model.
    #[error("the codes are for model {file_model:?}, but the bundle is {bundle_model:?}")]
    OtherModel {
        file_model: String,
        bundle_model: String,
    },
    #[error("factor {factor:?} appears twice")]
    DuplicateFactor { factor: String },
    #[error("unknown factor {factor:?}; model {model:?} has: {known}")]
    UnknownFactor {
        factor: String,
        model: String,
        known: String,
    },
    #[error("factor {factor:?} is missing (model {model:?} needs {dim} values for it)")]
    MissingFactor {
        factor: String,
        model: String,
        dim: usize,
    },
    #[error("factor {factor:?} has {got} values, expected {expected}")]
    Length {
        factor: String,
        expected: usize,
        got: usize,
    },
    #[error("{factor}[{index}] is not a finite number ({value})")]
    NonFinite {
        factor: String,
        index: usize,
        value: f32,
    },
    /// A value so far from the prior that it cannot be a face of the model (e.g. `1e30`).
    #[error(
        "{factor}[{index}] = {value:e} is {sigmas:.3e} standard deviations from the prior mean \
         {mean} (std {std}); codes more than {MAX_CODE_SIGMA} standard deviations away are refused"
    )]
    FarFromPrior {
        factor: String,
        index: usize,
        value: f32,
        mean: f32,
        std: f32,
        sigmas: f64,
    },
    /// The model refused the codes for another reason.
    #[error("{0}")]
    Model(#[source] crate::ModelError),
}

impl CodeFileErrorKind {
    fn at(self, path: Option<&Path>) -> CodeFileError {
        CodeFileError {
            path: path.map(Path::to_path_buf),
            kind: self,
        }
    }
}

impl CodeFile {
    /// The code file of `codes` for model `model_id`, factors in the model's order.
    pub fn from_codes(model_id: &str, codes: &Codes) -> CodeFile {
        let values = codes
            .space()
            .factors()
            .iter()
            .zip(codes.values())
            .map(|(f, v)| (f.name.clone(), v.clone()))
            .collect();
        CodeFile {
            format: CODE_FILE_FORMAT.to_owned(),
            format_version: CODE_FILE_VERSION,
            model: model_id.to_owned(),
            codes: FactorValues(values),
        }
    }

    /// Parses code-file text (lenient about non-finite numbers, see the module doc) and
    /// checks `format` and `format_version`.
    pub fn parse(text: &str) -> Result<CodeFile, CodeFileError> {
        Self::parse_at(text, None)
    }

    fn parse_at(text: &str, path: Option<&Path>) -> Result<CodeFile, CodeFileError> {
        let file: CodeFile = serde_json::from_str(&quote_non_finite(text))
            .map_err(|e| CodeFileErrorKind::Syntax(e.to_string()).at(path))?;
        if file.format != CODE_FILE_FORMAT {
            return Err(CodeFileErrorKind::Format { found: file.format }.at(path));
        }
        if file.format_version != CODE_FILE_VERSION {
            return Err(CodeFileErrorKind::Version {
                found: file.format_version,
            }
            .at(path));
        }
        for (i, (name, _)) in file.codes.0.iter().enumerate() {
            if file.codes.0[..i].iter().any(|(n, _)| n == name) {
                return Err(CodeFileErrorKind::DuplicateFactor {
                    factor: name.clone(),
                }
                .at(path));
            }
        }
        Ok(file)
    }

    /// Reads and parses the code file at `path` (not yet checked against a model).
    pub fn load(path: impl AsRef<Path>) -> Result<CodeFile, CodeFileError> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|e| CodeFileErrorKind::Read(e).at(Some(path)))?;
        Self::parse_at(&text, Some(path))
    }

    /// The file as pretty-printed JSON text (non-finite values are written as `null`).
    pub fn to_json(&self) -> String {
        // Serialising plain strings, integers and float lists cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }

    /// Writes the file to `path` atomically (a failure leaves the old file untouched).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), CodeFileError> {
        let path = path.as_ref();
        let text = self.to_json();
        mien_mesh::io::write_atomically(path, |w| w.write_all(text.as_bytes())).map_err(|e| {
            let source = match e {
                mien_mesh::io::AtomicWriteError::Io(e)
                | mien_mesh::io::AtomicWriteError::Content(e) => e,
            };
            CodeFileErrorKind::Write(source).at(Some(path))
        })
    }

    /// Checks the file against a model's manifest: id, factor names, lengths, finiteness.
    pub fn validate(&self, manifest: &Manifest) -> Result<(), CodeFileError> {
        let priors: Vec<FactorPrior> = manifest
            .factors
            .iter()
            .map(|f| FactorPrior {
                name: f.name.clone(),
                mean: f.prior.mean.clone(),
                std: f.prior.std.clone(),
            })
            .collect();
        let factors: Vec<(&FactorPrior, usize)> = manifest
            .factors
            .iter()
            .zip(&priors)
            .map(|(f, p)| (p, f.dim))
            .collect();
        self.check(&manifest.id, &factors, None)
    }

    /// The codes of the file for model `model_id` with factors `space`, validated as by
    /// [`CodeFile::validate`]; the factors are reordered to the model's order.
    pub fn codes(&self, model_id: &str, space: &Arc<CodeSpace>) -> Result<Codes, CodeFileError> {
        self.codes_at(model_id, space, None)
    }

    fn codes_at(
        &self,
        model_id: &str,
        space: &Arc<CodeSpace>,
        path: Option<&Path>,
    ) -> Result<Codes, CodeFileError> {
        let factors: Vec<(&FactorPrior, usize)> =
            space.factors().iter().map(|f| (f, f.dim())).collect();
        self.check(model_id, &factors, path)?;
        let values = factors
            .iter()
            .map(|(f, _)| self.codes.get(&f.name).unwrap_or_default().to_vec())
            .collect();
        // `check` established every invariant `CodeSpace::codes` tests.
        space
            .codes(values)
            .map_err(|e| CodeFileErrorKind::Model(e).at(path))
    }

    /// `factors`: each factor's prior and its dim (the manifest's `dim`).
    fn check(
        &self,
        model_id: &str,
        factors: &[(&FactorPrior, usize)],
        path: Option<&Path>,
    ) -> Result<(), CodeFileError> {
        if self.model != model_id {
            return Err(CodeFileErrorKind::OtherModel {
                file_model: self.model.clone(),
                bundle_model: model_id.to_owned(),
            }
            .at(path));
        }
        for (name, _) in &self.codes.0 {
            if !factors.iter().any(|(f, _)| f.name == *name) {
                return Err(CodeFileErrorKind::UnknownFactor {
                    factor: name.clone(),
                    model: model_id.to_owned(),
                    known: factors
                        .iter()
                        .map(|(f, _)| f.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                }
                .at(path));
            }
        }
        for &(prior, dim) in factors {
            let name = prior.name.as_str();
            let Some(values) = self.codes.get(name) else {
                return Err(CodeFileErrorKind::MissingFactor {
                    factor: name.to_owned(),
                    model: model_id.to_owned(),
                    dim,
                }
                .at(path));
            };
            if values.len() != dim {
                return Err(CodeFileErrorKind::Length {
                    factor: name.to_owned(),
                    expected: dim,
                    got: values.len(),
                }
                .at(path));
            }
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(CodeFileErrorKind::NonFinite {
                    factor: name.to_owned(),
                    index,
                    value: values[index],
                }
                .at(path));
            }
            let far = values.iter().enumerate().find_map(|(index, &value)| {
                let sigmas = prior.sigmas(index, value)?;
                (sigmas > f64::from(MAX_CODE_SIGMA)).then_some((index, value, sigmas))
            });
            if let Some((index, value, sigmas)) = far {
                return Err(CodeFileErrorKind::FarFromPrior {
                    factor: name.to_owned(),
                    index,
                    value,
                    mean: prior.mean[index],
                    std: prior.std[index],
                    sigmas,
                }
                .at(path));
            }
        }
        Ok(())
    }
}

/// Reads the code file at `path` and returns its codes for model `model_id` (the
/// manifest `id`) with factors `space`, validated (errors name the file). For a
/// [`Bundle`](crate::Bundle): `load_codes(path, &b.manifest().id, b.code_space())`.
pub fn load_codes(
    path: impl AsRef<Path>,
    model_id: &str,
    space: &Arc<CodeSpace>,
) -> Result<Codes, CodeFileError> {
    let path = path.as_ref();
    CodeFile::load(path)?.codes_at(model_id, space, Some(path))
}

/// Writes `codes` of model `model_id` to `path` as a code file, atomically.
pub fn save_codes(
    path: impl AsRef<Path>,
    model_id: &str,
    codes: &Codes,
) -> Result<(), CodeFileError> {
    CodeFile::from_codes(model_id, codes).save(path)
}

impl Serialize for FactorValues {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (name, values) in &self.0 {
            map.serialize_entry(name, values)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for FactorValues {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Ordered;
        impl<'de> Visitor<'de> for Ordered {
            type Value = FactorValues;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an object mapping factor names to lists of numbers")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<FactorValues, A::Error> {
                let mut out = Vec::new();
                while let Some((name, LenientFloats(values))) =
                    map.next_entry::<String, LenientFloats>()?
                {
                    out.push((name, values));
                }
                Ok(FactorValues(out))
            }
        }
        deserializer.deserialize_map(Ordered)
    }
}

/// A list of numbers where `null`, `"NaN"`, `"Infinity"` and `"-Infinity"` are read as
/// non-finite values (refused later, with the factor and index named).
struct LenientFloats(Vec<f32>);

impl<'de> Deserialize<'de> for LenientFloats {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        lenient_floats(deserializer).map(LenientFloats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codes::FactorPrior;

    fn space() -> Arc<CodeSpace> {
        CodeSpace::new(vec![
            FactorPrior {
                name: "identity".into(),
                mean: vec![0.0; 3],
                std: vec![1.0; 3],
            },
            FactorPrior {
                name: "expression".into(),
                mean: vec![0.5; 2],
                std: vec![2.0; 2],
            },
        ])
        .unwrap()
    }

    fn text(codes: &str) -> String {
        format!(r#"{{"format":"mien-codes","format_version":1,"model":"m","codes":{{{codes}}}}}"#)
    }

    fn kind(codes: &str) -> CodeFileErrorKind {
        let file = CodeFile::parse(&text(codes)).unwrap();
        file.codes("m", &space()).unwrap_err().kind
    }

    #[test]
    fn round_trip_keeps_values_bit_for_bit_and_model_order() {
        let s = space();
        let mut c = s.prior_mean();
        c.set_factor("identity", &[0.1, -1.0e-7, 999.99994])
            .unwrap();
        c.set_factor("expression", &[1.0 / 3.0, -2.5]).unwrap();
        let json = CodeFile::from_codes("m", &c).to_json();
        assert!(json.find("identity").unwrap() < json.find("expression").unwrap());
        let back = CodeFile::parse(&json).unwrap().codes("m", &s).unwrap();
        assert_eq!(back, c);
        // The text keeps the largest f32 too (validation refuses it, see below).
        let mut file = CodeFile::from_codes("m", &c);
        file.codes.0[0].1[2] = 3.4028235e38;
        assert_eq!(CodeFile::parse(&file.to_json()).unwrap(), file);
    }

    #[test]
    fn codes_far_from_the_prior_are_refused_with_factor_index_and_bound() {
        // identity: mean 0, std 1; expression: mean 0.5, std 2.
        for (codes, factor, index) in [
            (r#""identity":[0,1e30,0],"expression":[0,0]"#, "identity", 1),
            (
                r#""identity":[0,0,-1000.5],"expression":[0,0]"#,
                "identity",
                2,
            ),
            (
                r#""identity":[0,0,0],"expression":[0,2001.6]"#,
                "expression",
                1,
            ),
        ] {
            let e = kind(codes);
            assert!(
                matches!(&e, CodeFileErrorKind::FarFromPrior { factor: f, index: i, .. }
                    if f == factor && *i == index),
                "{codes}: {e}"
            );
            let text = e.to_string();
            assert!(text.contains(&format!("{factor}[{index}]")), "{text}");
            assert!(text.contains("standard deviations"), "{text}");
            assert!(text.contains("1000"), "{text}");
        }
        // Up to the bound is accepted: 999.9σ, and the mean ± 1000σ exactly.
        let c = CodeFile::parse(&text(
            r#""identity":[999.9,-1000,0],"expression":[-1999.5,2000.5]"#,
        ))
        .unwrap()
        .codes("m", &space())
        .unwrap();
        assert!(c.max_sigma() <= MAX_CODE_SIGMA, "{}", c.max_sigma());
        // validate() (manifest priors) refuses the same way.
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/tiny-bundle/manifest.json"
        );
        let manifest = Manifest::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
        let space = CodeSpace::from_manifest(&manifest).unwrap();
        let mut far = CodeFile::from_codes(&manifest.id, &space.prior_mean());
        far.codes.0[0].1[0] = 1e30;
        let e = far.validate(&manifest).unwrap_err().kind;
        assert!(
            matches!(e, CodeFileErrorKind::FarFromPrior { index: 0, .. }),
            "{e}"
        );
    }

    #[test]
    fn file_order_does_not_matter() {
        let c = CodeFile::parse(&text(r#""expression":[1,2],"identity":[3,4,5]"#))
            .unwrap()
            .codes("m", &space())
            .unwrap();
        assert_eq!(c.values(), &[vec![3.0, 4.0, 5.0], vec![1.0, 2.0]]);
    }

    #[test]
    fn refusals_are_typed_and_say_what_is_wrong() {
        let e = kind(r#""identity":[0,0],"expression":[0,0]"#);
        assert!(
            matches!(&e, CodeFileErrorKind::Length { factor, expected: 3, got: 2 } if factor == "identity"),
            "{e}"
        );
        assert!(e.to_string().contains("expected 3"), "{e}");

        for bad in ["NaN", "null", "Infinity", "-Infinity", "\"NaN\""] {
            let e = kind(&format!(r#""identity":[0,0,0],"expression":[0,{bad}]"#));
            assert!(
                matches!(&e, CodeFileErrorKind::NonFinite { factor, index: 1, .. } if factor == "expression"),
                "{bad}: {e}"
            );
            assert!(e.to_string().contains("expression[1]"), "{e}");
        }

        let e = kind(r#""identity":[0,0,0]"#);
        assert!(
            matches!(&e, CodeFileErrorKind::MissingFactor { factor, dim: 2, .. } if factor == "expression"),
            "{e}"
        );
        let e = kind(r#""identity":[0,0,0],"expression":[0,0],"noise":[1]"#);
        assert!(
            matches!(&e, CodeFileErrorKind::UnknownFactor { factor, .. } if factor == "noise"),
            "{e}"
        );
        assert!(e.to_string().contains("identity, expression"), "{e}");

        let file = CodeFile::parse(&text(r#""identity":[0,0,0],"expression":[0,0]"#)).unwrap();
        let e = file.codes("other", &space()).unwrap_err().kind;
        assert!(matches!(e, CodeFileErrorKind::OtherModel { .. }), "{e}");
    }

    #[test]
    fn syntax_format_version_and_duplicates() {
        let k = |t: &str| CodeFile::parse(t).unwrap_err().kind;
        assert!(matches!(k("{"), CodeFileErrorKind::Syntax(_)));
        assert!(matches!(
            k(r#"{"format":"x","format_version":1,"model":"m","codes":{}}"#),
            CodeFileErrorKind::Format { .. }
        ));
        assert!(matches!(
            k(r#"{"format":"mien-codes","format_version":2,"model":"m","codes":{}}"#),
            CodeFileErrorKind::Version { found: 2 }
        ));
        assert!(matches!(
            k(&text(r#""identity":[1,2,3],"identity":[1,2,3]"#)),
            CodeFileErrorKind::DuplicateFactor { .. }
        ));
        assert!(matches!(
            k(&text(r#""identity":[1,"x",3]"#)),
            CodeFileErrorKind::Syntax(_)
        ));
    }

    #[test]
    fn validates_against_a_manifest() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/tiny-bundle/manifest.json"
        );
        let manifest = Manifest::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
        let space = CodeSpace::from_manifest(&manifest).unwrap();
        let good = CodeFile::from_codes(&manifest.id, &space.prior_mean());
        good.validate(&manifest).unwrap();
        let mut bad = good.clone();
        bad.codes.0[0].1.push(0.0);
        let e = bad.validate(&manifest).unwrap_err().kind;
        assert!(matches!(e, CodeFileErrorKind::Length { .. }), "{e}");
        let mut other = good;
        other.model = "another-model".into();
        assert!(other.validate(&manifest).is_err());
    }

    #[test]
    fn save_and_load_name_the_file() {
        let dir = std::env::temp_dir().join(format!("mien-code-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("codes.json");
        let c = space().prior_mean();
        save_codes(&path, "m", &c).unwrap();
        let file = CodeFile::load(&path).unwrap();
        assert_eq!(file.codes("m", &space()).unwrap(), c);

        std::fs::write(&path, text(r#""identity":[0,0],"expression":[0,0]"#)).unwrap();
        let e = load_codes(&path, "m", &space()).unwrap_err();
        assert!(
            e.to_string().starts_with(&path.display().to_string()),
            "{e}"
        );

        let missing = dir.join("nope.json");
        let e = CodeFile::load(&missing).unwrap_err();
        assert!(matches!(e.kind, CodeFileErrorKind::Read(_)));
        assert!(e.to_string().contains("nope.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
