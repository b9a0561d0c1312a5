//! Running the headless subcommands of [`super::ToolCommand`]: `list`, `generate`,
//! `bake` and `random-codes` (`register` is in [`super::register`], `normals` in
//! [`super::normals`]), each writing its file and a one-line report to `out`.
//! Bundles are opened without ONNX Runtime where nothing is decoded (`list`), else with
//! it when it loads and the native decoder otherwise.
//!
//! Must not depend on egui or the window: it runs without a display.

use std::path::Path;

use anyhow::{Context as _, bail};

use super::{PresetArg, ToolCommand, UsageError, check_preset_names, extension};
use crate::model::bundles::resolve_bundle;

/// Opens the bundle for listing only (no ONNX Runtime; every file still checked).
fn open_for_listing(dir: &Path) -> anyhow::Result<mien_model::Bundle> {
    let options = mien_model::BundleOptions {
        onnx_runtime: false,
        load_encoder: false,
        load_native: false,
        ..Default::default()
    };
    mien_model::Bundle::open_with(dir, &options)
        .with_context(|| format!("could not open the model bundle {}", dir.display()))
}

/// Opens the bundle for decoding: ONNX Runtime when it loads, else the native decoder.
fn open_for_decoding(dir: &Path) -> anyhow::Result<mien_model::Bundle> {
    let ort = mien_model::init_onnx_runtime();
    let options = mien_model::BundleOptions {
        onnx_runtime: ort.is_ok(),
        load_encoder: false,
        ..Default::default()
    };
    let bundle = mien_model::Bundle::open_with(dir, &options)
        .with_context(|| format!("could not open the model bundle {}", dir.display()))?;
    if let Err(e) = ort
        && bundle.native().is_none()
    {
        bail!(
            "model {} needs ONNX Runtime (it has no native decoder): {e}",
            bundle.manifest().id
        );
    }
    Ok(bundle)
}

/// The codes of `--codes FILE` (validated against the bundle), or the prior mean.
fn read_codes(
    bundle: &mien_model::Bundle,
    path: Option<&Path>,
) -> anyhow::Result<mien_model::Codes> {
    match path {
        None => Ok(bundle.mean_codes()),
        Some(p) => mien_model::load_codes(p, &bundle.manifest().id, bundle.code_space())
            .map_err(anyhow::Error::from)
            .context("the code file cannot be used"),
    }
}

/// Runs a subcommand, writing its report to `out`.
pub fn run_tool(command: &ToolCommand, out: &mut dyn std::io::Write) -> anyhow::Result<()> {
    match command {
        ToolCommand::List { bundle } => list(&resolve_bundle(bundle), out),
        ToolCommand::Generate {
            bundle,
            codes,
            presets,
            out: path,
        } => generate(
            &resolve_bundle(bundle),
            codes.as_deref(),
            presets,
            path,
            out,
        ),
        ToolCommand::Bake {
            bundle,
            codes,
            groups,
            intensity,
            animation,
            out: path,
        } => {
            let options = mien_rig::BakeOptions {
                groups: groups.clone(),
                intensity: *intensity,
                animation: animation.then(mien_rig::AnimationOptions::default),
                ..Default::default()
            };
            bake(
                &resolve_bundle(bundle),
                codes.as_deref(),
                &options,
                path,
                out,
            )
        }
        ToolCommand::Register(cmd) => super::register::run(cmd, out),
        ToolCommand::Normals(cmd) => super::normals::run(cmd, out),
        ToolCommand::RandomCodes {
            bundle,
            seed,
            sigma,
            out: path,
        } => {
            let bundle = open_for_listing(&resolve_bundle(bundle))?;
            let codes = bundle.code_space().random(&mien_model::RandomOptions {
                seed: *seed,
                sigma_scale: *sigma,
                ..Default::default()
            });
            mien_model::save_codes(path, &bundle.manifest().id, &codes)?;
            writeln!(
                out,
                "wrote {} (model {}, seed {seed}, sigma {sigma})",
                path.display(),
                bundle.manifest().id
            )?;
            Ok(())
        }
    }
}

fn list(dir: &Path, out: &mut dyn std::io::Write) -> anyhow::Result<()> {
    let bundle = open_for_listing(dir)?;
    let m = bundle.manifest();
    writeln!(
        out,
        "model {} — {} (kind {}), {} vertices, {} triangles",
        m.id,
        if m.display_name.is_empty() {
            "no display name"
        } else {
            &m.display_name
        },
        if m.kind.is_empty() { "?" } else { &m.kind },
        m.template.vertex_count,
        bundle.template().triangle_count()
    )?;
    writeln!(out, "folder {}", dir.display())?;
    writeln!(out, "\nfactors ({}):", m.factors.len())?;
    let range = |v: &[f32]| {
        let (lo, hi) = v
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        format!("{lo:.3}..{hi:.3}")
    };
    for f in &m.factors {
        writeln!(
            out,
            "  {:<12} dim {:>4}   prior mean {}   std {}{}",
            f.name,
            f.dim,
            range(&f.prior.mean),
            range(&f.prior.std),
            if f.description.is_empty() {
                String::new()
            } else {
                format!("   {}", f.description)
            }
        )?;
    }
    let mut groups: Vec<&str> = Vec::new();
    for p in &m.presets {
        if !groups.contains(&p.group.as_str()) {
            groups.push(&p.group);
        }
    }
    writeln!(out, "\npresets ({}):", m.presets.len())?;
    for g in groups {
        let in_group: Vec<&mien_model::Preset> =
            m.presets.iter().filter(|p| p.group == g).collect();
        let mut factors: Vec<&str> = in_group.iter().map(|p| p.factor.as_str()).collect();
        factors.dedup();
        writeln!(
            out,
            "  {} ({}, factor {}):",
            if g.is_empty() { "(no group)" } else { g },
            in_group.len(),
            factors.join("/")
        )?;
        let names: Vec<&str> = in_group.iter().map(|p| p.name.as_str()).collect();
        for line in names.chunks(8) {
            writeln!(out, "    {}", line.join(", "))?;
        }
    }
    Ok(())
}

fn generate(
    dir: &Path,
    codes_path: Option<&Path>,
    presets: &[PresetArg],
    path: &Path,
    out: &mut dyn std::io::Write,
) -> anyhow::Result<()> {
    let mut bundle = open_for_decoding(dir)?;
    check_preset_names(bundle.manifest(), presets)?;
    let mut codes = read_codes(&bundle, codes_path)?;
    for p in presets {
        let preset = bundle
            .preset(&p.name)
            .context("--preset names no preset of this model")?
            .clone();
        codes
            .apply_preset(&preset, p.intensity)
            .with_context(|| format!("cannot apply preset {}", p.name))?;
    }
    let mut buffer = vec![0.0_f32; 3 * bundle.vertex_count()];
    bundle
        .decode_into(&codes, &mut buffer)
        .context("the model could not evaluate these codes")?;
    if let Some(k) = buffer.iter().position(|v| !v.is_finite()) {
        bail!(
            "the model produced a non-finite coordinate (vertex {}); nothing was written",
            k / 3
        );
    }
    let mut mesh = bundle.template().clone();
    mesh.positions = buffer
        .chunks_exact(3)
        .map(|c| glam::Vec3::new(c[0], c[1], c[2]))
        .collect();
    mesh.tangents = None;
    mesh.recompute_normals()
        .context("could not compute the normals of the face")?;
    match extension(path).as_str() {
        "obj" => mien_mesh::save_obj(path, &mesh, &Default::default())?,
        "ply" => mien_mesh::save_ply(path, &mesh, &Default::default())?,
        "glb" => {
            use mien_rig::mien_gltf::{GltfExport, GltfOptions, write_glb};
            write_glb(
                path,
                &GltfExport::new("mien_face", &mesh),
                &GltfOptions::default(),
            )
            .with_context(|| format!("{}: export failed", path.display()))?;
        }
        other => bail!("unsupported output type {other:?}"),
    }
    writeln!(
        out,
        "wrote {} ({} vertices, {} triangles; model {}, codes {}{})",
        path.display(),
        mesh.vertex_count(),
        mesh.triangle_count(),
        bundle.manifest().id,
        codes_path
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "prior mean".to_owned()),
        if presets.is_empty() {
            String::new()
        } else {
            format!(
                ", presets {}",
                presets
                    .iter()
                    .map(|p| format!("{}:{}", p.name, p.intensity))
                    .collect::<Vec<_>>()
                    .join(" ")
            )
        }
    )?;
    Ok(())
}

fn bake(
    dir: &Path,
    codes_path: Option<&Path>,
    options: &mien_rig::BakeOptions,
    path: &Path,
    out: &mut dyn std::io::Write,
) -> anyhow::Result<()> {
    let mut bundle = open_for_decoding(dir)?;
    if let Err(e @ mien_rig::RigError::UnknownGroup { .. }) =
        mien_rig::selected_presets(&bundle.manifest().presets, options)
    {
        return Err(UsageError(format!("--groups: {e}")).into());
    }
    let codes = read_codes(&bundle, codes_path)?;
    let rig = mien_rig::bake_rig(&mut bundle, &codes, options).context("could not bake the rig")?;
    for w in &rig.warnings {
        writeln!(out, "warning: {w}")?;
    }
    let written = match extension(path).as_str() {
        "glb" => {
            mien_rig::write_rig_glb(&rig, path, &mien_rig::RigGlbOptions::default())?;
            vec![path.to_path_buf()]
        }
        "obj" => mien_rig::write_rig_obj(
            &rig,
            path,
            &mien_rig::RigObjOptions {
                targets: true,
                ..Default::default()
            },
        )?,
        other => bail!("unsupported output type {other:?}"),
    };
    let mut groups: Vec<(String, usize)> = Vec::new();
    for t in &rig.targets {
        match groups.iter_mut().find(|(g, _)| *g == t.group) {
            Some((_, n)) => *n += 1,
            None => groups.push((t.group.clone(), 1)),
        }
    }
    let largest = rig
        .targets
        .iter()
        .max_by(|a, b| a.max_delta_mm.total_cmp(&b.max_delta_mm))
        .map(|t| {
            format!(
                ", largest displacement {:.1} mm ({})",
                t.max_delta_mm, t.name
            )
        })
        .unwrap_or_default();
    let neutral = rig
        .neutrals
        .iter()
        .map(|n| {
            format!(
                "{} = {}",
                n.factor,
                n.preset.as_deref().unwrap_or("prior mean")
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    writeln!(
        out,
        "baked {} targets ({}) for model {}; base: {}{largest}{}",
        rig.targets.len(),
        groups
            .iter()
            .map(|(g, n)| format!("{g} {n}"))
            .collect::<Vec<_>>()
            .join(", "),
        rig.model,
        if neutral.is_empty() {
            "the codes".to_owned()
        } else {
            neutral
        },
        if rig.animation.is_some() {
            ", with a weight animation"
        } else {
            ""
        }
    )?;
    if written.len() == 1 {
        writeln!(out, "wrote {}", path.display())?;
    } else {
        writeln!(
            out,
            "wrote {} and {} target OBJ files next to it",
            path.display(),
            written.len() - 1
        )?;
    }
    Ok(())
}
