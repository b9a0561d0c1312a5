//! Expression (and viseme) transfer between two face slots (thesis §5.4.7).
//!
//! For each chosen factor `f` of the target code:
//! - **replace**: `target_f = source_f` (the target takes the source's expression);
//! - **add**: `target_f = target_f + w · (source_f − reference_f)`, where the reference is
//!   the prior mean of the factor, or the model's neutral preset of that factor when the
//!   bundle has one and it is asked for. Adding a neutral source changes nothing.
//!
//! Locked factors of the target are never changed; they are reported as skipped.

use std::collections::BTreeSet;

use anyhow::{Context as _, bail};
use mien_model::{Codes, Preset};

/// How the source factor is put into the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TransferMode {
    /// Replace the target's factor by the source's.
    #[default]
    Replace,
    /// Add the source's offset from the reference to the target's factor.
    Add,
}

impl TransferMode {
    pub fn label(self) -> &'static str {
        match self {
            TransferMode::Replace => "Replace",
            TransferMode::Add => "Add",
        }
    }
}

/// What "the source's neutral" is in add mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AddReference {
    /// The prior mean of the factor.
    #[default]
    PriorMean,
    /// The preset named `neutral` of that factor, if the bundle has one (else the prior
    /// mean).
    NeutralPreset,
}

/// Options of [`transfer`].
#[derive(Debug, Clone, PartialEq)]
pub struct TransferOptions {
    /// Factors to transfer, by name.
    pub factors: Vec<String>,
    pub mode: TransferMode,
    /// Weight `w` of add mode.
    pub weight: f32,
    pub reference: AddReference,
}

impl Default for TransferOptions {
    fn default() -> Self {
        Self {
            factors: vec!["expression".to_owned()],
            mode: TransferMode::Replace,
            weight: 1.0,
            reference: AddReference::PriorMean,
        }
    }
}

/// The factors that make sense to transfer by default: every factor except identity and
/// noise-like ones (expression, viseme, …).
pub fn default_transfer_factors(codes: &Codes) -> Vec<String> {
    codes
        .space()
        .factors()
        .iter()
        .map(|f| f.name.clone())
        .filter(|n| n != "identity" && n != "noise")
        .collect()
}

/// The outcome of a transfer.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferResult {
    /// The new target code.
    pub codes: Codes,
    /// Factors that were transferred.
    pub applied: Vec<String>,
    /// Factors left as they were because they are locked in the target.
    pub skipped_locked: Vec<String>,
}

/// Transfers the chosen factors of `source` into `target` (see the module docs).
pub fn transfer(
    source: &Codes,
    target: &Codes,
    target_locked: &BTreeSet<String>,
    presets: &[Preset],
    options: &TransferOptions,
) -> anyhow::Result<TransferResult> {
    if source.space() != target.space() {
        bail!("the two faces belong to different models");
    }
    if options.factors.is_empty() {
        bail!("choose at least one factor to transfer");
    }
    if !options.weight.is_finite() {
        bail!("the transfer weight must be a finite number");
    }
    let mut codes = target.clone();
    let mut applied = Vec::new();
    let mut skipped_locked = Vec::new();
    for name in &options.factors {
        let index = codes.space().index_of(name)?;
        if target_locked.contains(name) {
            skipped_locked.push(name.clone());
            continue;
        }
        match options.mode {
            TransferMode::Replace => codes.replace_factor(name, source)?,
            TransferMode::Add => {
                let prior = &codes.space().factors()[index];
                let reference: &[f32] = match options.reference {
                    AddReference::NeutralPreset => presets
                        .iter()
                        .find(|p| p.factor == *name && p.name == "neutral")
                        .filter(|p| p.code.len() == prior.dim())
                        .map_or(prior.mean.as_slice(), |p| p.code.as_slice()),
                    AddReference::PriorMean => prior.mean.as_slice(),
                };
                let s = source.factor(name)?;
                let t = codes.factor(name)?;
                let new: Vec<f32> = t
                    .iter()
                    .zip(s)
                    .zip(reference)
                    .map(|((&t, &s), &r)| t + options.weight * (s - r))
                    .collect();
                codes
                    .set_factor(name, &new)
                    .with_context(|| format!("adding {name} gives an invalid code"))?;
            }
        }
        applied.push(name.clone());
    }
    Ok(TransferResult {
        codes,
        applied,
        skipped_locked,
    })
}
