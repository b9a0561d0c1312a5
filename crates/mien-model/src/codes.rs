//! Latent codes and the operations the editor performs on them.
//!
//! A model has latent factors (`identity` 100, `expression` 53 for ict-mae), each with
//! a diagonal Gaussian prior (`mean`, `std`, `dim` values each). A [`CodeSpace`] describes
//! them; a [`Codes`] holds one `Vec<f32>` per factor, in the manifest's factor order, and
//! a handle on its space. Codes are dimensionless. Every constructor and operation keeps
//! the invariant: right number of values per factor, all finite (a NaN or infinite value
//! is refused with [`ModelError::NonFiniteCode`] naming the factor and component).
//!
//! Operations (all in place on `self` unless noted):
//! - [`Codes::replace_factor`]: take one factor from another code (expression transfer);
//! - [`Codes::add_factor`]: add another code's factor as a delta from the prior mean,
//!   `self_f += w · (other_f − mean_f)`;
//! - [`Codes::interpolate`]: `a + t (b − a)` for all factors, any real `t` (extrapolation
//!   for `t` outside [0, 1]); [`Codes::interpolate_factor`] for one factor;
//! - [`CodeSpace::random`] / [`Codes::randomize_factor`]: seeded samples from the prior;
//! - [`Codes::apply_preset`]: `code_f = mean_f + t (preset − mean_f)`;
//! - [`Codes::clamp_sigma`]: each component to `mean ± k · std`.
//!
//! Codes read from a file (code files, sessions, the autosave) must also lie within
//! [`MAX_CODE_SIGMA`] standard deviations of the prior mean ([`FactorPrior::sigmas`]);
//! see `code_file`.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::ModelError;
use crate::manifest::{Manifest, PresetSpec};

/// How far from the prior mean, in prior standard deviations, a code read from a file
/// may be: `|code − mean| ≤ MAX_CODE_SIGMA · std` for every component. Beyond it the
/// file is refused (a value such as `1e30` would put vertices at `1e30` mm).
///
/// Far above anything the editor or the shipped bundles produce in normal use: the
/// largest preset of the shipped bundles is 3.9σ (ict-gan's `identity_5`), that of the
/// first ict-mae was 43.1σ (`mouthLeft`, expression component 0), 86.1σ at intensity 2
/// and 431σ at the command line's largest intensity, 10. The editor can
/// compound edits (a preset at 1.5 plus a transfer added at weight 2 is already 194σ,
/// an interpolation extrapolated to t = 2 as much), so the bound is loose on purpose: it
/// refuses corrupt or absurd values, not unusual faces.
pub const MAX_CODE_SIGMA: f32 = 1000.0;

/// A named preset: a full code of one factor.
pub type Preset = PresetSpec;

/// One latent factor and its prior (`mean.len() == std.len() == dim`).
#[derive(Debug, Clone, PartialEq)]
pub struct FactorPrior {
    pub name: String,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl FactorPrior {
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// `|value − mean| / std` of component `index` (in f64: no overflow for values far
    /// out), or `None` for an index beyond the factor.
    pub fn sigmas(&self, index: usize, value: f32) -> Option<f64> {
        let (m, s) = (*self.mean.get(index)?, *self.std.get(index)?);
        Some((f64::from(value) - f64::from(m)).abs() / f64::from(s))
    }
}

/// The latent factors of a model, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct CodeSpace {
    factors: Vec<FactorPrior>,
}

/// Options of [`CodeSpace::random`] and [`Codes::randomize_factor`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomOptions {
    /// Seed of the generator (ChaCha8); the same seed gives the same code.
    pub seed: u64,
    /// Multiplies the prior standard deviation (1 = the prior itself).
    pub sigma_scale: f32,
    /// Resample components beyond this many (scaled) standard deviations; `None` = no
    /// truncation. Default 3.
    pub truncate_sigma: Option<f32>,
}

impl Default for RandomOptions {
    fn default() -> Self {
        RandomOptions {
            seed: 0,
            sigma_scale: 1.0,
            truncate_sigma: Some(3.0),
        }
    }
}

impl CodeSpace {
    /// Checks that every factor has a name, `dim > 0`, finite means and `std > 0`.
    pub fn new(factors: Vec<FactorPrior>) -> Result<Arc<CodeSpace>, ModelError> {
        if factors.is_empty() {
            return Err(ModelError::Unsupported(
                "a code space needs at least one factor".into(),
            ));
        }
        for (i, f) in factors.iter().enumerate() {
            if f.name.is_empty() || factors[..i].iter().any(|g| g.name == f.name) {
                return Err(ModelError::Unsupported(format!(
                    "factor {i}: empty or duplicate name {:?}",
                    f.name
                )));
            }
            if f.mean.is_empty() || f.std.len() != f.mean.len() {
                return Err(ModelError::Length {
                    what: format!("prior std of factor {:?}", f.name),
                    expected: f.mean.len(),
                    got: f.std.len(),
                });
            }
            if let Some(k) = f.mean.iter().position(|v| !v.is_finite()) {
                return Err(ModelError::NonFiniteCode {
                    factor: format!("{} prior mean", f.name),
                    index: k,
                    value: f.mean[k],
                });
            }
            if let Some(k) = f.std.iter().position(|&s| !(s.is_finite() && s > 0.0)) {
                return Err(ModelError::NonFiniteCode {
                    factor: format!("{} prior std (must be > 0)", f.name),
                    index: k,
                    value: f.std[k],
                });
            }
        }
        Ok(Arc::new(CodeSpace { factors }))
    }

    /// The code space of a validated manifest.
    pub fn from_manifest(m: &Manifest) -> Result<Arc<CodeSpace>, ModelError> {
        CodeSpace::new(
            m.factors
                .iter()
                .map(|f| FactorPrior {
                    name: f.name.clone(),
                    mean: f.prior.mean.clone(),
                    std: f.prior.std.clone(),
                })
                .collect(),
        )
    }

    pub fn factors(&self) -> &[FactorPrior] {
        &self.factors
    }

    /// Index of the factor called `name`.
    pub fn index_of(&self, name: &str) -> Result<usize, ModelError> {
        self.factors
            .iter()
            .position(|f| f.name == name)
            .ok_or_else(|| ModelError::Unknown {
                what: "factor",
                name: name.to_string(),
                known: self
                    .factors
                    .iter()
                    .map(|f| f.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Sum of the factor dims.
    pub fn total_dim(&self) -> usize {
        self.factors.iter().map(FactorPrior::dim).sum()
    }

    /// The code at the prior mean (the "average face").
    pub fn prior_mean(self: &Arc<Self>) -> Codes {
        Codes {
            space: Arc::clone(self),
            values: self.factors.iter().map(|f| f.mean.clone()).collect(),
        }
    }

    /// Codes from values, one `Vec` per factor in order; checks lengths and finiteness.
    pub fn codes(self: &Arc<Self>, values: Vec<Vec<f32>>) -> Result<Codes, ModelError> {
        if values.len() != self.factors.len() {
            return Err(ModelError::Length {
                what: "codes (number of factors)".into(),
                expected: self.factors.len(),
                got: values.len(),
            });
        }
        for (f, v) in self.factors.iter().zip(&values) {
            check_values(f, v)?;
        }
        Ok(Codes {
            space: Arc::clone(self),
            values,
        })
    }

    /// A sample from the prior, `mean + sigma_scale · std · z`, `z ~ N(0, 1)` (truncated).
    pub fn random(self: &Arc<Self>, options: &RandomOptions) -> Codes {
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        let values = self
            .factors
            .iter()
            .map(|f| sample(f, &mut rng, options))
            .collect();
        Codes {
            space: Arc::clone(self),
            values,
        }
    }
}

fn sample(f: &FactorPrior, rng: &mut ChaCha8Rng, options: &RandomOptions) -> Vec<f32> {
    f.mean
        .iter()
        .zip(&f.std)
        .map(|(&m, &s)| {
            let mut z: f32 = rng.sample(StandardNormal);
            if let Some(k) = options.truncate_sigma.filter(|k| *k > 0.0) {
                let mut tries = 0;
                while z.abs() > k && tries < 64 {
                    z = rng.sample(StandardNormal);
                    tries += 1;
                }
                z = z.clamp(-k, k);
            }
            let v = m + options.sigma_scale * s * z;
            if v.is_finite() { v } else { m }
        })
        .collect()
}

fn check_values(f: &FactorPrior, v: &[f32]) -> Result<(), ModelError> {
    if v.len() != f.dim() {
        return Err(ModelError::Length {
            what: format!("code of factor {:?}", f.name),
            expected: f.dim(),
            got: v.len(),
        });
    }
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(ModelError::NonFiniteCode {
            factor: f.name.clone(),
            index: k,
            value: v[k],
        });
    }
    Ok(())
}

/// One value vector per factor of its [`CodeSpace`], all finite.
#[derive(Debug, Clone)]
pub struct Codes {
    space: Arc<CodeSpace>,
    values: Vec<Vec<f32>>,
}

impl PartialEq for Codes {
    fn eq(&self, other: &Self) -> bool {
        self.values == other.values
            && (Arc::ptr_eq(&self.space, &other.space) || self.space == other.space)
    }
}

impl Codes {
    pub fn space(&self) -> &Arc<CodeSpace> {
        &self.space
    }

    /// The values, one slice per factor in order.
    pub fn values(&self) -> &[Vec<f32>] {
        &self.values
    }

    /// The values of factor `name`.
    pub fn factor(&self, name: &str) -> Result<&[f32], ModelError> {
        Ok(&self.values[self.space.index_of(name)?])
    }

    /// Sets factor `name` to `values` (checked: length and finiteness).
    pub fn set_factor(&mut self, name: &str, values: &[f32]) -> Result<(), ModelError> {
        let i = self.space.index_of(name)?;
        check_values(&self.space.factors[i], values)?;
        self.values[i].copy_from_slice(values);
        Ok(())
    }

    /// Sets component `index` of factor `name` (a slider).
    pub fn set_component(
        &mut self,
        name: &str,
        index: usize,
        value: f32,
    ) -> Result<(), ModelError> {
        let i = self.space.index_of(name)?;
        let dim = self.space.factors[i].dim();
        if index >= dim {
            return Err(ModelError::Length {
                what: format!("component index of factor {name:?} (must be below)"),
                expected: dim,
                got: index,
            });
        }
        if !value.is_finite() {
            return Err(ModelError::NonFiniteCode {
                factor: name.to_string(),
                index,
                value,
            });
        }
        self.values[i][index] = value;
        Ok(())
    }

    fn same_space(&self, other: &Codes) -> Result<(), ModelError> {
        if Arc::ptr_eq(&self.space, &other.space) || *self.space == *other.space {
            Ok(())
        } else {
            Err(ModelError::Unsupported(
                "the two codes belong to different models (factor layouts differ)".into(),
            ))
        }
    }

    /// Applies `op` to factor `i`'s values and rolls back if a value became non-finite.
    fn update(&mut self, i: usize, op: impl Fn(usize, f32) -> f32) -> Result<(), ModelError> {
        let f = &self.space.factors[i];
        let new: Vec<f32> = self.values[i]
            .iter()
            .enumerate()
            .map(|(k, &v)| op(k, v))
            .collect();
        check_values(f, &new)?;
        self.values[i] = new;
        Ok(())
    }

    /// Replaces factor `name` with `other`'s (e.g. take the expression of another face).
    pub fn replace_factor(&mut self, name: &str, other: &Codes) -> Result<(), ModelError> {
        self.same_space(other)?;
        let i = self.space.index_of(name)?;
        self.values[i].clone_from(&other.values[i]);
        Ok(())
    }

    /// Adds `other`'s factor `name` as a delta from the prior mean, scaled by `weight`:
    /// `self_f += weight · (other_f − mean_f)`. Adding the prior mean changes nothing.
    pub fn add_factor(&mut self, name: &str, other: &Codes, weight: f32) -> Result<(), ModelError> {
        self.same_space(other)?;
        let i = self.space.index_of(name)?;
        let space = Arc::clone(&self.space);
        let mean = &space.factors[i].mean;
        let o = &other.values[i];
        self.update(i, |k, v| v + weight * (o[k] - mean[k]))
    }

    /// `a + t (b − a)` for every factor; `t = 0` gives `a`, `t = 1` gives `b`, other `t`
    /// extrapolate.
    pub fn interpolate(a: &Codes, b: &Codes, t: f32) -> Result<Codes, ModelError> {
        a.same_space(b)?;
        let mut out = a.clone();
        for i in 0..out.values.len() {
            let bv = &b.values[i];
            out.update(i, |k, v| lerp(v, bv[k], t))?;
        }
        Ok(out)
    }

    /// Moves factor `name` to `self + t (target − self)`.
    pub fn interpolate_factor(
        &mut self,
        name: &str,
        target: &Codes,
        t: f32,
    ) -> Result<(), ModelError> {
        self.same_space(target)?;
        let i = self.space.index_of(name)?;
        let b = target.values[i].clone();
        self.update(i, |k, v| lerp(v, b[k], t))
    }

    /// Replaces factor `name` with a seeded sample of its prior.
    pub fn randomize_factor(
        &mut self,
        name: &str,
        options: &RandomOptions,
    ) -> Result<(), ModelError> {
        let i = self.space.index_of(name)?;
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        self.values[i] = sample(&self.space.factors[i], &mut rng, options);
        Ok(())
    }

    /// Sets the preset's factor to `mean + intensity · (preset − mean)`: intensity 0 is
    /// the prior mean, 1 the preset itself.
    pub fn apply_preset(&mut self, preset: &Preset, intensity: f32) -> Result<(), ModelError> {
        let i = self.space.index_of(&preset.factor)?;
        let space = Arc::clone(&self.space);
        let f = &space.factors[i];
        if preset.code.len() != f.dim() {
            return Err(ModelError::Length {
                what: format!("preset {:?} code", preset.name),
                expected: f.dim(),
                got: preset.code.len(),
            });
        }
        if let Some(k) = preset.code.iter().position(|v| !v.is_finite()) {
            return Err(ModelError::NonFiniteCode {
                factor: format!("preset {:?}", preset.name),
                index: k,
                value: preset.code[k],
            });
        }
        self.update(i, |k, _| {
            f.mean[k] + intensity * (preset.code[k] - f.mean[k])
        })
    }

    /// Clamps every component to `mean ± k · std` (`k ≥ 0`).
    pub fn clamp_sigma(&mut self, k: f32) {
        let k = if k.is_finite() { k.max(0.0) } else { return };
        for (f, v) in self.space.factors.iter().zip(self.values.iter_mut()) {
            for ((x, &m), &s) in v.iter_mut().zip(&f.mean).zip(&f.std) {
                *x = x.clamp(m - k * s, m + k * s);
            }
        }
    }

    /// Largest `|value − mean| / std` over all components (how unusual the code is).
    pub fn max_sigma(&self) -> f32 {
        self.space
            .factors
            .iter()
            .zip(&self.values)
            .flat_map(|(f, v)| {
                v.iter()
                    .zip(&f.mean)
                    .zip(&f.std)
                    .map(|((x, m), s)| (x - m).abs() / s)
            })
            .fold(0.0, f32::max)
    }
}

/// `(1 − t) a + t b`: exactly `a` at `t = 0` and exactly `b` at `t = 1`.
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    (1.0 - t) * a + t * b
}
