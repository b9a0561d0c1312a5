//! `mien register INPUT... --out DIR`: registers raw scans and scan sequences into a
//! model bundle with `mien-register` (thesis ch. 4) and writes, per registration, one
//! binary PLY per frame in template topology (the scan's own frame, mm), the result file
//! `registration.json` with its sidecar (docs/registration-format.md) and, with `--glb`,
//! the sequence as a GLB.
//!
//! Inputs: one scan file; several scan files (each registered on its own, or with
//! `--sequence` one sequence in the given order); a folder of frames (a sequence, frames
//! in file-name order); with `--batch`, a folder of such folders, each written to
//! `DIR/<subfolder>/`, skipping those whose `registration.json` is already complete (it
//! is written last, atomically), two sequences at a time on one thread each.
//!
//! Progress goes to stderr (a redrawn bar on a terminal, plain lines otherwise), the
//! detected units and a summary table to `out`. A scan that cannot be read is an error
//! (exit 1) before anything is written; inside a sequence it becomes a flagged frame the
//! pipeline interpolates. Nothing is written to DIR for a registration that fails.
//!
//! Must not depend on egui or the window: it runs without a display.

use std::io::{IsTerminal as _, Write as _};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context as _, bail};
use mien_mesh::{LengthUnit, UnitChoice, UnitSource};
use mien_register::result_file;
use mien_register::sequence_glb::{self, SequenceGlbOptions};
use mien_register::{
    FrameInput, FrameStatus, Method, Progress, ProgressEvent, RegisterOptions, Registrar,
    Registration, load_scan,
};

use super::UsageError;
use crate::model::bundles::resolve_bundle;

/// File extensions of scan files in a folder of frames.
pub const SCAN_EXTENSIONS: [&str; 4] = ["ply", "obj", "glb", "gltf"];

/// `mien register` as parsed.
#[derive(Debug, Clone, PartialEq)]
pub struct RegisterCommand {
    pub inputs: Vec<PathBuf>,
    pub out: PathBuf,
    pub bundle: PathBuf,
    pub units: UnitChoice,
    pub sequence: bool,
    pub method: Method,
    pub glb: Option<PathBuf>,
    pub fps: f32,
    pub batch: bool,
}

/// One registration to run: a scan or a sequence, and where its files go.
#[derive(Debug, Clone)]
struct Job {
    /// Shown in the progress and the summary.
    label: String,
    frames: Vec<PathBuf>,
    /// A sequence (unreadable frames are interpolated) or a single scan (they are errors).
    sequence: bool,
    out: PathBuf,
    glb: Option<PathBuf>,
}

/// The outcome of one job, for the summary.
struct Outcome {
    label: String,
    frames: usize,
    /// Frames that could not be registered at all (the job failed).
    failed: usize,
    interpolated: usize,
    median_scan_distance_mm: Option<f32>,
    seconds: f64,
    skipped: bool,
    error: Option<String>,
}

pub fn is_scan_file(path: &Path) -> bool {
    path.is_file()
        && path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .is_some_and(|e| SCAN_EXTENSIONS.contains(&e.as_str()))
}

/// The scan files of `dir`, in file-name order.
pub fn frames_of(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the folder {}", dir.display()))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| is_scan_file(p))
        .collect();
    files.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    if files.is_empty() {
        bail!(
            "{}: no scan files (.{}) in this folder",
            dir.display(),
            SCAN_EXTENSIONS.join(", .")
        );
    }
    Ok(files)
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "frame".to_owned())
}

/// Refuses two frames that would write the same `<stem>.ply`.
fn check_unique_stems(frames: &[PathBuf]) -> anyhow::Result<()> {
    let mut seen = std::collections::HashMap::new();
    for f in frames {
        if let Some(prev) = seen.insert(stem(f), f) {
            return Err(UsageError(format!(
                "{} and {} would both be written as {}.ply; rename one",
                prev.display(),
                f.display(),
                stem(f)
            ))
            .into());
        }
    }
    Ok(())
}

/// The jobs of `cmd` (inputs checked: existence, kinds, folders' contents).
fn plan(cmd: &RegisterCommand) -> anyhow::Result<Vec<Job>> {
    for input in &cmd.inputs {
        if !input.exists() {
            bail!("{}: no such file or folder", input.display());
        }
    }
    if cmd.batch {
        let [root] = cmd.inputs.as_slice() else {
            return Err(UsageError(
                "--batch takes one INPUT, a folder of sequence folders".to_owned(),
            )
            .into());
        };
        if !root.is_dir() {
            bail!(
                "{}: --batch needs a folder of sequence folders, this is a file",
                root.display()
            );
        }
        let mut subs: Vec<PathBuf> = std::fs::read_dir(root)
            .with_context(|| format!("cannot read the folder {}", root.display()))?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect();
        subs.sort();
        if subs.is_empty() {
            bail!("{}: no sequence folders in it", root.display());
        }
        let mut jobs = Vec::new();
        for sub in subs {
            let name = sub
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let frames = frames_of(&sub)?;
            check_unique_stems(&frames)?;
            jobs.push(Job {
                label: name.clone(),
                frames,
                sequence: true,
                out: cmd.out.join(&name),
                glb: None,
            });
        }
        return Ok(jobs);
    }
    let folders = cmd.inputs.iter().filter(|p| p.is_dir()).count();
    if folders > 0 && cmd.inputs.len() > 1 {
        return Err(UsageError(
            "a folder of frames is one sequence: give it alone (or use --batch for a folder of \
             sequence folders)"
                .to_owned(),
        )
        .into());
    }
    let (frames, sequence) = if folders == 1 {
        (frames_of(&cmd.inputs[0])?, true)
    } else {
        (cmd.inputs.clone(), cmd.sequence)
    };
    for f in &frames {
        if !f.is_file() {
            bail!("{}: not a file", f.display());
        }
    }
    check_unique_stems(&frames)?;
    let label = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| p.display().to_string())
    };
    if sequence || frames.len() == 1 {
        let name = if folders == 1 {
            label(&cmd.inputs[0])
        } else if frames.len() == 1 {
            label(&frames[0])
        } else {
            format!("sequence of {}", frames.len())
        };
        return Ok(vec![Job {
            label: name,
            frames,
            sequence,
            out: cmd.out.clone(),
            glb: cmd.glb.clone(),
        }]);
    }
    if cmd.glb.is_some() {
        return Err(UsageError(
            "--glb writes one scan or one sequence: give one scan, a folder of frames, or \
             --sequence"
                .to_owned(),
        )
        .into());
    }
    // Several scans, each on its own: one job per scan, all into DIR (one result file).
    Ok(frames
        .into_iter()
        .map(|f| Job {
            label: label(&f),
            frames: vec![f],
            sequence: false,
            out: cmd.out.clone(),
            glb: None,
        })
        .collect())
}

/// Draws the progress: one redrawn line on a terminal, plain lines otherwise.
struct ProgressSink {
    terminal: bool,
    state: Mutex<ProgressState>,
}

#[derive(Default)]
struct ProgressState {
    /// Latest status per running job label.
    lines: Vec<(String, String)>,
    last_plain: Vec<(String, String)>,
}

impl ProgressSink {
    fn new() -> Self {
        ProgressSink {
            terminal: std::io::stderr().is_terminal(),
            state: Mutex::new(ProgressState::default()),
        }
    }

    fn event(&self, label: &str, frames: usize, e: &ProgressEvent) {
        let Ok(mut state) = self.state.lock() else {
            return;
        };
        let frame = e
            .frame
            .map(|f| format!(" frame {}/{frames}", f + 1))
            .unwrap_or_default();
        if self.terminal {
            let width = 20;
            let done = ((e.fraction * width as f32).round() as usize).min(width);
            let status = format!(
                "[{}{}] {:>3.0}%{frame} {}: {}",
                "#".repeat(done),
                "-".repeat(width - done),
                100.0 * e.fraction,
                e.stage.name(),
                e.message
            );
            match state.lines.iter_mut().find(|(l, _)| l == label) {
                Some(entry) => entry.1 = status,
                None => state.lines.push((label.to_owned(), status)),
            }
            let line: Vec<String> = state
                .lines
                .iter()
                .map(|(l, s)| format!("{l} {s}"))
                .collect();
            let mut text = line.join(" | ");
            if text.chars().count() > 150 {
                text = text.chars().take(150).collect();
            }
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r\x1b[2K{text}");
            let _ = err.flush();
        } else {
            // Plain lines: one per message change of a job (no redraw).
            let line = format!(
                "{:>3.0}%{frame} {}: {}",
                100.0 * e.fraction,
                e.stage.name(),
                e.message
            );
            let repeated = state
                .last_plain
                .iter()
                .any(|(l, s)| l == label && *s == line);
            if repeated {
                return;
            }
            match state.last_plain.iter_mut().find(|(l, _)| l == label) {
                Some(entry) => entry.1 = line.clone(),
                None => state.last_plain.push((label.to_owned(), line.clone())),
            }
            eprintln!("register {label}: {line}");
        }
    }

    fn finish(&self, label: &str) {
        if let Ok(mut state) = self.state.lock() {
            state.lines.retain(|(l, _)| l != label);
            if self.terminal && state.lines.is_empty() {
                let mut err = std::io::stderr().lock();
                let _ = write!(err, "\r\x1b[2K");
                let _ = err.flush();
            }
        }
    }
}

/// A job's loaded frames and the notes of loading them.
type Loaded = (Vec<FrameInput>, Vec<String>);

/// Loads the frames of `job`: unreadable frames of a sequence become
/// [`FrameInput::Unusable`]; an unreadable single scan is an error.
fn load_frames(job: &Job, units: UnitChoice) -> anyhow::Result<Loaded> {
    let mut inputs = Vec::with_capacity(job.frames.len());
    let mut notes = Vec::new();
    for path in &job.frames {
        match load_scan(path, units) {
            Ok(scan) => {
                for w in &scan.warnings {
                    notes.push(format!("{}: {w}", scan.name));
                }
                inputs.push(FrameInput::Scan(Box::new(scan)));
            }
            Err(e) if job.sequence => {
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                notes.push(format!(
                    "{name}: unusable, it will be interpolated from its neighbours: {e}"
                ));
                inputs.push(FrameInput::Unusable {
                    name,
                    reason: e.to_string(),
                });
            }
            Err(e) => {
                return Err(anyhow::Error::new(e)
                    .context(format!("{}: the scan cannot be registered", path.display())));
            }
        }
    }
    if inputs
        .iter()
        .all(|f| matches!(f, FrameInput::Unusable { .. }))
    {
        bail!(
            "{}: none of its {} frames can be read",
            job.label,
            inputs.len()
        );
    }
    Ok((inputs, notes))
}

/// Units lines: what was detected per input (one line for a sequence whose frames agree).
fn unit_notes(job: &Job, reg: &Registration) -> Vec<String> {
    let detected: Vec<(&str, LengthUnit)> = reg
        .frames
        .iter()
        .filter(|f| f.unit_source == UnitSource::Detected)
        .map(|f| (f.name.as_str(), f.source_unit))
        .collect();
    if detected.is_empty() {
        return Vec::new();
    }
    let first = detected[0].1;
    if detected.len() > 1 && detected.iter().all(|(_, u)| *u == first) {
        return vec![format!(
            "units: {}: detected {first} for its {} frames (set --units to override)",
            job.label,
            detected.len()
        )];
    }
    detected
        .iter()
        .map(|(name, u)| format!("units: {name}: detected {u} (set --units to override)"))
        .collect()
}

fn median(mut v: Vec<f32>) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[v.len() / 2])
}

/// Writes the outputs of `reg` into `out`: the GLB, then the PLYs and the result file
/// (`mien_register::write_output_folder`, the folder the editor opens too).
fn write_outputs(
    sources: &[PathBuf],
    out: &Path,
    glb: Option<&Path>,
    fps: f32,
    reg: &Registration,
) -> anyhow::Result<Option<sequence_glb::SequenceGlbReport>> {
    // The result file is checked first: a result that cannot be written writes nothing.
    result_file::check_result(reg).context("the registration result is invalid")?;
    let report = match glb {
        Some(path) => Some({
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("cannot create the folder of {}", path.display()))?;
            }
            sequence_glb::write_sequence_glb(
                path,
                reg,
                &SequenceGlbOptions {
                    fps,
                    ..Default::default()
                },
            )
            .with_context(|| format!("cannot write {}", path.display()))?
        }),
        None => None,
    };
    mien_register::write_output_folder(out, reg, sources)
        .with_context(|| format!("cannot write the registration into {}", out.display()))?;
    Ok(report)
}

/// Several single-scan registrations as one (each frame with its own identity).
fn combine(parts: Vec<Registration>) -> Option<Registration> {
    let mut it = parts.into_iter();
    let mut all = it.next()?;
    for r in it {
        all.frames.extend(r.frames);
        let (a, b) = (&mut all.times, &r.times);
        a.load += b.load;
        a.localize += b.localize;
        a.initialize += b.initialize;
        a.fit += b.fit;
        a.refine += b.refine;
        a.output += b.output;
    }
    let f = all.frames.len() as f32;
    if f > 1.0 {
        let mut mean = vec![0.0f32; all.identity.len()];
        for fr in &all.frames {
            for (m, v) in mean.iter_mut().zip(&fr.identity) {
                *m += v / f;
            }
        }
        all.identity = mean;
    }
    all.temporal = None;
    Some(all)
}

/// Registers one job (loads, registers, writes); `threads` for the pipeline.
fn run_job(
    job: &Job,
    preloaded: Option<Loaded>,
    registrar: &Registrar,
    cmd: &RegisterCommand,
    threads: usize,
    sink: &ProgressSink,
    report: &Mutex<Vec<String>>,
) -> anyhow::Result<Registration> {
    let (inputs, notes) = match preloaded {
        Some(l) => l,
        None => load_frames(job, cmd.units)?,
    };
    if let Ok(mut r) = report.lock() {
        r.extend(notes.into_iter().map(|n| format!("note: {n}")));
    }
    let options = RegisterOptions {
        units: cmd.units,
        method: cmd.method,
        threads,
        ..Default::default()
    };
    let cancel = AtomicBool::new(false);
    let frames = inputs.len();
    let on_event = |e: &ProgressEvent| sink.event(&job.label, frames, e);
    let progress = Progress {
        on_event: &on_event,
        cancel: &cancel,
    };
    let result = registrar.register(&inputs, &options, &progress);
    sink.finish(&job.label);
    let reg = result.with_context(|| format!("{}: registration failed", job.label))?;
    if let Ok(mut r) = report.lock() {
        r.extend(unit_notes(job, &reg));
    }
    Ok(reg)
}

fn outcome_of(label: &str, reg: &Registration, seconds: f64) -> Outcome {
    Outcome {
        label: label.to_owned(),
        frames: reg.frames.len(),
        failed: 0,
        interpolated: reg
            .frames
            .iter()
            .filter(|f| f.quality.status == FrameStatus::Interpolated)
            .count(),
        median_scan_distance_mm: median(
            reg.frames
                .iter()
                .filter(|f| f.quality.status == FrameStatus::Ok)
                .map(|f| f.quality.median_scan_distance_mm)
                .filter(|d| d.is_finite())
                .collect(),
        ),
        seconds,
        skipped: false,
        error: None,
    }
}

fn failed_outcome(job: &Job, error: &anyhow::Error, seconds: f64) -> Outcome {
    Outcome {
        label: job.label.clone(),
        frames: job.frames.len(),
        failed: job.frames.len(),
        interpolated: 0,
        median_scan_distance_mm: None,
        seconds,
        skipped: false,
        error: Some(format!("{error:#}")),
    }
}

/// How many sequences a batch registers at once (each on one thread) — or one at a time
/// on every core. `MIEN_REGISTER_JOBS` overrides (1 or 2).
fn batch_parallelism() -> usize {
    std::env::var("MIEN_REGISTER_JOBS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&n| n >= 1)
        .unwrap_or(2)
}

/// Runs `mien register`.
pub fn run(cmd: &RegisterCommand, out: &mut dyn std::io::Write) -> anyhow::Result<()> {
    let started = Instant::now();
    let jobs = plan(cmd)?;
    // Loading every single scan first: an unreadable one fails before anything runs.
    let bundle_dir = resolve_bundle(&cmd.bundle);
    let sink = ProgressSink::new();
    let notes = Mutex::new(Vec::<String>::new());
    let mut outcomes: Vec<Outcome> = Vec::new();

    let (pending, done): (Vec<&Job>, Vec<&Job>) = jobs
        .iter()
        .partition(|j| !(cmd.batch && result_file::is_complete(&j.out)));
    for j in &done {
        outcomes.push(Outcome {
            label: j.label.clone(),
            frames: j.frames.len(),
            failed: 0,
            interpolated: 0,
            median_scan_distance_mm: None,
            seconds: 0.0,
            skipped: true,
            error: None,
        });
    }
    if !done.is_empty() {
        writeln!(
            out,
            "resuming: {} of {} sequences already registered in {} (skipped)",
            done.len(),
            jobs.len(),
            cmd.out.display()
        )?;
    }
    // Outside a batch, every input is read before the model opens: an unreadable scan
    // (or a sequence without one readable frame) fails before anything runs.
    let mut preloaded: Vec<Option<Loaded>> = Vec::new();
    if !cmd.batch {
        for j in &pending {
            preloaded.push(Some(load_frames(j, cmd.units)?));
        }
    }
    let mut take = |i: usize| preloaded.get_mut(i).and_then(Option::take);
    if pending.is_empty() {
        print_summary(out, &outcomes, started.elapsed().as_secs_f64())?;
        return Ok(());
    }

    let registrar = crate::editor::registration_job::open_registrar(&bundle_dir)?;
    let mut glb_lines = Vec::new();
    if cmd.batch {
        let parallel = batch_parallelism().min(pending.len());
        let threads = if parallel > 1 { 1 } else { 0 };
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<(usize, Outcome)>> = Mutex::new(Vec::new());
        std::thread::scope(|scope| {
            for _ in 0..parallel {
                scope.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(job) = pending.get(i) else { break };
                        let t0 = Instant::now();
                        let result = run_job(job, None, &registrar, cmd, threads, &sink, &notes)
                            .and_then(|reg| {
                                write_outputs(&job.frames, &job.out, None, cmd.fps, &reg)?;
                                Ok(reg)
                            });
                        let secs = t0.elapsed().as_secs_f64();
                        let outcome = match result {
                            Ok(reg) => outcome_of(&job.label, &reg, secs),
                            Err(e) => failed_outcome(job, &e, secs),
                        };
                        if let Ok(mut r) = results.lock() {
                            r.push((i, outcome));
                        }
                    }
                });
            }
        });
        let mut results = results.into_inner().unwrap_or_default();
        results.sort_by_key(|(i, _)| *i);
        outcomes.extend(results.into_iter().map(|(_, o)| o));
    } else if pending.len() == 1 {
        let job = pending[0];
        let t0 = Instant::now();
        let reg = run_job(job, take(0), &registrar, cmd, 0, &sink, &notes)?;
        let glb = write_outputs(&job.frames, &job.out, job.glb.as_deref(), cmd.fps, &reg)?;
        if let (Some(r), Some(path)) = (glb, &job.glb) {
            glb_lines.push(format!(
                "wrote {} ({} frames, {} DCT components as {} morph targets at {} fps; \
                 reconstruction error max {:.3} mm, median {:.3} mm)",
                path.display(),
                r.frames,
                r.components,
                r.morph_targets,
                cmd.fps,
                r.error.max_mm,
                r.error.median_mm
            ));
        }
        outcomes.push(outcome_of(&job.label, &reg, t0.elapsed().as_secs_f64()));
    } else {
        // Independent scans: each registered on its own, written together.
        let mut parts = Vec::new();
        let mut sources = Vec::new();
        let mut errors = Vec::new();
        for (i, job) in pending.iter().enumerate() {
            let t0 = Instant::now();
            match run_job(job, take(i), &registrar, cmd, 0, &sink, &notes) {
                Ok(reg) => {
                    outcomes.push(outcome_of(&job.label, &reg, t0.elapsed().as_secs_f64()));
                    sources.extend(job.frames.iter().cloned());
                    parts.push(reg);
                }
                Err(e) => {
                    outcomes.push(failed_outcome(job, &e, t0.elapsed().as_secs_f64()));
                    errors.push(e);
                }
            }
        }
        if let Some(all) = combine(parts) {
            write_outputs(&sources, &cmd.out, None, cmd.fps, &all)?;
        }
        if !errors.is_empty() {
            for line in notes.into_inner().unwrap_or_default() {
                writeln!(out, "{line}")?;
            }
            print_summary(out, &outcomes, started.elapsed().as_secs_f64())?;
            let first = errors.remove(0);
            return Err(first.context(format!(
                "{} of {} scans could not be registered",
                errors.len() + 1,
                pending.len()
            )));
        }
    }
    for line in notes.into_inner().unwrap_or_default() {
        writeln!(out, "{line}")?;
    }
    print_summary(out, &outcomes, started.elapsed().as_secs_f64())?;
    for line in glb_lines {
        writeln!(out, "{line}")?;
    }
    let failed: Vec<&Outcome> = outcomes.iter().filter(|o| o.error.is_some()).collect();
    if !failed.is_empty() {
        let list: Vec<String> = failed
            .iter()
            .map(|o| format!("{}: {}", o.label, o.error.as_deref().unwrap_or_default()))
            .collect();
        bail!(
            "{} of {} sequences failed (the others were written; run again to retry): {}",
            failed.len(),
            outcomes.len(),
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
        "\n{:<28} {:>7} {:>7} {:>13} {:>15} {:>11} {:>9}",
        "input", "frames", "failed", "interpolated", "median dist mm", "s / frame", "total s"
    )?;
    let row = |o: &Outcome| {
        let status = if o.skipped {
            " (already done)"
        } else if o.error.is_some() {
            " (FAILED)"
        } else {
            ""
        };
        let label: String = o.label.chars().take(28).collect();
        format!(
            "{:<28} {:>7} {:>7} {:>13} {:>15} {:>11} {:>9}{status}",
            label,
            o.frames,
            o.failed,
            o.interpolated,
            o.median_scan_distance_mm
                .map(|d| format!("{d:.3}"))
                .unwrap_or_else(|| "-".to_owned()),
            if o.skipped || o.frames == 0 {
                "-".to_owned()
            } else {
                format!("{:.3}", o.seconds / o.frames as f64)
            },
            if o.skipped {
                "-".to_owned()
            } else {
                format!("{:.1}", o.seconds)
            }
        )
    };
    for o in outcomes {
        writeln!(out, "{}", row(o))?;
    }
    if outcomes.len() > 1 {
        let ran: Vec<&Outcome> = outcomes.iter().filter(|o| !o.skipped).collect();
        let frames: usize = ran.iter().map(|o| o.frames).sum();
        let total = Outcome {
            label: "total".to_owned(),
            frames: outcomes.iter().map(|o| o.frames).sum(),
            failed: outcomes.iter().map(|o| o.failed).sum(),
            interpolated: outcomes.iter().map(|o| o.interpolated).sum(),
            median_scan_distance_mm: median(
                ran.iter()
                    .filter_map(|o| o.median_scan_distance_mm)
                    .collect(),
            ),
            seconds: total_s,
            skipped: false,
            error: None,
        };
        let mut line = row(&total);
        if frames > 0 {
            // Time per frame over the frames registered in this run (wall time).
            line = format!(
                "{:<28} {:>7} {:>7} {:>13} {:>15} {:>11} {:>9.1}",
                "total",
                total.frames,
                total.failed,
                total.interpolated,
                total
                    .median_scan_distance_mm
                    .map(|d| format!("{d:.3}"))
                    .unwrap_or_else(|| "-".to_owned()),
                format!("{:.3}", total_s / frames as f64),
                total_s
            );
        }
        writeln!(out, "{line}")?;
    }
    Ok(())
}
