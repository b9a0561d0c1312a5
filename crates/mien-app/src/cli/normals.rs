//! `mien normals IMAGE... --out DIR [--uv] [--bundle B] [--model DIR]`: the face-normal
//! network on photos (issue 26, thesis ch. 6) through `mien-photo`
//! ([`mien_photo::NormalEstimator`]; with `--uv` [`mien_photo::PhotoFaceEstimator`]).
//!
//! For each image, `DIR/<stem>.png` (16-bit RGB normal map, the photo's size after its
//! EXIF orientation, camera frame x right / y up / z toward the viewer,
//! `round((n + 1) / 2 · 65535)`, (0, 0, 0) outside the face) and `DIR/<stem>_mask.png`
//! (8-bit grey, 255 on the face), both written atomically (`docs/face-normals.md`).
//! With `--uv`, the face model `B` is fitted to the landmarks and `DIR/<stem>_uv.png`
//! (16-bit tangent-space normal map in the template's UV), `DIR/<stem>_codes.json` (the
//! fitted codes), `DIR/<stem>_face.obj` (the fitted face with UVs, mm) and
//! `DIR/<stem>_coarse.png` (the fitted face's own normals, encoded as `<stem>.png`) too.
//!
//! The network and the MediaPipe models are opened once. An image that fails (not an
//! image, truncated, too large, no face) is reported on stderr as one line naming it and
//! the others are still processed; the command then fails (exit 1) after the summary.
//! Two inputs with the same stem would write the same files: a usage error (exit 2)
//! before anything runs. Progress goes to stderr (a redrawn line on a terminal, plain
//! lines otherwise); notes (several faces, the whole-photo fallback) and the summary
//! table (per image and the mean time per image by stage) go to `out`.
//!
//! Must not depend on egui or the window: it runs without a display.

use std::io::{IsTerminal as _, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context as _, bail};
use mien_photo::{
    NormalEstimator, NormalsOptions, NormalsTimings, PhotoFace, PhotoFaceEstimator,
    PhotoFaceOptions, PhotoNormalsResult,
};

use super::UsageError;
use crate::model::bundles::resolve_bundle;

/// `mien normals` as parsed.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalsCommand {
    pub images: Vec<PathBuf>,
    pub out: PathBuf,
    /// The face-normal bundle folder; `None` searches `assets/models/face-normals`.
    pub model: Option<PathBuf>,
    /// With `--uv`: the face model (bundle id or folder) to fit.
    pub uv: Option<PathBuf>,
}

/// The estimator of a run: normals only, or with `--uv` the fit and the bake too.
enum Estimator {
    Normals(Box<NormalEstimator>),
    Face {
        estimator: Box<PhotoFaceEstimator>,
        space: std::sync::Arc<mien_model::CodeSpace>,
    },
}

/// The fit of one image, for the summary.
#[derive(Debug, Clone, Copy, Default)]
struct FitSummary {
    rms_px: f64,
    coverage: f32,
    fit_ms: f64,
    bake_ms: f64,
}

/// What happened to one image, for the summary.
struct Outcome {
    label: String,
    size: Option<(u32, u32)>,
    faces: Option<usize>,
    face_pixels: usize,
    timings: NormalsTimings,
    fit: Option<FitSummary>,
    error: Option<String>,
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "image".to_owned())
}

fn label(path: &Path) -> String {
    path.file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// The two output files of `image`.
pub fn output_paths(out: &Path, image: &Path) -> (PathBuf, PathBuf) {
    let s = stem(image);
    (
        out.join(format!("{s}.png")),
        out.join(format!("{s}_mask.png")),
    )
}

/// The `--uv` output files of `image`.
pub struct UvOutputs {
    /// Tangent-space map in the template's UV.
    pub uv: PathBuf,
    /// The fitted codes.
    pub codes: PathBuf,
    /// The fitted face (OBJ, model frame).
    pub face: PathBuf,
    /// The fitted face's own normals in the camera frame, as `<stem>.png`.
    pub coarse: PathBuf,
}

/// The `--uv` output files of `image`.
pub fn uv_output_paths(out: &Path, image: &Path) -> UvOutputs {
    let s = stem(image);
    UvOutputs {
        uv: out.join(format!("{s}_uv.png")),
        codes: out.join(format!("{s}_codes.json")),
        face: out.join(format!("{s}_face.obj")),
        coarse: out.join(format!("{s}_coarse.png")),
    }
}

fn check_unique_stems(images: &[PathBuf]) -> Result<(), UsageError> {
    for (i, a) in images.iter().enumerate() {
        if let Some(b) = images[..i].iter().find(|b| stem(b) == stem(a)) {
            return Err(UsageError(format!(
                "{} and {} would both write {}.png; rename one (see `mien help normals`)",
                b.display(),
                a.display(),
                stem(a)
            )));
        }
    }
    Ok(())
}

/// One line of progress on stderr: redrawn on a terminal, plain lines otherwise.
struct ProgressLine {
    terminal: bool,
    last: String,
}

impl ProgressLine {
    fn show(&mut self, index: usize, count: usize, name: &str, fraction: f32, stage: &str) {
        if self.terminal {
            let width = 20;
            let overall = (index as f32 + fraction) / count as f32;
            let done = ((overall * width as f32).round() as usize).min(width);
            let mut text = format!(
                "[{}{}] {}/{count} {name}: {stage}",
                "#".repeat(done),
                "-".repeat(width - done),
                index + 1
            );
            if text.chars().count() > 150 {
                text = text.chars().take(150).collect();
            }
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r\x1b[2K{text}");
            let _ = err.flush();
        } else {
            let line = format!("normals {}/{count} {name}: {stage}", index + 1);
            if line != self.last {
                eprintln!("{line}");
                self.last = line;
            }
        }
    }

    fn clear(&self) {
        if self.terminal {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r\x1b[2K");
            let _ = err.flush();
        }
    }
}

/// An error of one image as one line that names the file.
fn one_line(path: &Path, error: &anyhow::Error) -> String {
    let text = format!("{error:#}").replace('\n', " ");
    let shown = path.display().to_string();
    if text.starts_with(&shown) {
        text
    } else {
        format!("{shown}: {text}")
    }
}

fn process(
    estimator: &mut Estimator,
    image: &Path,
    out_dir: &Path,
    progress: &mut dyn FnMut(f32, &str),
) -> anyhow::Result<(PhotoNormalsResult, Option<FitSummary>)> {
    let (normal_path, mask_path) = output_paths(out_dir, image);
    if let (Ok(a), Ok(b)) = (image.canonicalize(), normal_path.canonicalize())
        && a == b
    {
        bail!(
            "the output {} would overwrite the input; choose another --out",
            normal_path.display()
        );
    }
    let cancel = AtomicBool::new(false);
    let (result, face) = match estimator {
        Estimator::Normals(e) => (
            e.estimate(image, &NormalsOptions::default(), progress, &cancel)?,
            None,
        ),
        Estimator::Face { estimator, space } => {
            let face = estimator.run(image, &PhotoFaceOptions::default(), progress, &cancel)?;
            (face.normals.clone(), Some((face, space.clone())))
        }
    };
    let n = &result.normals;
    progress(1.0, "writing");
    mien_photo::write_normal_png(&normal_path, n.width, n.height, &n.normals, &n.mask)?;
    mien_photo::write_mask_png(&mask_path, n.width, n.height, &n.mask)?;
    let summary = match face {
        None => None,
        Some((face, space)) => Some(write_fit(estimator, &face, &space, image, out_dir)?),
    };
    Ok((result, summary))
}

/// Writes the `--uv` outputs of one photo.
fn write_fit(
    estimator: &Estimator,
    face: &PhotoFace,
    space: &std::sync::Arc<mien_model::CodeSpace>,
    image: &Path,
    out_dir: &Path,
) -> anyhow::Result<FitSummary> {
    let Estimator::Face { estimator, .. } = estimator else {
        bail!("internal: no face model open");
    };
    let paths = uv_output_paths(out_dir, image);
    face.uv_map.write_png(&paths.uv)?;
    let size = (face.normals.normals.width, face.normals.normals.height);
    let coarse = estimator.coarse_normals(&face.fit, size)?;
    mien_photo::write_normal_png(
        &paths.coarse,
        coarse.width,
        coarse.height,
        &coarse.normals,
        &coarse.mask,
    )?;
    let codes = space
        .codes(vec![face.fit.identity.clone(), face.fit.expression.clone()])
        .context("the fitted codes do not fit the face model")?;
    mien_model::CodeFile::from_codes(&face.model_id, &codes).save(&paths.codes)?;
    let mesh = mien_mesh::TriangleMesh {
        positions: face.fit.vertices.clone(),
        triangles: estimator.triangles().to_vec(),
        uvs: Some(estimator.uvs().to_vec()),
        normals: None,
        tangents: None,
        colors: None,
    };
    mien_mesh::save_obj(&paths.face, &mesh, &mien_mesh::ObjWriteOptions::default())
        .with_context(|| format!("{}: cannot write the fitted face", paths.face.display()))?;
    Ok(FitSummary {
        rms_px: face.fit.rms_px,
        coverage: face.uv_map.coverage(),
        fit_ms: face.timings.fit_ms,
        bake_ms: face.timings.bake_ms,
    })
}

/// Runs `mien normals`.
pub fn run(cmd: &NormalsCommand, out: &mut dyn std::io::Write) -> anyhow::Result<()> {
    check_unique_stems(&cmd.images)?;
    let started = Instant::now();
    std::fs::create_dir_all(&cmd.out)
        .with_context(|| format!("--out {}: cannot create the folder", cmd.out.display()))?;
    mien_model::init_onnx_runtime().context("the face-normal network needs ONNX Runtime")?;
    let options = NormalsOptions {
        network: cmd.model.clone(),
        ..Default::default()
    };
    let network_context = || match &cmd.model {
        Some(m) => format!("cannot open the face-normal network {}", m.display()),
        None => "cannot open the face-normal network".to_owned(),
    };
    let mut estimator = match &cmd.uv {
        None => Estimator::Normals(Box::new(
            NormalEstimator::open(&options).with_context(network_context)?,
        )),
        Some(bundle) => {
            let dir = resolve_bundle(bundle);
            let model = mien_model::Bundle::open_with(
                &dir,
                &mien_model::BundleOptions {
                    onnx_runtime: false,
                    load_encoder: false,
                    ..Default::default()
                },
            )
            .with_context(|| format!("--bundle {}: cannot open the face model", dir.display()))?;
            let face_options = PhotoFaceOptions {
                normals: options.clone(),
                ..Default::default()
            };
            let estimator = PhotoFaceEstimator::open(&face_options, &model)
                .with_context(|| format!("--uv with {}", dir.display()))?;
            Estimator::Face {
                estimator: Box::new(estimator),
                space: model.code_space().clone(),
            }
        }
    };
    let mut line = ProgressLine {
        terminal: std::io::stderr().is_terminal(),
        last: String::new(),
    };
    let count = cmd.images.len();
    let mut outcomes = Vec::with_capacity(count);
    let mut notes = Vec::new();
    for (i, image) in cmd.images.iter().enumerate() {
        let name = label(image);
        let result = process(&mut estimator, image, &cmd.out, &mut |f, stage| {
            line.show(i, count, &name, f, stage)
        });
        line.clear();
        outcomes.push(match result {
            Ok((r, fit)) => {
                if let Some(m) = &r.message {
                    notes.push(format!("{}: {m}", image.display()));
                }
                Outcome {
                    label: name,
                    size: Some((r.normals.width, r.normals.height)),
                    faces: Some(r.face.faces_detected),
                    face_pixels: r.normals.face_pixels(),
                    timings: r.timings,
                    fit,
                    error: None,
                }
            }
            Err(e) => {
                let message = one_line(image, &e);
                eprintln!("mien: error: {message}");
                Outcome {
                    label: name,
                    size: None,
                    faces: None,
                    face_pixels: 0,
                    timings: NormalsTimings::default(),
                    fit: None,
                    error: Some(message),
                }
            }
        });
    }
    for n in &notes {
        writeln!(out, "{n}")?;
    }
    print_summary(out, &outcomes, started.elapsed().as_secs_f64())?;
    let failed: Vec<&Outcome> = outcomes.iter().filter(|o| o.error.is_some()).collect();
    if !failed.is_empty() {
        let list: Vec<&str> = failed.iter().filter_map(|o| o.error.as_deref()).collect();
        bail!(
            "{} of {} images failed (the others were written to {}): {}",
            failed.len(),
            outcomes.len(),
            cmd.out.display(),
            list.join("; ")
        );
    }
    writeln!(out, "wrote {}", cmd.out.display())?;
    Ok(())
}

fn print_summary(
    out: &mut dyn std::io::Write,
    outcomes: &[Outcome],
    total_s: f64,
) -> anyhow::Result<()> {
    writeln!(
        out,
        "\n{:<28} {:>11} {:>6} {:>9} {:>8} {:>8} {:>9} {:>8} {:>7} {:>9}",
        "image",
        "size",
        "faces",
        "face px",
        "decode",
        "detect",
        "landmark",
        "network",
        "paste",
        "total ms"
    )?;
    let row = |label: &str, size: String, faces: String, px: String, t: &NormalsTimings| {
        let label: String = label.chars().take(28).collect();
        format!(
            "{label:<28} {size:>11} {faces:>6} {px:>9} {:>8.1} {:>8.1} {:>9.1} {:>8.1} {:>7.1} {:>9.1}",
            t.decode_ms,
            t.detect_ms,
            t.landmarks_ms,
            t.crop_ms + t.network_ms,
            t.paste_ms,
            t.total_ms()
        )
    };
    for o in outcomes {
        match &o.error {
            None => writeln!(
                out,
                "{}",
                row(
                    &o.label,
                    o.size.map(|(w, h)| format!("{w}x{h}")).unwrap_or_default(),
                    match o.faces {
                        Some(0) => "whole".to_owned(),
                        Some(n) => n.to_string(),
                        None => "-".to_owned(),
                    },
                    o.face_pixels.to_string(),
                    &o.timings
                )
            )?,
            Some(_) => {
                let label: String = o.label.chars().take(28).collect();
                writeln!(out, "{label:<28} (FAILED)")?;
            }
        }
    }
    let ok: Vec<&Outcome> = outcomes.iter().filter(|o| o.error.is_none()).collect();
    let failed = outcomes.len() - ok.len();
    if !ok.is_empty() {
        let k = ok.len() as f64;
        let mean = NormalsTimings {
            decode_ms: ok.iter().map(|o| o.timings.decode_ms).sum::<f64>() / k,
            detect_ms: ok.iter().map(|o| o.timings.detect_ms).sum::<f64>() / k,
            landmarks_ms: ok.iter().map(|o| o.timings.landmarks_ms).sum::<f64>() / k,
            crop_ms: ok.iter().map(|o| o.timings.crop_ms).sum::<f64>() / k,
            network_ms: ok.iter().map(|o| o.timings.network_ms).sum::<f64>() / k,
            paste_ms: ok.iter().map(|o| o.timings.paste_ms).sum::<f64>() / k,
        };
        writeln!(
            out,
            "{}",
            row(
                "mean per image",
                String::new(),
                String::new(),
                String::new(),
                &mean
            )
        )?;
    }
    let fits: Vec<(&str, FitSummary)> = outcomes
        .iter()
        .filter_map(|o| o.fit.map(|f| (o.label.as_str(), f)))
        .collect();
    if !fits.is_empty() {
        writeln!(
            out,
            "\n{:<28} {:>13} {:>12} {:>8} {:>8}",
            "--uv", "landmarks px", "UV coverage", "fit ms", "bake ms"
        )?;
        for (label, f) in &fits {
            let label: String = label.chars().take(28).collect();
            writeln!(
                out,
                "{label:<28} {:>13.2} {:>11.1}% {:>8.1} {:>8.1}",
                f.rms_px,
                100.0 * f.coverage,
                f.fit_ms,
                f.bake_ms
            )?;
        }
    }
    writeln!(
        out,
        "{} images: {} with a face, {} failed; {:.2} s in all (\"whole\": no detection, the \
         whole photo taken as the face)",
        outcomes.len(),
        ok.len(),
        failed,
        total_s
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_are_named_by_stem() {
        let (n, m) = output_paths(Path::new("out"), Path::new("in/Face 1.jpeg"));
        assert_eq!(n, Path::new("out/Face 1.png"));
        assert_eq!(m, Path::new("out/Face 1_mask.png"));
        assert!(check_unique_stems(&[PathBuf::from("a/x.png"), PathBuf::from("b/x.jpg")]).is_err());
        assert!(check_unique_stems(&[PathBuf::from("a/x.png"), PathBuf::from("b/y.jpg")]).is_ok());
    }

    #[test]
    fn errors_name_the_file_once() {
        let p = Path::new("a/b.png");
        let e = anyhow::anyhow!("a/b.png: not an image");
        assert_eq!(one_line(p, &e), "a/b.png: not an image");
        let e = anyhow::anyhow!("no face found");
        assert_eq!(one_line(p, &e), "a/b.png: no face found");
    }
}
