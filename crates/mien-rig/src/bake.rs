//! Baking: from a model and its current codes to a base face and one morph target per
//! preset.
//!
//! Objective: a linear rig `x(w) = base + Σ_k w_k · delta_k` whose targets reproduce the
//! model exactly at `w = e_k`: `base + delta_k = decode(c_k)` where `c_k` is the base
//! code with preset `k`'s factor set to `mean + intensity · (preset − mean)` (the editor's
//! preset rule, docs/bundle-format.md). For a decoder linear in that factor (the
//! multilinear autoencoder with the identity fixed) mixtures of targets of one factor are
//! exact too; for a non-linear one (a GAN) they are a first-order approximation.
//!
//! The base code: the factors set by the baked presets (except presets of group
//! `"identity"`) are put at their neutral — the preset named in
//! [`BakeOptions::neutral_presets`] for that factor (`"neutral"`, `"sil"`) or else the
//! prior mean — and every other factor keeps the caller's value (the current identity,
//! noise, ...). Neutral presets are not baked as targets (their delta would be zero)
//! unless [`BakeOptions::include_neutral_presets`].
//!
//! Shapes: `n` vertices in template order; positions and deltas in mm (`Vec3`); normals
//! are area-weighted unit vertex normals ([`mien_mesh::compute_vertex_normals`]) and
//! normal deltas are `normal(target) − normal(base)`. The base mesh keeps the template's
//! triangles and UVs and gets MikkTSpace tangents where it has UVs.

use glam::Vec3;
use mien_gltf::WeightAnimation;
use mien_mesh::TriangleMesh;
use mien_model::{Bundle, Codes, Preset};

use crate::{AnimationOptions, RigError, preset_animation};

/// What [`bake_rig`] bakes; `Default` bakes every expression-like preset at full strength.
#[derive(Debug, Clone, PartialEq)]
pub struct BakeOptions {
    /// Preset groups to bake, in this order (`"emotion"`, `"viseme"`, `"arkit"`, ...).
    /// Empty (the default) means every group of the bundle except `"identity"`, in
    /// manifest order.
    pub groups: Vec<String>,
    /// Preset intensity `t` of every target (`code = mean + t (preset − mean)`), default 1.
    pub intensity: f32,
    /// A weight animation with one key per target (see [`preset_animation`]); default none.
    pub animation: Option<AnimationOptions>,
    /// Names of the presets that define a factor's neutral, in order of preference
    /// (matched case-insensitively against presets of that factor). Default
    /// `["neutral", "sil", "viseme_sil"]`.
    pub neutral_presets: Vec<String>,
    /// Also bake the neutral presets as (all-zero) targets. Default false.
    pub include_neutral_presets: bool,
}

impl Default for BakeOptions {
    fn default() -> Self {
        BakeOptions {
            groups: Vec::new(),
            intensity: 1.0,
            animation: None,
            neutral_presets: vec!["neutral".into(), "sil".into(), "viseme_sil".into()],
            include_neutral_presets: false,
        }
    }
}

/// One morph target: the deltas from the base face of one preset.
#[derive(Debug, Clone, PartialEq)]
pub struct BakedTarget {
    /// The preset's name (the shape-key name in Blender).
    pub name: String,
    /// The preset's group (`"emotion"`, `"viseme"`, ...).
    pub group: String,
    /// The factor the preset sets.
    pub factor: String,
    /// `n` position deltas, mm.
    pub position_deltas: Vec<Vec3>,
    /// `n` vertex-normal deltas (unit-vector components).
    pub normal_deltas: Vec<Vec3>,
    /// Largest `|position delta|`, mm.
    pub max_delta_mm: f32,
}

/// How the neutral of one factor of the base was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct NeutralChoice {
    pub factor: String,
    /// The preset used, or `None` for the prior mean.
    pub preset: Option<String>,
}

/// A baked rig: the base face and its targets.
#[derive(Debug, Clone)]
pub struct BakedRig {
    /// The bundle id (`manifest.json` `id`).
    pub model: String,
    /// The base face: positions (mm), triangles, UVs, normals, tangents (when the
    /// template has UVs).
    pub base: TriangleMesh,
    /// The codes the base was decoded from.
    pub base_codes: Codes,
    /// How each neutralised factor of the base was chosen.
    pub neutrals: Vec<NeutralChoice>,
    /// The targets, in bake order (groups in order, presets in manifest order).
    pub targets: Vec<BakedTarget>,
    /// Largest displacement of any target, mm.
    pub max_delta_mm: f32,
    /// The weight animation, when [`BakeOptions::animation`] asked for one.
    pub animation: Option<WeightAnimation>,
    /// Non-fatal problems (e.g. tangents could not be computed).
    pub warnings: Vec<String>,
}

impl BakedRig {
    /// The target called `name`.
    pub fn target(&self, name: &str) -> Option<&BakedTarget> {
        self.targets.iter().find(|t| t.name == name)
    }

    /// Absolute positions (mm) of target `index` fully applied: `base + delta`.
    pub fn target_positions(&self, index: usize) -> Option<Vec<Vec3>> {
        let t = self.targets.get(index)?;
        Some(
            self.base
                .positions
                .iter()
                .zip(&t.position_deltas)
                .map(|(&b, &d)| b + d)
                .collect(),
        )
    }
}

/// The presets [`bake_rig`] turns into targets, in order, for `presets` (a manifest's).
pub fn selected_presets(
    presets: &[Preset],
    options: &BakeOptions,
) -> Result<Vec<Preset>, RigError> {
    let mut known: Vec<&str> = Vec::new();
    for p in presets {
        if !known.contains(&p.group.as_str()) {
            known.push(&p.group);
        }
    }
    let groups: Vec<&str> = if options.groups.is_empty() {
        known.iter().copied().filter(|g| *g != "identity").collect()
    } else {
        let mut groups = Vec::new();
        for g in &options.groups {
            let g = g.trim();
            if !known.contains(&g) {
                return Err(RigError::UnknownGroup {
                    group: g.to_owned(),
                    known: known.join(", "),
                });
            }
            if !groups.contains(&g) {
                groups.push(g);
            }
        }
        groups
    };
    let out: Vec<Preset> = groups
        .iter()
        .flat_map(|g| presets.iter().filter(move |p| p.group == *g))
        .filter(|p| options.include_neutral_presets || !is_neutral(p, options))
        .cloned()
        .collect();
    if out.is_empty() {
        return Err(RigError::NoPresets {
            groups: if groups.is_empty() {
                "(none)".into()
            } else {
                groups.join(", ")
            },
            known: if known.is_empty() {
                "(the model has no presets)".into()
            } else {
                known.join(", ")
            },
        });
    }
    Ok(out)
}

fn is_neutral(p: &Preset, options: &BakeOptions) -> bool {
    options
        .neutral_presets
        .iter()
        .any(|n| n.eq_ignore_ascii_case(&p.name))
}

/// Bakes the rig of `codes` with `model` (see the module doc). `codes` must belong to
/// the model's code space.
pub fn bake_rig(
    model: &mut Bundle,
    codes: &Codes,
    options: &BakeOptions,
) -> Result<BakedRig, RigError> {
    if !options.intensity.is_finite() {
        return Err(RigError::Options(format!(
            "the intensity must be a finite number, got {}",
            options.intensity
        )));
    }
    let space = model.code_space().clone();
    if **codes.space() != *space {
        return Err(RigError::CodesMismatch(format!(
            "the codes have factors [{}], model {:?} has [{}]",
            describe(codes.space().factors()),
            model.manifest().id,
            describe(space.factors())
        )));
    }
    let presets = selected_presets(model.presets(), options)?;

    // The base code: neutralise every factor an expression-like target sets.
    let mut base_codes = codes.clone();
    let mut neutrals: Vec<NeutralChoice> = Vec::new();
    for p in presets.iter().filter(|p| p.group != "identity") {
        if neutrals.iter().any(|n| n.factor == p.factor) {
            continue;
        }
        let neutral = options.neutral_presets.iter().find_map(|name| {
            model
                .presets()
                .iter()
                .find(|q| q.factor == p.factor && q.name.eq_ignore_ascii_case(name))
        });
        match neutral {
            Some(q) => base_codes.apply_preset(q, 1.0)?,
            None => {
                let i = space.index_of(&p.factor)?;
                base_codes.set_factor(&p.factor, &space.factors()[i].mean)?;
            }
        }
        neutrals.push(NeutralChoice {
            factor: p.factor.clone(),
            preset: neutral.map(|q| q.name.clone()),
        });
    }

    let n = model.vertex_count();
    let mut buffer = vec![0.0_f32; 3 * n];
    let mut base = model.template().clone();
    decode_positions(model, &base_codes, &mut buffer, "the base face")?;
    base.positions = to_vec3(&buffer);
    let mut base_normals = vec![Vec3::ZERO; n];
    mien_mesh::compute_vertex_normals(&base.positions, &base.triangles, &mut base_normals)?;
    base.normals = Some(base_normals.clone());
    let mut warnings = Vec::new();
    base.tangents = None;
    if let Some(uvs) = &base.uvs {
        match mien_mesh::compute_tangents(&base.positions, &base_normals, uvs, &base.triangles) {
            Ok(t) => base.tangents = Some(t),
            Err(e) => warnings.push(format!("tangents of the base face were not computed: {e}")),
        }
    }

    let mut targets = Vec::with_capacity(presets.len());
    let mut positions = vec![Vec3::ZERO; n];
    let mut normals = vec![Vec3::ZERO; n];
    let mut max_delta_mm = 0.0_f32;
    for p in &presets {
        let mut c = base_codes.clone();
        c.apply_preset(p, options.intensity)?;
        decode_positions(model, &c, &mut buffer, &format!("preset {:?}", p.name))?;
        for (dst, xyz) in positions.iter_mut().zip(buffer.chunks_exact(3)) {
            *dst = Vec3::new(xyz[0], xyz[1], xyz[2]);
        }
        mien_mesh::compute_vertex_normals(&positions, &base.triangles, &mut normals)?;
        let position_deltas: Vec<Vec3> = positions
            .iter()
            .zip(&base.positions)
            .map(|(&x, &b)| x - b)
            .collect();
        let normal_deltas = normals
            .iter()
            .zip(&base_normals)
            .map(|(&x, &b)| x - b)
            .collect();
        let max = position_deltas
            .iter()
            .map(|d| d.length())
            .fold(0.0_f32, f32::max);
        max_delta_mm = max_delta_mm.max(max);
        targets.push(BakedTarget {
            name: p.name.clone(),
            group: p.group.clone(),
            factor: p.factor.clone(),
            position_deltas,
            normal_deltas,
            max_delta_mm: max,
        });
    }
    let animation = options
        .animation
        .as_ref()
        .map(|a| preset_animation(targets.len(), a))
        .transpose()?;

    Ok(BakedRig {
        model: model.manifest().id.clone(),
        base,
        base_codes,
        neutrals,
        targets,
        max_delta_mm,
        animation,
        warnings,
    })
}

fn describe(factors: &[mien_model::FactorPrior]) -> String {
    factors
        .iter()
        .map(|f| format!("{} {}", f.name, f.dim()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Decodes into `buffer` and refuses non-finite output.
fn decode_positions(
    model: &mut Bundle,
    codes: &Codes,
    buffer: &mut [f32],
    what: &str,
) -> Result<(), RigError> {
    model.decode_into(codes, buffer)?;
    if let Some(k) = buffer.iter().position(|v| !v.is_finite()) {
        return Err(RigError::NonFiniteOutput {
            what: what.to_owned(),
            vertex: k / 3,
        });
    }
    Ok(())
}

fn to_vec3(buffer: &[f32]) -> Vec<Vec3> {
    buffer
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn preset(name: &str, group: &str, factor: &str) -> Preset {
        Preset {
            name: name.into(),
            group: group.into(),
            factor: factor.into(),
            code: vec![0.0],
            description: String::new(),
        }
    }

    fn presets() -> Vec<Preset> {
        vec![
            preset("neutral", "emotion", "expression"),
            preset("happiness", "emotion", "expression"),
            preset("sil", "viseme", "viseme"),
            preset("PP", "viseme", "viseme"),
            preset("jawOpen", "arkit", "expression"),
            preset("generic", "identity", "identity"),
        ]
    }

    fn names(p: &[Preset]) -> Vec<&str> {
        p.iter().map(|p| p.name.as_str()).collect()
    }

    #[test]
    fn default_selects_every_group_but_identity_without_neutrals() {
        let p = selected_presets(&presets(), &BakeOptions::default()).unwrap();
        assert_eq!(names(&p), ["happiness", "PP", "jawOpen"]);
        let with = BakeOptions {
            include_neutral_presets: true,
            ..Default::default()
        };
        let p = selected_presets(&presets(), &with).unwrap();
        assert_eq!(names(&p), ["neutral", "happiness", "sil", "PP", "jawOpen"]);
    }

    #[test]
    fn groups_in_the_asked_order_and_unknown_groups_refused() {
        let o = BakeOptions {
            groups: vec!["arkit".into(), "emotion".into(), "arkit".into()],
            ..Default::default()
        };
        let p = selected_presets(&presets(), &o).unwrap();
        assert_eq!(names(&p), ["jawOpen", "happiness"]);
        let o = BakeOptions {
            groups: vec!["visemes".into()],
            ..Default::default()
        };
        let e = selected_presets(&presets(), &o).unwrap_err();
        assert!(
            matches!(&e, RigError::UnknownGroup { group, .. } if group == "visemes"),
            "{e}"
        );
        assert!(
            e.to_string().contains("emotion, viseme, arkit, identity"),
            "{e}"
        );
        let e = selected_presets(&[], &BakeOptions::default()).unwrap_err();
        assert!(matches!(e, RigError::NoPresets { .. }), "{e}");
    }
}
