//! A registration running on its own thread: the editor's Register tool. It loads the
//! scans, runs [`mien_register::Registrar::register`] (thesis ch. 4) with progress and
//! cancel, writes the output folder (`mien_register::write_output_folder`, the same files
//! as `mien register`) and hands back a [`RegistrationView`]. The prepared registrar is
//! kept between runs, so a second registration does not reopen the bundle.
//!
//! Must not depend on egui or the GPU; the UI shows the progress and the result.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow, bail};
use mien_register::{FrameInput, Method, Progress, ProgressEvent, RegisterOptions, Registrar};

use crate::document::UnitSetting;
use crate::registration::RegistrationView;

/// What to register.
#[derive(Debug, Clone)]
pub struct RegistrationRequest {
    /// The multilinear bundle with an encoder (`ict-mae`).
    pub bundle_dir: PathBuf,
    /// One scan, or the frames of a sequence in time order.
    pub scans: Vec<PathBuf>,
    pub units: UnitSetting,
    pub method: Method,
    /// Where the PLYs and `registration.json` go.
    pub out: PathBuf,
}

impl RegistrationRequest {
    /// "scan.ply" or "seq_00 (40 frames)".
    pub fn label(&self) -> String {
        match self.scans.as_slice() {
            [one] => crate::loader::display_name(one),
            many => {
                let folder = many
                    .first()
                    .and_then(|p| p.parent())
                    .map(crate::loader::display_name)
                    .unwrap_or_else(|| "sequence".to_owned());
                format!("{folder} ({} frames)", many.len())
            }
        }
    }
}

/// A prepared registrar and the bundle it was made from.
#[derive(Clone)]
pub struct CachedRegistrar {
    pub bundle_dir: PathBuf,
    pub registrar: Arc<Registrar>,
}

impl std::fmt::Debug for CachedRegistrar {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CachedRegistrar")
            .field("bundle_dir", &self.bundle_dir)
            .finish_non_exhaustive()
    }
}

/// What the job reports as it goes.
#[derive(Debug, Clone, Default)]
pub struct JobProgress {
    /// 0..=1.
    pub fraction: f32,
    /// The latest line ("frame_0007.ply: initialised").
    pub message: String,
    /// The latest line about each frame.
    pub frames: Vec<String>,
}

/// A finished registration.
#[derive(Debug)]
pub struct RegistrationDone {
    pub view: RegistrationView,
    /// Loader notes (unreadable frames that were interpolated, implausible sizes).
    pub notes: Vec<String>,
    pub elapsed: Duration,
}

/// A registration in flight.
pub struct RegistrationJob {
    pub label: String,
    pub started: Instant,
    pub frame_count: usize,
    cancel: Arc<AtomicBool>,
    progress: Arc<Mutex<JobProgress>>,
    rx: Receiver<(anyhow::Result<RegistrationDone>, Option<CachedRegistrar>)>,
}

impl std::fmt::Debug for RegistrationJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RegistrationJob")
            .field("label", &self.label)
            .finish_non_exhaustive()
    }
}

impl RegistrationJob {
    /// Starts `request` on its own thread, reusing `cached` when it was prepared from the
    /// same bundle; `repaint` is called on every progress event and at the end.
    pub fn spawn(
        request: RegistrationRequest,
        cached: Option<CachedRegistrar>,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> anyhow::Result<Self> {
        if request.scans.is_empty() {
            bail!("there is no scan to register");
        }
        let label = request.label();
        let frame_count = request.scans.len();
        let cancel = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(Mutex::new(JobProgress {
            frames: vec![String::new(); frame_count],
            ..JobProgress::default()
        }));
        let (tx, rx) = channel();
        let (job_cancel, job_progress) = (Arc::clone(&cancel), Arc::clone(&progress));
        std::thread::Builder::new()
            .name("mien-register".to_owned())
            .spawn(move || {
                let mut registrar = cached.filter(|c| c.bundle_dir == request.bundle_dir);
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run_registration(
                        &request,
                        &mut registrar,
                        &job_cancel,
                        &job_progress,
                        &repaint,
                    )
                }))
                .unwrap_or_else(|_| Err(anyhow!("internal error while registering")));
                let _ = tx.send((result, registrar));
                repaint();
            })
            .context("could not start the registration thread")?;
        Ok(Self {
            label,
            started: Instant::now(),
            frame_count,
            cancel,
            progress,
            rx,
        })
    }

    /// Asks the registration to stop at its next check (within a frame's stage).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelling(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// The progress so far.
    pub fn progress(&self) -> JobProgress {
        self.progress.lock().map(|p| p.clone()).unwrap_or_default()
    }

    /// The result once the job has finished, with the registrar to keep for the next run.
    #[allow(clippy::type_complexity)]
    pub fn poll(&self) -> Option<(anyhow::Result<RegistrationDone>, Option<CachedRegistrar>)> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                Some((Err(anyhow!("the registration thread stopped")), None))
            }
        }
    }

    /// Blocks until the job ends (tests, headless use).
    #[allow(clippy::type_complexity)]
    pub fn wait(
        &self,
        timeout: Duration,
    ) -> anyhow::Result<(anyhow::Result<RegistrationDone>, Option<CachedRegistrar>)> {
        self.rx
            .recv_timeout(timeout)
            .map_err(|_| anyhow!("the registration did not finish in {timeout:?}"))
    }
}

/// Runs `request` on the calling thread.
pub fn run_registration(
    request: &RegistrationRequest,
    cached: &mut Option<CachedRegistrar>,
    cancel: &AtomicBool,
    progress: &Mutex<JobProgress>,
    repaint: &(dyn Fn() + Sync),
) -> anyhow::Result<RegistrationDone> {
    let started = Instant::now();
    let registrar = match cached {
        Some(c) => Arc::clone(&c.registrar),
        None => {
            let r = Arc::new(open_registrar(&request.bundle_dir)?);
            *cached = Some(CachedRegistrar {
                bundle_dir: request.bundle_dir.clone(),
                registrar: Arc::clone(&r),
            });
            r
        }
    };
    let sequence = request.scans.len() > 1;
    let mut inputs = Vec::with_capacity(request.scans.len());
    let mut notes = Vec::new();
    for path in &request.scans {
        if cancel.load(Ordering::Relaxed) {
            bail!("registration cancelled");
        }
        match mien_register::load_scan(path, request.units.choice()) {
            Ok(scan) => {
                notes.extend(scan.warnings.iter().map(|w| format!("{}: {w}", scan.name)));
                inputs.push(FrameInput::Scan(Box::new(scan)));
            }
            Err(e) if sequence => {
                let name = crate::loader::display_name(path);
                notes.push(format!(
                    "{name}: unusable, interpolated from its neighbours: {e}"
                ));
                inputs.push(FrameInput::Unusable {
                    name,
                    reason: e.to_string(),
                });
            }
            Err(e) => {
                return Err(anyhow::Error::new(e).context(format!(
                    "{} cannot be registered",
                    crate::loader::display_name(path)
                )));
            }
        }
    }
    let options = RegisterOptions {
        units: request.units.choice(),
        method: request.method,
        ..RegisterOptions::default()
    };
    let on_event = |e: &ProgressEvent| {
        if let Ok(mut p) = progress.lock() {
            p.fraction = e.fraction;
            p.message.clone_from(&e.message);
            if let Some(slot) = e.frame.and_then(|t| p.frames.get_mut(t)) {
                slot.clone_from(&e.message);
            }
        }
        repaint();
    };
    let reg = registrar
        .register(
            &inputs,
            &options,
            &Progress {
                on_event: &on_event,
                cancel,
            },
        )
        .map_err(|e| match e {
            mien_register::RegisterError::Cancelled => anyhow!("registration cancelled"),
            other => anyhow::Error::new(other).context("registration failed"),
        })?;
    mien_register::write_output_folder(&request.out, &reg, &request.scans).with_context(|| {
        format!(
            "could not write the registration into {}",
            request.out.display()
        )
    })?;
    let scans: Vec<Option<&mien_register::Scan>> = inputs
        .iter()
        .map(|f| match f {
            FrameInput::Scan(s) => Some(s.as_ref()),
            FrameInput::Unusable { .. } => None,
        })
        .collect();
    let view = RegistrationView::from_registration(
        Arc::new(reg),
        &scans,
        request.scans.clone(),
        request.units,
        Some(request.out.clone()),
    )?;
    Ok(RegistrationDone {
        view,
        notes,
        elapsed: started.elapsed(),
    })
}

/// Opens the bundle with ONNX Runtime (its encoder needs it) and prepares it.
pub fn open_registrar(dir: &std::path::Path) -> anyhow::Result<Registrar> {
    mien_model::init_onnx_runtime()
        .context("registration needs ONNX Runtime for the model's encoder")?;
    let bundle = mien_model::Bundle::open(dir)
        .with_context(|| format!("could not open the model bundle {}", dir.display()))?;
    Registrar::new(bundle)
        .with_context(|| format!("the model bundle {} cannot register scans", dir.display()))
}

/// A fresh output folder for a registration under `root`
/// (`<root>/<label>-<unix seconds>[-n]`).
pub fn new_output_folder(root: &std::path::Path, label: &str) -> PathBuf {
    let clean: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(48)
        .collect();
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut dir = root.join(format!("{clean}-{secs}"));
    let mut n = 1;
    while dir.exists() {
        dir = root.join(format!("{clean}-{secs}-{n}"));
        n += 1;
    }
    dir
}
