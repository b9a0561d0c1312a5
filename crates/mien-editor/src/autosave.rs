//! Autosave: after every edit the session is written atomically to a per-user file, so
//! a crash loses at most the last edit; the next start offers to restore it.
//!
//! Path: `$MIEN_AUTOSAVE` if set, else `$XDG_STATE_HOME/mien/autosave.mien.json`, else
//! `~/.local/state/mien/autosave.mien.json`. The session is taken on the UI thread (its
//! parts copied: a face's normal map is a PNG text of about 1.6 MB, encoded once per map)
//! and serialised and written by a writer thread that always writes the newest session
//! (older pending ones are dropped), through a temporary file and a rename. A clean exit removes the
//! file; at start an existing file is moved to `autosave.previous.mien.json` and offered
//! for restore (so that new edits do not overwrite what is being offered).
//!
//! Must not depend on egui or the GPU.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

use anyhow::Context as _;

use crate::commands::Editor;
use crate::session::{SessionFile, write_text_atomically};

/// Environment variable naming the autosave file.
pub const AUTOSAVE_VAR: &str = "MIEN_AUTOSAVE";
/// File name of the autosave inside the state folder.
pub const AUTOSAVE_FILE: &str = "autosave.mien.json";
/// File the previous run's autosave is moved to at start.
pub const PREVIOUS_FILE: &str = "autosave.previous.mien.json";

/// The per-user autosave path (see the module docs); `None` without a home folder.
pub fn default_autosave_path() -> Option<PathBuf> {
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    if let Some(p) = var(AUTOSAVE_VAR) {
        return Some(PathBuf::from(p));
    }
    let state = var("XDG_STATE_HOME")
        .map(PathBuf::from)
        .or_else(|| var("HOME").map(|h| PathBuf::from(h).join(".local").join("state")))?;
    Some(state.join("mien").join(AUTOSAVE_FILE))
}

/// Where the previous run's autosave goes while it is offered.
pub fn previous_path(autosave: &Path) -> PathBuf {
    autosave.with_file_name(PREVIOUS_FILE)
}

/// An autosave of an earlier run that was not closed cleanly.
#[derive(Debug, Clone)]
pub struct Recovered {
    /// Where it lies now (moved aside).
    pub path: PathBuf,
    pub session: SessionFile,
}

/// Looks for an autosave left by a run that did not exit cleanly; moves it aside and
/// returns it. A file that cannot be parsed is kept aside and reported.
pub fn take_recovered(autosave: &Path) -> anyhow::Result<Option<Recovered>> {
    let previous = previous_path(autosave);
    if autosave.is_file() {
        std::fs::rename(autosave, &previous)
            .with_context(|| format!("could not move the autosave {} aside", autosave.display()))?;
    } else if !previous.is_file() {
        return Ok(None);
    }
    let session = SessionFile::read(&previous)
        .with_context(|| format!("the autosaved session {} is damaged", previous.display()))?;
    Ok(Some(Recovered {
        path: previous,
        session,
    }))
}

/// Options of the autosave writer.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AutosaveOptions {
    /// Where to write; `None` disables autosave.
    pub path: Option<PathBuf>,
}

enum Job {
    /// The session to serialise and write (serialised on the writer thread: a face's
    /// normal map makes it megabytes of JSON).
    Write(Box<SessionFile>),
    Remove,
    /// Reply once everything before has been written.
    Flush(Sender<()>),
}

/// Writes the session whenever the editor's revision changed.
#[derive(Debug)]
pub struct Autosave {
    path: Option<PathBuf>,
    jobs: Option<Sender<Job>>,
    results: Option<Receiver<Result<(), String>>>,
    thread: Option<JoinHandle<()>>,
    saved_revision: Option<u64>,
    /// The last write error (shown once per distinct message).
    last_error: Option<String>,
}

impl Autosave {
    pub fn new(options: &AutosaveOptions) -> Self {
        let Some(path) = options.path.clone() else {
            return Self::disabled();
        };
        let (job_tx, job_rx) = channel::<Job>();
        let (res_tx, res_rx) = channel();
        let thread_path = path.clone();
        let thread = std::thread::Builder::new()
            .name("mien-autosave".to_owned())
            .spawn(move || writer_main(&thread_path, &job_rx, &res_tx));
        match thread {
            Ok(handle) => Self {
                path: Some(path),
                jobs: Some(job_tx),
                results: Some(res_rx),
                thread: Some(handle),
                saved_revision: None,
                last_error: None,
            },
            Err(e) => {
                log::error!("could not start the autosave thread: {e}");
                Self::disabled()
            }
        }
    }

    /// An autosave that writes nothing.
    pub fn disabled() -> Self {
        Self {
            path: None,
            jobs: None,
            results: None,
            thread: None,
            saved_revision: None,
            last_error: None,
        }
    }

    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// Marks the editor's current revision as saved without writing (the state at start).
    pub fn mark_saved(&mut self, editor: &Editor) {
        self.saved_revision = Some(editor.revision);
    }

    /// Writes the session if the editor changed since the last call. Returns whether a
    /// write was queued.
    pub fn update(&mut self, editor: &Editor, camera: Option<&mien_render::OrbitCamera>) -> bool {
        let Some(jobs) = &self.jobs else {
            return false;
        };
        if self.saved_revision == Some(editor.revision) {
            return false;
        }
        let Some(session) = SessionFile::from_editor(editor, camera) else {
            return false;
        };
        self.saved_revision = Some(editor.revision);
        jobs.send(Job::Write(Box::new(session))).is_ok()
    }

    /// Errors of finished writes since the last call (each distinct message once).
    pub fn poll_errors(&mut self) -> Vec<String> {
        let Some(results) = &self.results else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for r in results.try_iter() {
            match r {
                Ok(()) => self.last_error = None,
                Err(e) => {
                    if self.last_error.as_ref() != Some(&e) {
                        out.push(e.clone());
                    }
                    self.last_error = Some(e);
                }
            }
        }
        out
    }

    /// Waits until every queued write is on disk.
    pub fn flush(&self) {
        if let Some(jobs) = &self.jobs {
            let (tx, rx) = channel();
            if jobs.send(Job::Flush(tx)).is_ok() {
                let _ = rx.recv_timeout(std::time::Duration::from_secs(10));
            }
        }
    }

    /// Clean exit: removes the autosave file (nothing to restore next time).
    pub fn remove(&self) {
        if let Some(jobs) = &self.jobs {
            let _ = jobs.send(Job::Remove);
        }
        self.flush();
    }
}

impl Drop for Autosave {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn writer_main(path: &Path, jobs: &Receiver<Job>, results: &Sender<Result<(), String>>) {
    while let Ok(first) = jobs.recv() {
        let mut batch = vec![first];
        batch.extend(jobs.try_iter());
        // Only the newest text matters; flushes and removals keep their order.
        let newest_write = batch.iter().rposition(|j| matches!(j, Job::Write(_)));
        for (i, job) in batch.into_iter().enumerate() {
            match job {
                Job::Write(session) if Some(i) == newest_write => {
                    let result = session
                        .to_json()
                        .map_err(|e| format!("could not autosave: {e}"))
                        .and_then(|text| write(path, &text));
                    let _ = results.send(result);
                }
                Job::Write(_) => {}
                Job::Remove => {
                    let _ = std::fs::remove_file(path);
                }
                Job::Flush(reply) => {
                    let _ = reply.send(());
                }
            }
        }
    }
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    if let Some(parent) = path.parent()
        && !parent.as_os_str().is_empty()
    {
        std::fs::create_dir_all(parent)
            .map_err(|e| format!("could not create {}: {e}", parent.display()))?;
    }
    write_text_atomically(path, text)
        .map_err(|e| format!("could not autosave to {}: {e}", path.display()))
}
