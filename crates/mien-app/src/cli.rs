//! Command-line parsing for the `mien` binary.
//!
//! `mien [PATH] [--units auto|m|cm|mm] [--preset NAME[:INTENSITY]] [--screenshot OUT.png] [--size WxH]`
//!
//! Parsed by hand (no clap): the grammar is tiny and this keeps the binary lean.

use std::ffi::OsString;
use std::path::PathBuf;

use anyhow::{Context as _, anyhow, bail};

use crate::document::UnitSetting;

/// The usage text printed by `--help`.
pub const USAGE: &str = "\
mien — editor for learned 3D face models

USAGE:
    mien [PATH] [OPTIONS]

ARGS:
    PATH                  mesh to open (OBJ, PLY, GLB or GLTF); without it the default face model
                          (assets/models/ict-mae) is shown

OPTIONS:
    --units <UNIT>        length unit of the file: auto (default), m, cm or mm
    --preset <NAME[:T]>   apply a preset of the default model at intensity T (default 1),
                          e.g. happiness:0.8
    --screenshot <OUT>    open the window, wait for the mesh to draw, save the window as PNG and exit
    --size <WxH>          window size in logical pixels, e.g. 1280x800
    -h, --help            print this help
    -V, --version         print the version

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
}

/// Parses the arguments after the program name.
pub fn parse_args<I, S>(args: I) -> anyhow::Result<CliAction>
where
    I: IntoIterator<Item = S>,
    S: Into<OsString>,
{
    let mut options = CliOptions::default();
    let mut args = args.into_iter().map(Into::into);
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
