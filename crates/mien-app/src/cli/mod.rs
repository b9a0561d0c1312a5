//! Command line of the `mien` binary: the window flags, and the headless subcommands,
//! parsed with `clap` (derive).
//!
//! `mien [PATH] [--units auto|m|cm|mm] [--preset NAME[:INTENSITY]] [--register] [--screenshot OUT.png] [--size WxH]`
//! opens the editor. A first argument naming a subcommand runs it without a window
//! ([`ToolCommand`], run by [`run_tool`]):
//!
//! - `mien list BUNDLE`: factors (dim, prior) and presets by group;
//! - `mien generate BUNDLE [--codes FILE] [--preset NAME[:T]]... --out FACE.obj|.ply|.glb`;
//! - `mien bake BUNDLE [--codes FILE] [--groups G,...] [--intensity T] [--animation]
//!   --out RIG.glb|RIG.obj` (a blendshape rig through `mien-rig`);
//! - `mien random-codes BUNDLE [--seed N] [--sigma S] --out CODES.json` (docs/code-file.md);
//! - `mien register INPUT... --out DIR [--bundle B] [--units U] [--sequence] [--method M]
//!   [--glb FILE] [--fps N] [--batch]` (scan registration through `mien-register`,
//!   docs/registration-format.md);
//! - `mien normals IMAGE... --out DIR [--uv] [--bundle B] [--model DIR]` (face normal maps
//!   from photos, with --uv the fitted face and its UV normal map, through
//!   `mien-photo`, docs/face-normals.md);
//! - `mien help [SUBCOMMAND]`, `mien SUBCOMMAND --help`, `mien --version`.
//!
//! `BUNDLE` is a bundle folder, or the id of a bundle under `assets/models/`
//! ([`resolve_bundle`]). A first word that is neither a subcommand nor an existing path
//! and has no file extension is an unknown subcommand (with clap's "did you mean"), not a
//! file to open.
//!
//! Errors are one line (an `anyhow` chain with the file and field named). The binary
//! exits 2 on a usage error — anything [`parse_args`] refuses, and a [`UsageError`] found
//! while running (a `--preset` or `--groups` name the bundle does not have) — and 1 on a
//! failure.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, anyhow, bail};
use clap::error::{ContextKind, ContextValue, ErrorKind};
use clap::{CommandFactory as _, Parser, Subcommand};

use crate::editor::document::UnitSetting;

pub(crate) mod normals;
pub(crate) mod register;
mod tools;

pub use normals::NormalsCommand;
pub use register::RegisterCommand;

/// A mistake in what the user typed that is only found once the bundle is open (a
/// preset or group name it does not have). The binary exits 2 for it, as for every
/// error of [`parse_args`].
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Whether `error` (or an error in its chain) is a [`UsageError`].
pub fn is_usage_error(error: &anyhow::Error) -> bool {
    error.chain().any(|e| e.is::<UsageError>())
}

const BUNDLE_HELP: &str =
    "Model bundle: a bundle folder, or the id of one under assets/models/ (e.g. ict-mae)";

const CODES_HELP: &str =
    "Code file to start from (JSON, docs/code-file.md) [default: the prior mean]";

const AFTER_HELP: &str = "\
Examples:
    mien                                          open the editor on the default face model
    mien scan.ply --units cm                      open a mesh whose file is in centimetres
    mien list ict-mae                             factors and presets of a model
    mien random-codes ict-mae --seed 7 --out face.json
    mien generate ict-mae --codes face.json --preset happiness:0.8 --out face.obj
    mien bake ict-mae --codes face.json --out rig.glb
    mien register scan.ply --out registered/       fit the face model to a raw scan
    mien register frames/ --out seq/ --glb seq.glb register a folder of frames as a sequence
    mien normals photo.jpg --out maps/            face normal map of a photo

Environment:
    MIEN_DEFAULT_MODEL    model bundle folder to open instead of assets/models/ict-mae
    MIEN_MEDIAPIPE_DIR    folder of the MediaPipe face models for `mien normals`
                          [default: third_party/mediapipe, from scripts/setup.sh]
    ORT_DYLIB_PATH        ONNX Runtime library to load [default: third_party/onnxruntime/lib,
                          searched next to and above the executable and the current folder]

Exit status: 0 success, 1 failure, 2 usage error.";

/// The window flags and the subcommands, as clap parses them.
#[derive(Debug, Parser)]
#[command(
    name = "mien",
    version,
    about = "mien — editor for learned 3D face models",
    long_about = "mien — editor for learned 3D face models.\n\n\
        Without a subcommand, opens the editor window on PATH (or on the default face \
        model). The subcommands work without a window.",
    override_usage = "mien [PATH] [--units UNIT] [--preset NAME[:T]] [--register] [--screenshot OUT.png] [--size WxH]\n       \
        mien <SUBCOMMAND> [ARGS]   (`mien help <SUBCOMMAND>` for its options)",
    after_help = AFTER_HELP,
    args_conflicts_with_subcommands = true,
    args_override_self = true,
    subcommand_value_name = "SUBCOMMAND",
    subcommand_help_heading = "Subcommands (no window)"
)]
struct Cli {
    /// Mesh to open (OBJ, PLY, GLB or glTF) or a session (*.mien.json) [default: the face
    /// model assets/models/ict-mae]
    #[arg(value_name = "PATH")]
    path: Option<PathBuf>,

    /// Length unit of the file: auto, m, cm or mm
    #[arg(long, value_name = "UNIT", value_parser = parse_units, allow_hyphen_values = true,
          default_value = "auto", hide_default_value = false)]
    units: UnitSetting,

    /// Apply a preset of the model at intensity T (default 1) once it opens, e.g.
    /// happiness:0.8 (`mien list ict-mae` lists the presets)
    #[arg(long, value_name = "NAME[:T]", allow_hyphen_values = true)]
    preset: Option<PresetArg>,

    /// Register PATH (a scan, or a folder of scan frames) into the model once it is open,
    /// as the Register tool's button does
    #[arg(long, requires = "path")]
    register: bool,

    /// Open the window, wait for the mesh to draw, save the window as PNG and exit
    #[arg(long, value_name = "OUT.png", allow_hyphen_values = true)]
    screenshot: Option<PathBuf>,

    /// Window size in logical pixels, e.g. 1280x800 [default: 1440x900]
    #[arg(long, value_name = "WxH", allow_hyphen_values = true)]
    size: Option<WindowSize>,

    #[command(subcommand)]
    tool: Option<Tool>,
}

/// The headless subcommands.
#[derive(Debug, Subcommand)]
enum Tool {
    /// Print the model's factors (dimension, prior range) and its presets by group
    #[command(
        args_override_self = true,
        long_about = "Prints the model's factors (dimension, prior mean and standard deviation \
            range) and its presets by group. Opens no ONNX Runtime; every file of the bundle \
            is still checked."
    )]
    List {
        #[arg(value_name = "BUNDLE", help = BUNDLE_HELP)]
        bundle: PathBuf,
    },

    /// Decode one face (from --codes and --preset) to OBJ, PLY or GLB
    #[command(
        args_override_self = true,
        override_usage = "mien generate <BUNDLE> [--codes FILE.json] [--preset NAME[:T]]... \
            --out FACE.obj|FACE.ply|FACE.glb",
        long_about = "Decodes one face and writes it: millimetres in OBJ and PLY, metres in GLB \
            (as glTF requires)."
    )]
    Generate {
        #[arg(value_name = "BUNDLE", help = BUNDLE_HELP)]
        bundle: PathBuf,
        #[arg(long, value_name = "FILE", help = CODES_HELP, allow_hyphen_values = true)]
        codes: Option<PathBuf>,
        /// Then set the preset's factor to mean + T (preset − mean), T default 1; repeatable
        /// (e.g. an emotion and a viseme of a model with both factors)
        #[arg(long = "preset", value_name = "NAME[:T]", allow_hyphen_values = true)]
        presets: Vec<PresetArg>,
        /// Output mesh: .obj, .ply or .glb (the extension chooses the format)
        #[arg(long, value_name = "FILE", allow_hyphen_values = true)]
        out: PathBuf,
    },

    /// Bake a blendshape rig (one morph target per preset) to GLB or OBJ
    #[command(
        args_override_self = true,
        override_usage = "mien bake <BUNDLE> [--codes FILE.json] [--groups G1,G2] [--intensity T] \
            [--animation] --out RIG.glb|RIG.obj",
        long_about = "Bakes a blendshape rig for the identity of the codes: the base face at the \
            neutral expression (the bundle's neutral/sil presets, else the prior mean) and one \
            morph target per preset of the chosen groups, named like the preset."
    )]
    Bake {
        #[arg(value_name = "BUNDLE", help = BUNDLE_HELP)]
        bundle: PathBuf,
        #[arg(long, value_name = "FILE", help = CODES_HELP, allow_hyphen_values = true)]
        codes: Option<PathBuf>,
        /// Preset groups to bake, comma-separated, e.g. emotion,viseme,arkit [default: every
        /// group but identity]
        #[arg(long, value_name = "G1,G2", value_parser = parse_groups, allow_hyphen_values = true)]
        groups: Option<GroupList>,
        /// Preset intensity of every target, between -10 and 10
        #[arg(long, value_name = "T", default_value = "1", value_parser = parse_intensity,
              allow_hyphen_values = true)]
        intensity: f32,
        /// Add a weight animation that plays each target in turn (GLB)
        #[arg(long)]
        animation: bool,
        /// RIG.glb: one GLB with morph targets named through mesh.extras.targetNames;
        /// RIG.obj: the base face plus one RIG_<target>.obj per target
        #[arg(long, value_name = "FILE", allow_hyphen_values = true)]
        out: PathBuf,
    },

    /// Write a code file sampled from the model's prior
    #[command(
        name = "random-codes",
        args_override_self = true,
        override_usage = "mien random-codes <BUNDLE> [--seed N] [--sigma S] --out CODES.json",
        long_about = "Writes a code file (docs/code-file.md) sampled from the model's prior, \
            truncated at 3 standard deviations."
    )]
    RandomCodes {
        #[arg(value_name = "BUNDLE", help = BUNDLE_HELP)]
        bundle: PathBuf,
        /// Seed of the generator; the same seed gives the same codes
        #[arg(long, value_name = "N", default_value = "0", value_parser = parse_seed,
              allow_hyphen_values = true)]
        seed: u64,
        /// Multiplies the prior standard deviation
        #[arg(long, value_name = "S", default_value = "1", value_parser = parse_sigma,
              allow_hyphen_values = true)]
        sigma: f32,
        /// The code file to write (.json)
        #[arg(long, value_name = "FILE", allow_hyphen_values = true)]
        out: PathBuf,
    },

    /// Register raw 3D scans or scan sequences into the face model (PLY per frame, result file)
    #[command(
        args_override_self = true,
        override_usage = "mien register <INPUT>... --out DIR [--bundle BUNDLE] [--units UNIT] \
            [--sequence] [--method METHOD] [--glb FILE.glb] [--fps N] [--batch]",
        long_about = "Fits the model's template to raw scans (thesis ch. 4): finds the face in \
            any orientation, initialises with the model's encoder, fits pose, identity and \
            expression and refines the surface. INPUT is a scan file (.ply, .obj, .glb, .gltf), \
            several scan files (each registered on its own, or one sequence with --sequence), \
            or a folder of frames (a sequence, frames in file-name order). Writes one binary \
            PLY per frame (template topology, in the scan's own frame, millimetres, named \
            like the input), registration.json and its sidecar registration.bin \
            (docs/registration-format.md), and with --glb the sequence as morph targets and \
            animations. Unreadable frames of a sequence are interpolated from their \
            neighbours; an unreadable single scan is an error."
    )]
    Register {
        /// Scan file(s), or a folder of frames (with --batch: a folder of such folders)
        #[arg(value_name = "INPUT", required = true, num_args = 1..)]
        inputs: Vec<PathBuf>,
        /// Output folder (created; with --batch one subfolder per sequence)
        #[arg(long, value_name = "DIR", allow_hyphen_values = true)]
        out: PathBuf,
        #[arg(long, value_name = "BUNDLE", help = BUNDLE_HELP, default_value = "ict-mae",
              allow_hyphen_values = true)]
        bundle: PathBuf,
        /// Length unit of the scan files: auto (detected from their size, reported), m, cm or mm
        #[arg(long, value_name = "UNIT", value_parser = parse_units, allow_hyphen_values = true,
              default_value = "auto")]
        units: UnitSetting,
        /// Register several scan files as one sequence, in the order given
        #[arg(long)]
        sequence: bool,
        /// full (temporal model and final refinement), static (every frame on its own),
        /// encoder (encoder and rigid alignment only) or no-refine (no final refinement)
        #[arg(long, value_name = "METHOD", value_parser = parse_method, default_value = "full",
              allow_hyphen_values = true)]
        method: mien_register::Method,
        /// Also write the registration as a GLB: the sequence as DCT morph targets with a
        /// weight and head-motion animation (a single scan: its static mesh)
        #[arg(long, value_name = "FILE.glb", allow_hyphen_values = true)]
        glb: Option<PathBuf>,
        /// Frames per second of the GLB animation
        #[arg(long, value_name = "N", default_value = "30", value_parser = parse_fps,
              allow_hyphen_values = true)]
        fps: f32,
        /// INPUT is a folder of sequence folders: each is written to DIR/<folder>/, folders
        /// already done (complete registration.json) are skipped
        #[arg(long)]
        batch: bool,
    },

    /// Estimate the face's normal map of photos (16-bit PNG normal map and mask per image)
    #[command(
        args_override_self = true,
        override_usage = "mien normals <IMAGE>... --out DIR [--uv] [--bundle BUNDLE] [--model DIR]",
        long_about = "Estimates, for each photo (PNG or JPEG), the normals of the face's \
            surface with the face-normal network (thesis ch. 6): finds the face and its 468 \
            MediaPipe landmarks (the largest face when there are several; the whole picture \
            when no face is detected, as for a tight face crop), crops it, runs the network \
            and maps its output back onto the photo.\n\n\
            Writes, for each IMAGE, DIR/<stem>.png: an RGB PNG of 16 bits per channel, of the \
            photo's size (its EXIF orientation applied), channel c = round((n_c + 1) / 2 · \
            65535) of the unit normal n in the camera frame — x to the image's right, y up in \
            the image, z toward the viewer (a face seen from the front is (0, 0, 1)); pixels \
            outside the face are (0, 0, 0). And DIR/<stem>_mask.png: 8-bit grey, 255 where \
            the pixel carries a normal. See docs/face-normals.md.\n\n\
            With --uv, also fits the face model (--bundle, a multilinear model) to the \
            landmarks and writes DIR/<stem>_uv.png, the normals baked into the model \
            template's UV as a 16-bit tangent-space normal map relative to the fitted face \
            (MikkTSpace frame, green = +v, flat (0.5, 0.5, 1) where the photo shows nothing), \
            DIR/<stem>_codes.json (the fitted codes, a code file), DIR/<stem>_face.obj \
            (the fitted face, model frame, mm, with UVs) and DIR/<stem>_coarse.png (the \
            fitted face's own normals, encoded as <stem>.png).\n\n\
            An image that cannot be used (not an image, truncated, too large, no face) is \
            reported and the others are still processed; the exit status is then 1. The \
            summary gives the time per image by stage."
    )]
    Normals {
        /// Photo files (PNG or JPEG)
        #[arg(value_name = "IMAGE", required = true, num_args = 1..)]
        images: Vec<PathBuf>,
        /// Output folder (created): <stem>.png and <stem>_mask.png per image
        #[arg(long, value_name = "DIR", allow_hyphen_values = true)]
        out: PathBuf,
        /// The face-normal network bundle folder [default: assets/models/face-normals,
        /// searched like the face models (MIEN_MODELS_DIR, next to and above the
        /// executable, the current folder)]
        #[arg(long, value_name = "DIR", allow_hyphen_values = true)]
        model: Option<PathBuf>,
        /// Also fit the face model and write <stem>_uv.png (tangent-space map in the
        /// template's UV), <stem>_codes.json, <stem>_face.obj and <stem>_coarse.png
        #[arg(long)]
        uv: bool,
        /// The face model fitted with --uv (a multilinear bundle)
        #[arg(long, value_name = "BUNDLE", help = BUNDLE_HELP, default_value = "ict-mae",
              allow_hyphen_values = true)]
        bundle: PathBuf,
    },
}

fn parse_method(s: &str) -> Result<mien_register::Method, String> {
    mien_register::Method::from_name(s.trim())
        .ok_or_else(|| format!("unknown method {s:?}; expected full, static, encoder or no-refine"))
}

fn parse_fps(s: &str) -> Result<f32, String> {
    let fps: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
        return Err(format!(
            "must be a number of frames per second in (0, 1000], got {s}"
        ));
    }
    Ok(fps)
}

/// `--groups G1,G2`: at least one name.
#[derive(Debug, Clone, PartialEq)]
struct GroupList(Vec<String>);

fn parse_units(s: &str) -> Result<UnitSetting, String> {
    UnitSetting::parse(s).ok_or_else(|| format!("unknown unit {s:?}; expected auto, m, cm or mm"))
}

fn parse_groups(s: &str) -> Result<GroupList, String> {
    let groups: Vec<String> = s
        .split(',')
        .map(str::trim)
        .filter(|g| !g.is_empty())
        .map(str::to_owned)
        .collect();
    if groups.is_empty() {
        return Err("needs at least one group name, e.g. emotion,viseme".to_owned());
    }
    Ok(GroupList(groups))
}

fn parse_intensity(s: &str) -> Result<f32, String> {
    let t: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if !t.is_finite() || t.abs() > 10.0 {
        return Err(format!("must be a number between -10 and 10, got {s}"));
    }
    Ok(t)
}

fn parse_seed(s: &str) -> Result<u64, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a non-negative integer"))
}

fn parse_sigma(s: &str) -> Result<f32, String> {
    let sigma: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(format!("must be a non-negative number, got {s}"));
    }
    Ok(sigma)
}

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
            .with_context(|| format!("invalid width {w:?} in {s:?}"))?;
        let height: u32 = h
            .trim()
            .parse()
            .with_context(|| format!("invalid height {h:?} in {s:?}"))?;
        if !(64..=16384).contains(&width) || !(64..=16384).contains(&height) {
            bail!("{s}: width and height must be between 64 and 16384");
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
    /// Register `path` once it is open (`--register`).
    pub register: bool,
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
                    .with_context(|| format!("invalid intensity {t:?} in {s:?}"))?;
                (n, t)
            }
            None => (s, 1.0),
        };
        let name = name.trim();
        if name.is_empty() {
            bail!("needs a preset name, e.g. happiness or happiness:0.8");
        }
        if !intensity.is_finite() || intensity.abs() > 10.0 {
            bail!("{s}: the intensity must be a number between -10 and 10");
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
    /// `mien --help`, `mien -h`, `mien help`: print [`help`].
    PrintHelp,
    PrintVersion,
    /// A headless subcommand (see [`run_tool`]).
    Tool(ToolCommand),
    /// `mien help SUBCOMMAND` / `mien SUBCOMMAND --help`: print this text (that
    /// subcommand's help).
    PrintToolHelp(String),
}

/// The help of the window flags and the list of subcommands (`mien --help`).
pub fn help() -> String {
    Cli::command().render_long_help().to_string()
}

/// The version line of `mien --version`.
pub fn version() -> String {
    format!("mien {}", env!("CARGO_PKG_VERSION"))
}

/// The names of the subcommands (without `help`).
pub fn subcommands() -> Vec<String> {
    Cli::command()
        .get_subcommands()
        .map(|c| c.get_name().to_owned())
        .collect()
}

/// Parses the arguments after the program name. Every error is a usage error (exit 2),
/// one line that names the flag.
pub fn parse_args<I, S>(args: I) -> anyhow::Result<CliAction>
where
    I: IntoIterator<Item = S>,
    S: Into<OsString>,
{
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    let names = subcommands();
    let word = |i: usize| args.get(i).and_then(|a| a.to_str());
    // The subcommand the arguments are for, to point its errors to its help.
    let tool = match word(0) {
        Some("help") => word(1).filter(|w| names.iter().any(|n| n == w)),
        Some(w) if names.iter().any(|n| n == w) => Some(w),
        _ => None,
    };
    let parsed = Cli::try_parse_from(std::iter::once(OsString::from("mien")).chain(args.clone()));
    let cli = match parsed {
        Ok(cli) => cli,
        Err(e) => {
            return match e.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
                    Ok(match tool {
                        Some(_) => CliAction::PrintToolHelp(e.render().to_string()),
                        None => CliAction::PrintHelp,
                    })
                }
                ErrorKind::DisplayVersion => Ok(CliAction::PrintVersion),
                _ => {
                    // `mien bak ict-mae --out r.glb`: the typo, not the extra argument.
                    if tool.is_none()
                        && !args.iter().any(|a| a == "--")
                        && let Some(first) = word(0).filter(|w| !w.starts_with('-') && *w != "help")
                    {
                        check_not_a_subcommand(Path::new(first))?;
                    }
                    Err(anyhow!(usage_message(&e, tool)))
                }
            };
        }
    };
    match cli.tool {
        Some(tool) => tool_command(tool).map(CliAction::Tool),
        None => {
            let explicit_path = args.iter().any(|a| a == "--");
            if let Some(path) = &cli.path
                && !explicit_path
            {
                check_not_a_subcommand(path)?;
            }
            Ok(CliAction::Run(CliOptions {
                path: cli.path,
                units: cli.units,
                screenshot: cli.screenshot,
                size: cli.size,
                preset: cli.preset,
                register: cli.register,
            }))
        }
    }
}

/// Refuses a PATH that is a single word with no file extension and no file or folder
/// of that name: a mistyped subcommand (`mien lsit`), not a mesh to open.
fn check_not_a_subcommand(path: &Path) -> anyhow::Result<()> {
    let Some(word) = path.to_str() else {
        return Ok(());
    };
    let is_word = path.components().count() == 1
        && path.extension().is_none()
        && !word.starts_with('.')
        && !word.is_empty();
    if !is_word || path.exists() {
        return Ok(());
    }
    if subcommands().iter().any(|s| s == word) {
        bail!("{word} is a subcommand: give it first, without the window flags (see --help)");
    }
    let suggestion = suggest_subcommand(word);
    bail!(
        "unknown subcommand {word:?}{} (subcommands: {}; to open a file, give its path with \
         its extension; see --help)",
        suggestion
            .map(|s| format!("; did you mean {s:?}?"))
            .unwrap_or_default(),
        subcommands().join(", ")
    )
}

/// Clap's "did you mean" for `word`: the word parsed again by the subcommands alone.
fn suggest_subcommand(word: &str) -> Option<String> {
    let only_subcommands = clap::Command::new("mien")
        .subcommands(Cli::command().get_subcommands().cloned())
        .try_get_matches_from(["mien", word]);
    only_subcommands
        .err()
        .and_then(|e| suggested_subcommand(&e))
}

fn suggested_subcommand(e: &clap::Error) -> Option<String> {
    match e.get(ContextKind::SuggestedSubcommand) {
        Some(ContextValue::String(s)) => Some(s.clone()),
        Some(ContextValue::Strings(s)) => s.first().cloned(),
        _ => None,
    }
}

fn context_string(e: &clap::Error, kind: ContextKind) -> Option<String> {
    match e.get(kind)? {
        ContextValue::String(s) => Some(s.clone()),
        ContextValue::Strings(s) => Some(s.join(", ")),
        ContextValue::StyledStr(s) => Some(s.to_string()),
        ContextValue::StyledStrs(s) => Some(
            s.iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", "),
        ),
        _ => None,
    }
}

/// `--units <UNIT>` → `--units`.
fn flag_name(arg: &str) -> &str {
    arg.split_whitespace().next().unwrap_or(arg)
}

/// One line for a clap parse error, in mien's style: what is wrong, with the flag, and
/// where the help is.
fn usage_message(e: &clap::Error, tool: Option<&str>) -> String {
    let see = match tool {
        Some(t) => format!("see `mien help {t}`"),
        None => "see --help".to_owned(),
    };
    let arg = context_string(e, ContextKind::InvalidArg).unwrap_or_default();
    let value = context_string(e, ContextKind::InvalidValue).unwrap_or_default();
    match e.kind() {
        ErrorKind::InvalidSubcommand => {
            let word = context_string(e, ContextKind::InvalidSubcommand).unwrap_or_default();
            format!(
                "unknown subcommand {word:?}{} (subcommands: {}; {see})",
                suggested_subcommand(e)
                    .or_else(|| suggest_subcommand(&word))
                    .map(|s| format!("; did you mean {s:?}?"))
                    .unwrap_or_default(),
                subcommands().join(", ")
            )
        }
        ErrorKind::UnknownArgument if !arg.starts_with('-') && tool.is_none() => {
            format!("only one mesh path can be given (unexpected {arg:?}; {see})")
        }
        ErrorKind::UnknownArgument if !arg.starts_with('-') => {
            format!("unexpected argument {arg:?} (the bundle is given once; {see})")
        }
        ErrorKind::UnknownArgument => {
            let suggestion = context_string(e, ContextKind::SuggestedArg)
                .map(|s| format!("did you mean {s}? "))
                .unwrap_or_default();
            match tool {
                Some(t) => format!(
                    "unknown option {arg:?} ({suggestion}{see}; options: {})",
                    tool_options(t)
                ),
                None => format!("unknown option {arg:?} ({suggestion}{see})"),
            }
        }
        ErrorKind::MissingRequiredArgument => {
            if arg.contains("<BUNDLE>") {
                format!("missing the model bundle (a folder, or an id such as ict-mae); {see}")
            } else if arg.contains("<IMAGE>") {
                format!("missing the photo(s) to process; {see}")
            } else if arg.contains("--out") && matches!(tool, Some("register" | "normals")) {
                format!("missing --out DIR (the output folder); {see}")
            } else if arg.contains("--out") {
                let formats = match tool {
                    Some("generate") => ".obj, .ply or .glb",
                    Some("bake") => ".glb or .obj",
                    _ => ".json",
                };
                format!("missing --out FILE ({formats}); {see}")
            } else {
                format!("missing {arg}; {see}")
            }
        }
        ErrorKind::InvalidValue if value.is_empty() => {
            format!("{} needs a value ({see})", flag_name(&arg))
        }
        ErrorKind::ValueValidation => {
            let mut reason = String::new();
            let mut source = std::error::Error::source(e);
            while let Some(s) = source {
                if !reason.is_empty() {
                    reason.push_str(": ");
                }
                reason.push_str(&s.to_string());
                source = s.source();
            }
            if reason.is_empty() {
                reason = format!("invalid value {value:?}");
            }
            format!("{}: {reason}", flag_name(&arg))
        }
        ErrorKind::ArgumentConflict if e.get(ContextKind::InvalidSubcommand).is_some() => {
            let sub = context_string(e, ContextKind::InvalidSubcommand).unwrap_or_default();
            if !subcommands().contains(&sub) {
                // `mien a.obj b.obj`: clap takes the second word for a subcommand.
                return format!("only one mesh path can be given (unexpected {sub:?}; {see})");
            }
            let flags = context_string(e, ContextKind::PriorArg).unwrap_or_default();
            format!(
                "{sub} is a subcommand: give it first, without the window flags ({flags}); {see}"
            )
        }
        _ => {
            // Clap's own first line, e.g. "unexpected value 'x' for '--animation' found".
            let rendered = e.render().to_string();
            let first = rendered
                .lines()
                .next()
                .unwrap_or_default()
                .trim_start_matches("error: ");
            format!("{first} ({see})")
        }
    }
}

/// `--codes --preset --out` for `generate`: the options of subcommand `name`.
fn tool_options(name: &str) -> String {
    let command = Cli::command();
    let options: Vec<String> = command
        .find_subcommand(name)
        .map(|c| {
            c.get_arguments()
                .filter_map(|a| a.get_long())
                .filter(|l| *l != "help")
                .map(|l| format!("--{l}"))
                .collect()
        })
        .unwrap_or_default();
    if options.is_empty() {
        "none".to_owned()
    } else {
        options.join(" ")
    }
}

// ------------------------------------------------------------------------------------
// Headless subcommands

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
    Register(RegisterCommand),
    Normals(NormalsCommand),
}

/// Output formats of `generate` and `bake`, from the extension of `--out`.
fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// `out` if its extension is one of `formats`.
fn output_file(out: PathBuf, formats: &[&str], tool: &str) -> anyhow::Result<PathBuf> {
    let ext = extension(&out);
    if !formats.contains(&ext.as_str()) {
        bail!(
            "--out {}: unsupported file type {:?}; expected .{} (see `mien help {tool}`)",
            out.display(),
            ext,
            formats.join(", .")
        );
    }
    Ok(out)
}

fn tool_command(tool: Tool) -> anyhow::Result<ToolCommand> {
    Ok(match tool {
        Tool::List { bundle } => ToolCommand::List { bundle },
        Tool::Generate {
            bundle,
            codes,
            presets,
            out,
        } => ToolCommand::Generate {
            bundle,
            codes,
            presets,
            out: output_file(out, &["obj", "ply", "glb"], "generate")?,
        },
        Tool::Bake {
            bundle,
            codes,
            groups,
            intensity,
            animation,
            out,
        } => ToolCommand::Bake {
            bundle,
            codes,
            groups: groups.map(|g| g.0).unwrap_or_default(),
            intensity,
            animation,
            out: output_file(out, &["glb", "obj"], "bake")?,
        },
        Tool::RandomCodes {
            bundle,
            seed,
            sigma,
            out,
        } => ToolCommand::RandomCodes {
            bundle,
            seed,
            sigma,
            out: output_file(out, &["json"], "random-codes")?,
        },
        Tool::Normals {
            images,
            out,
            model,
            uv,
            bundle,
        } => ToolCommand::Normals(NormalsCommand {
            images,
            out,
            model,
            uv: uv.then_some(bundle),
        }),
        Tool::Register {
            inputs,
            out,
            bundle,
            units,
            sequence,
            method,
            glb,
            fps,
            batch,
        } => {
            if batch && sequence {
                bail!(
                    "--batch and --sequence exclude each other: every folder of a batch is a sequence (see `mien help register`)"
                );
            }
            if batch && glb.is_some() {
                bail!(
                    "--glb writes one registration; it cannot be used with --batch (see `mien help register`)"
                );
            }
            ToolCommand::Register(RegisterCommand {
                inputs,
                out,
                bundle,
                units: units.choice(),
                sequence,
                method,
                glb: glb
                    .map(|g| output_file(g, &["glb"], "register"))
                    .transpose()?,
                fps,
                batch,
            })
        }
    })
}

/// Checks the window's `--preset` against the model it will apply to (the default
/// bundle, when no PATH is given), before the window opens: a name the model does not
/// have is a [`UsageError`] listing the presets it has. Nothing is checked when the
/// bundle cannot be read (the window then shows why).
pub fn check_start_preset(options: &CliOptions) -> Result<(), UsageError> {
    let (Some(preset), None) = (&options.preset, &options.path) else {
        return Ok(());
    };
    let Some(dir) = crate::model::find_default_bundle() else {
        return Ok(());
    };
    let Ok(manifest) = crate::model::bundles::read_manifest(&dir) else {
        return Ok(());
    };
    check_preset_names(&manifest, std::slice::from_ref(preset))
}

/// Every `--preset` name is a preset of the model.
fn check_preset_names(
    manifest: &mien_model::Manifest,
    presets: &[PresetArg],
) -> Result<(), UsageError> {
    for p in presets {
        if !manifest.presets.iter().any(|q| q.name == p.name) {
            let known: Vec<&str> = manifest.presets.iter().map(|q| q.name.as_str()).collect();
            return Err(UsageError(format!(
                "--preset {}: unknown preset {:?}; model {} has: {}",
                p.name,
                p.name,
                manifest.id,
                if known.is_empty() {
                    "no presets".to_owned()
                } else {
                    known.join(", ")
                }
            )));
        }
    }
    Ok(())
}

pub use crate::model::bundles::resolve_bundle;
pub use tools::run_tool;
