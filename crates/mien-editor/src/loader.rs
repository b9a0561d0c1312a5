//! Background loading: mesh files are read (and rescaled) on worker threads so the UI
//! never blocks, with results coming back over a channel.

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Instant;

use anyhow::{Context as _, anyhow};

use crate::document::{MeshEntry, Slot, UnitSetting};

/// What a job has to produce.
#[derive(Debug, Clone)]
pub enum JobKind {
    /// Read a mesh file.
    OpenFile { path: PathBuf },
    /// Reinterpret an already loaded mesh in another unit (re-reads the file when the
    /// detected unit is not known).
    Rescale { entry: Arc<MeshEntry> },
}

/// One unit of background work.
#[derive(Debug, Clone)]
pub struct LoadRequest {
    /// Unique per request; results carry it back.
    pub job_id: u64,
    /// Which document slot the result goes to.
    pub slot: Slot,
    /// Unit setting to load / rescale with.
    pub units: UnitSetting,
    pub kind: JobKind,
}

impl LoadRequest {
    /// Short text for the spinner, e.g. "Loading scan.ply".
    pub fn describe(&self) -> String {
        match &self.kind {
            JobKind::OpenFile { path } => format!("Loading {}", display_name(path)),
            JobKind::Rescale { entry } => {
                format!("Rescaling {} ({})", entry.name, self.units.label())
            }
        }
    }
}

/// The result of one request.
#[derive(Debug)]
pub struct LoadOutcome {
    pub request: LoadRequest,
    pub result: anyhow::Result<MeshEntry>,
}

/// The file name of `path` for messages (falls back to the whole path).
pub fn display_name(path: &std::path::Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Runs a request on the calling thread. Never panics: a panic inside the mesh code is
/// turned into an error.
pub fn run_request(request: &LoadRequest) -> anyhow::Result<MeshEntry> {
    let started = Instant::now();
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| run_request_inner(request)))
        .unwrap_or_else(|panic| {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_owned());
            Err(anyhow!("internal error while loading: {msg}"))
        });
    result.map(|mut entry| {
        entry.load_time = started.elapsed();
        entry
    })
}

fn run_request_inner(request: &LoadRequest) -> anyhow::Result<MeshEntry> {
    match &request.kind {
        JobKind::OpenFile { path } => crate::mesh_io::load_file(path, request.units)
            .with_context(|| format!("Could not open {}", display_name(path))),
        JobKind::Rescale { entry } => {
            match request.units.resolve(entry.units.detected) {
                Some(unit) => Ok(entry.rescaled(request.units, unit)),
                // Detection result unknown: ask the loader again.
                None => match entry.path() {
                    Some(path) => crate::mesh_io::load_file(path, request.units)
                        .with_context(|| format!("Could not reload {}", display_name(path))),
                    None => Err(anyhow!(
                        "{} has no detected unit and no file to reload",
                        entry.name
                    )),
                },
            }
        }
    }
}

/// A job still running.
#[derive(Debug, Clone)]
pub struct InFlight {
    pub job_id: u64,
    pub label: String,
    pub started: Instant,
}

/// Spawns worker threads and collects their results.
#[derive(Debug)]
pub struct Loader {
    tx: Sender<LoadOutcome>,
    rx: Receiver<LoadOutcome>,
    in_flight: Vec<InFlight>,
}

impl Default for Loader {
    fn default() -> Self {
        let (tx, rx) = channel();
        Self {
            tx,
            rx,
            in_flight: Vec::new(),
        }
    }
}

impl Loader {
    /// Starts `request` on a new thread. `repaint` is called when it finishes so the
    /// UI wakes up (pass `ctx.request_repaint`).
    pub fn spawn(&mut self, request: LoadRequest, repaint: impl Fn() + Send + 'static) {
        self.in_flight.push(InFlight {
            job_id: request.job_id,
            label: request.describe(),
            started: Instant::now(),
        });
        let tx = self.tx.clone();
        let spawned = std::thread::Builder::new()
            .name(format!("mien-load-{}", request.job_id))
            .spawn({
                let request = request.clone();
                move || {
                    let result = run_request(&request);
                    // The receiver only disappears when the app shuts down.
                    let _ = tx.send(LoadOutcome { request, result });
                    repaint();
                }
            });
        if let Err(e) = spawned {
            let _ = self.tx.send(LoadOutcome {
                request,
                result: Err(anyhow!(e).context("could not start a loader thread")),
            });
        }
    }

    /// Results that arrived since the last call.
    pub fn poll(&mut self) -> Vec<LoadOutcome> {
        let done: Vec<LoadOutcome> = self.rx.try_iter().collect();
        self.in_flight
            .retain(|j| !done.iter().any(|d| d.request.job_id == j.job_id));
        done
    }

    /// Jobs still running, oldest first.
    pub fn in_flight(&self) -> &[InFlight] {
        &self.in_flight
    }

    pub fn is_busy(&self) -> bool {
        !self.in_flight.is_empty()
    }
}
