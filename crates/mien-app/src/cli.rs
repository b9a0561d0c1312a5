//! Command line of the `mien` binary: the window flags, and the headless subcommands.
//!
//! `mien [PATH] [--units auto|m|cm|mm] [--preset NAME[:INTENSITY]] [--screenshot OUT.png] [--size WxH]`
//! opens the editor. A first argument naming a subcommand runs it without a window
//! ([`ToolCommand`], run by [`run_tool`]):
//!
//! - `mien list BUNDLE`: factors (dim, prior) and presets by group;
//! - `mien generate BUNDLE [--codes FILE] [--preset NAME[:T]]... --out FACE.obj|.ply|.glb`;
//! - `mien bake BUNDLE [--codes FILE] [--groups G,...] [--intensity T] [--animation]
//!   --out RIG.glb|RIG.obj` (a blendshape rig through `mien-rig`);
//! - `mien random-codes BUNDLE [--seed N] [--sigma S] --out CODES.json` (docs/code-file.md).
//!
//! `BUNDLE` is a bundle folder, or the id of a bundle under `assets/models/`. Parsed by
//! hand (no clap): the grammar is tiny and this keeps the binary lean. Errors are
//! `anyhow` chains with the file and field named; the binary exits 2 on a usage error
//! and 1 on a failure.

use std::ffi::OsString;
use std::path::PathBuf;

use anyhow::{Context as _, anyhow, bail};

use crate::editor::document::UnitSetting;

/// The usage text printed by `--help`.
pub const USAGE: &str = "\
mien — editor for learned 3D face models

USAGE:
    mien [PATH] [OPTIONS]

ARGS:
    PATH                  mesh to open (OBJ, PLY, GLB or GLTF) or a session (*.mien.json);
                          without it the default face model (assets/models/ict-mae) is shown

OPTIONS:
    --units <UNIT>        length unit of the file: auto (default), m, cm or mm
    --preset <NAME[:T]>   apply a preset of the default model at intensity T (default 1),
                          e.g. happiness:0.8
    --screenshot <OUT>    open the window, wait for the mesh to draw, save the window as PNG and exit
    --size <WxH>          window size in logical pixels, e.g. 1280x800
    -h, --help            print this help
    -V, --version         print the version

SUBCOMMANDS (no window; `mien help <SUBCOMMAND>` for details):
    list <BUNDLE>                           factors (dims, prior) and presets by group
    generate <BUNDLE> --out <FACE>          decode a face (--codes FILE, --preset NAME[:T]) to OBJ, PLY or GLB
    bake <BUNDLE> --out <RIG>               bake a blendshape rig (one morph target per preset) to GLB or OBJ
    random-codes <BUNDLE> --out <FILE>      write a code file sampled from the prior (--seed N, --sigma S)
    BUNDLE is a model bundle folder or the id of one under assets/models/ (e.g. ict-mae).

ENVIRONMENT:
    MIEN_DEFAULT_MODEL    model bundle folder to open instead of assets/models/ict-mae
    ORT_DYLIB_PATH        ONNX Runtime library to load (default: third_party/onnxruntime/lib)
";

/// A window size in logical pixels, as given by `--size WxH`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowSize {
    pub width: u32,
    pub height: u32,
}

impl Default for WindowSize {
    fn default() -> Self {
        Self {
            width: 1440,
            height: 900,
        }
    }
}

impl std::str::FromStr for WindowSize {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (w, h) = s
            .split_once(['x', 'X', '×'])
            .ok_or_else(|| anyhow!("expected WIDTHxHEIGHT, e.g. 1280x800, got {s:?}"))?;
        let width: u32 = w
            .trim()
            .parse()
            .with_context(|| format!("invalid width {w:?} in --size {s:?}"))?;
        let height: u32 = h
            .trim()
            .parse()
            .with_context(|| format!("invalid height {h:?} in --size {s:?}"))?;
        if !(64..=16384).contains(&width) || !(64..=16384).contains(&height) {
            bail!("--size {s}: width and height must be between 64 and 16384");
        }
        Ok(Self { width, height })
    }
}

/// Everything the command line can configure for a run of the app.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CliOptions {
    /// Mesh to open at start; `None` shows the default face.
    pub path: Option<PathBuf>,
    /// Length unit used to interpret the file(s).
    pub units: UnitSetting,
    /// When set: capture the window to this PNG once the mesh has drawn, then exit.
    pub screenshot: Option<PathBuf>,
    /// Initial window size; `None` uses [`WindowSize::default`].
    pub size: Option<WindowSize>,
    /// A model preset to apply once the default model is open.
    pub preset: Option<PresetArg>,
}

/// `--preset NAME[:INTENSITY]`.
#[derive(Debug, Clone, PartialEq)]
pub struct PresetArg {
    pub name: String,
    pub intensity: f32,
}

impl std::str::FromStr for PresetArg {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (name, intensity) = match s.split_once(':') {
            Some((n, t)) => {
                let t: f32 = t
                    .trim()
                    .parse()
                    .with_context(|| format!("invalid intensity {t:?} in --preset {s:?}"))?;
                (n, t)
            }
            None => (s, 1.0),
        };
        let name = name.trim();
        if name.is_empty() {
            bail!("--preset needs a preset name, e.g. happiness or happiness:0.8");
        }
        if !intensity.is_finite() || intensity.abs() > 10.0 {
            bail!("--preset {s}: the intensity must be a number between -10 and 10");
        }
        Ok(Self {
            name: name.to_owned(),
            intensity,
        })
    }
}

/// What the command line asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum CliAction {
    Run(CliOptions),
    PrintHelp,
    PrintVersion,
    /// A headless subcommand (see [`run_tool`]).
    Tool(ToolCommand),
    /// `mien help SUBCOMMAND` / `mien SUBCOMMAND --help`: print that subcommand's usage.
    PrintToolHelp(&'static str),
}

/// Parses the arguments after the program name.
pub fn parse_args<I, S>(args: I) -> anyhow::Result<CliAction>
where
    I: IntoIterator<Item = S>,
    S: Into<OsString>,
{
    let mut options = CliOptions::default();
    let mut args = args.into_iter().map(Into::into).peekable();
    if let Some(first) = args.peek().map(|a| a.to_string_lossy().into_owned()) {
        if first == "help" {
            args.next();
            return Ok(match args.next() {
                None => CliAction::PrintHelp,
                Some(name) => {
                    let name = name.to_string_lossy().into_owned();
                    CliAction::PrintToolHelp(tool_usage(&name).ok_or_else(|| {
                        anyhow!("unknown subcommand {name:?}; expected one of {SUBCOMMANDS:?}")
                    })?)
                }
            });
        }
        if let Some(usage) = tool_usage(&first) {
            args.next();
            let rest: Vec<String> = args.map(|a| a.to_string_lossy().into_owned()).collect();
            if rest.iter().any(|a| a == "-h" || a == "--help") {
                return Ok(CliAction::PrintToolHelp(usage));
            }
            return parse_tool(&first, rest)
                .map(CliAction::Tool)
                .with_context(|| format!("mien {first}"));
        }
    }
    let mut only_positional = false;

    while let Some(arg) = args.next() {
        let text = arg.to_string_lossy().into_owned();
        if only_positional || !text.starts_with('-') || text == "-" {
            set_path(&mut options, PathBuf::from(arg))?;
            continue;
        }
        // Accept both `--flag value` and `--flag=value`.
        let (flag, inline_value) = match text.split_once('=') {
            Some((f, v)) if f.starts_with("--") => (f.to_owned(), Some(v.to_owned())),
            _ => (text.clone(), None),
        };
        let mut value = |name: &str| -> anyhow::Result<OsString> {
            match &inline_value {
                Some(v) => Ok(OsString::from(v)),
                None => args
                    .next()
                    .ok_or_else(|| anyhow!("{name} needs a value (see --help)")),
            }
        };
        match flag.as_str() {
            "--" => only_positional = true,
            "-h" | "--help" => return Ok(CliAction::PrintHelp),
            "-V" | "--version" => return Ok(CliAction::PrintVersion),
            "--units" => {
                let v = value("--units")?;
                let v = v.to_string_lossy();
                options.units = UnitSetting::parse(&v).ok_or_else(|| {
                    anyhow!("--units: unknown unit {v:?}; expected auto, m, cm or mm")
                })?;
            }
            "--screenshot" => options.screenshot = Some(PathBuf::from(value("--screenshot")?)),
            "--preset" => {
                let v = value("--preset")?;
                options.preset = Some(v.to_string_lossy().parse()?);
            }
            "--size" => {
                let v = value("--size")?;
                options.size = Some(v.to_string_lossy().parse()?);
            }
            _ => bail!("unknown option {text:?} (see --help)"),
        }
    }
    Ok(CliAction::Run(options))
}

fn set_path(options: &mut CliOptions, path: PathBuf) -> anyhow::Result<()> {
    if let Some(existing) = &options.path {
        bail!(
            "only one mesh path can be given (got {} and {})",
            existing.display(),
            path.display()
        );
    }
    options.path = Some(path);
    Ok(())
}

// ------------------------------------------------------------------------------------
// Headless subcommands

/// The names of the subcommands.
pub const SUBCOMMANDS: [&str; 4] = ["list", "generate", "bake", "random-codes"];

const LIST_USAGE: &str = "\
mien list <BUNDLE>

Prints the model's factors (dimension, prior mean and standard deviation range) and its
presets by group. BUNDLE is a bundle folder or the id of one under assets/models/.
";

const GENERATE_USAGE: &str = "\
mien generate <BUNDLE> [--codes FILE.json] [--preset NAME[:T]]... --out FACE.obj|FACE.ply|FACE.glb

Decodes one face and writes it (mm for OBJ/PLY, metres for GLB as glTF requires).
    --codes FILE      code file (docs/code-file.md); default: the prior mean
    --preset NAME[:T] then set the preset's factor to mean + T (preset - mean), T default 1;
                      repeatable (e.g. an emotion and a viseme of a model with both factors)
    --out FILE        output mesh; the extension chooses the format
";

const BAKE_USAGE: &str = "\
mien bake <BUNDLE> [--codes FILE.json] [--groups G1,G2] [--intensity T] [--animation] --out RIG.glb|RIG.obj

Bakes a blendshape rig for the identity of the codes: the base face at the neutral
expression and one morph target per preset (named like the preset).
    --codes FILE      code file (docs/code-file.md); default: the prior mean
    --groups G1,G2    preset groups to bake, e.g. emotion,viseme,arkit; default: all but identity
    --intensity T     preset intensity of every target (default 1)
    --animation       add a weight animation that plays each target in turn (GLB)
    --out FILE        RIG.glb: one GLB with morph targets named through mesh.extras.targetNames;
                      RIG.obj: the base face plus one RIG_<target>.obj per target
";

const RANDOM_CODES_USAGE: &str = "\
mien random-codes <BUNDLE> [--seed N] [--sigma S] --out CODES.json

Writes a code file (docs/code-file.md) sampled from the model's prior.
    --seed N          seed of the generator (default 0); the same seed gives the same codes
    --sigma S         multiplies the prior standard deviation (default 1); samples are
                      truncated at 3 standard deviations
    --out FILE        the code file to write
";

/// The usage text of subcommand `name`.
pub fn tool_usage(name: &str) -> Option<&'static str> {
    match name {
        "list" => Some(LIST_USAGE),
        "generate" => Some(GENERATE_USAGE),
        "bake" => Some(BAKE_USAGE),
        "random-codes" => Some(RANDOM_CODES_USAGE),
        _ => None,
    }
}

/// A headless subcommand and its arguments.
#[derive(Debug, Clone, PartialEq)]
pub enum ToolCommand {
    List {
        bundle: PathBuf,
    },
    Generate {
        bundle: PathBuf,
        codes: Option<PathBuf>,
        presets: Vec<PresetArg>,
        out: PathBuf,
    },
    Bake {
        bundle: PathBuf,
        codes: Option<PathBuf>,
        /// Empty: every group but identity.
        groups: Vec<String>,
        intensity: f32,
        animation: bool,
        out: PathBuf,
    },
    RandomCodes {
        bundle: PathBuf,
        seed: u64,
        sigma: f32,
        out: PathBuf,
    },
}

/// Output formats of `generate` and `bake`, from the extension of `--out`.
fn extension(path: &std::path::Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

fn parse_tool(name: &str, args: Vec<String>) -> anyhow::Result<ToolCommand> {
    let mut bundle: Option<PathBuf> = None;
    let mut codes = None;
    let mut presets = Vec::new();
    let mut out: Option<PathBuf> = None;
    let mut groups = Vec::new();
    let mut intensity = 1.0_f32;
    let mut animation = false;
    let mut seed = 0_u64;
    let mut sigma = 1.0_f32;
    let mut args = args.into_iter();
    let mut only_positional = false;
    while let Some(arg) = args.next() {
        if only_positional || !arg.starts_with("--") {
            if let Some(b) = &bundle {
                bail!(
                    "unexpected argument {arg:?} (the bundle is already {})",
                    b.display()
                );
            }
            bundle = Some(PathBuf::from(arg));
            continue;
        }
        let (flag, inline) = match arg.split_once('=') {
            Some((f, v)) => (f.to_owned(), Some(v.to_owned())),
            None => (arg.clone(), None),
        };
        let allowed: &[&str] = match name {
            "list" => &[],
            "generate" => &["--codes", "--preset", "--out"],
            "bake" => &["--codes", "--groups", "--intensity", "--animation", "--out"],
            _ => &["--seed", "--sigma", "--out"],
        };
        if flag == "--" {
            only_positional = true;
            continue;
        }
        if !allowed.contains(&flag.as_str()) {
            bail!(
                "unknown option {flag:?} (see `mien help {name}`; options: {})",
                if allowed.is_empty() {
                    "none".to_owned()
                } else {
                    allowed.join(" ")
                }
            );
        }
        if flag == "--animation" {
            if inline.is_some() {
                bail!("--animation takes no value");
            }
            animation = true;
            continue;
        }
        let value = match inline {
            Some(v) => v,
            None => args
                .next()
                .ok_or_else(|| anyhow!("{flag} needs a value (see `mien help {name}`)"))?,
        };
        match flag.as_str() {
            "--codes" => codes = Some(PathBuf::from(value)),
            "--preset" => presets.push(value.parse()?),
            "--out" => out = Some(PathBuf::from(value)),
            "--groups" => {
                groups = value
                    .split(',')
                    .map(str::trim)
                    .filter(|g| !g.is_empty())
                    .map(str::to_owned)
                    .collect();
                if groups.is_empty() {
                    bail!("--groups needs at least one group name, e.g. emotion,viseme");
                }
            }
            "--intensity" => {
                intensity = value
                    .trim()
                    .parse()
                    .with_context(|| format!("--intensity: {value:?} is not a number"))?;
                if !intensity.is_finite() || intensity.abs() > 10.0 {
                    bail!("--intensity must be a number between -10 and 10, got {value}");
                }
            }
            "--seed" => {
                seed = value
                    .trim()
                    .parse()
                    .with_context(|| format!("--seed: {value:?} is not a non-negative integer"))?;
            }
            "--sigma" => {
                sigma = value
                    .trim()
                    .parse()
                    .with_context(|| format!("--sigma: {value:?} is not a number"))?;
                if !(sigma.is_finite() && sigma >= 0.0) {
                    bail!("--sigma must be a non-negative number, got {value}");
                }
            }
            _ => bail!("unknown option {flag:?}"),
        }
    }
    let bundle = bundle.ok_or_else(|| {
        anyhow!(
            "missing the model bundle (a folder, or an id such as ict-mae); see `mien help {name}`"
        )
    })?;
    let need_out = |out: Option<PathBuf>, formats: &[&str]| -> anyhow::Result<PathBuf> {
        let out = out.ok_or_else(|| {
            anyhow!(
                "missing --out FILE (.{}); see `mien help {name}`",
                formats.join(", .")
            )
        })?;
        let ext = extension(&out);
        if !formats.contains(&ext.as_str()) {
            bail!(
                "--out {}: unsupported file type {:?}; expected .{}",
                out.display(),
                ext,
                formats.join(", .")
            );
        }
        Ok(out)
    };
    Ok(match name {
        "list" => ToolCommand::List { bundle },
        "generate" => ToolCommand::Generate {
            bundle,
            codes,
            presets,
            out: need_out(out, &["obj", "ply", "glb"])?,
        },
        "bake" => ToolCommand::Bake {
            bundle,
            codes,
            groups,
            intensity,
            animation,
            out: need_out(out, &["glb", "obj"])?,
        },
        _ => ToolCommand::RandomCodes {
            bundle,
            seed,
            sigma,
            out: need_out(out, &["json"])?,
        },
    })
}

/// Finds the bundle folder for `arg`: the folder itself, or, for a bare name that is not
/// a folder, `assets/models/<name>` in or above the current directory, the executable's
/// folder or the source tree. A name found nowhere is returned as is (opening it then
/// says that the folder does not exist).
pub fn resolve_bundle(arg: &std::path::Path) -> PathBuf {
    if arg.is_dir() || arg.components().count() != 1 {
        return arg.to_path_buf();
    }
    let roots = [
        std::env::current_dir().ok(),
        std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(std::path::Path::to_path_buf)),
        Some(PathBuf::from(env!("CARGO_MANIFEST_DIR"))),
    ];
    roots
        .iter()
        .flatten()
        .flat_map(|r| r.ancestors().map(|d| d.join("assets/models").join(arg)))
        .find(|d| d.join("manifest.json").is_file())
        .unwrap_or_else(|| arg.to_path_buf())
}

/// Opens the bundle for listing only (no ONNX Runtime; every file still checked).
fn open_for_listing(dir: &std::path::Path) -> anyhow::Result<mien_model::Bundle> {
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
fn open_for_decoding(dir: &std::path::Path) -> anyhow::Result<mien_model::Bundle> {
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
    path: Option<&std::path::Path>,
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

fn list(dir: &std::path::Path, out: &mut dyn std::io::Write) -> anyhow::Result<()> {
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
    dir: &std::path::Path,
    codes_path: Option<&std::path::Path>,
    presets: &[PresetArg],
    path: &std::path::Path,
    out: &mut dyn std::io::Write,
) -> anyhow::Result<()> {
    let mut bundle = open_for_decoding(dir)?;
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
    dir: &std::path::Path,
    codes_path: Option<&std::path::Path>,
    options: &mien_rig::BakeOptions,
    path: &std::path::Path,
    out: &mut dyn std::io::Write,
) -> anyhow::Result<()> {
    let mut bundle = open_for_decoding(dir)?;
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
