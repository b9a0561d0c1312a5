//! Native file dialogs, each on its own thread so the UI keeps drawing: open a mesh or
//! session or a face photo, pick a bundle folder, save a session, choose an export file.
//!
//! Must not touch the editor: results go back to the app.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::time::{Duration, Instant};

use anyhow::Context as _;

use crate::editor::document::Slot;
use crate::editor::export::ExportKind;

/// File extensions the mesh loaders understand.
pub const MESH_EXTENSIONS: [&str; 4] = ["obj", "ply", "glb", "gltf"];

/// What a dialog is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DialogPurpose {
    /// Open a mesh (into the slot) or a session file.
    Open(Slot),
    /// Pick a model bundle folder.
    OpenBundle,
    /// Choose where to save the session.
    SaveSession,
    /// Choose the export file.
    Export(ExportKind),
    /// Pick a folder to register: the frames of a scan sequence, or a registration's
    /// output folder to show.
    OpenScanFolder,
    /// Choose where to write the registered sequence as GLB.
    ExportSequenceGlb,
    /// Open a face photo for the Photo tool.
    OpenImage,
}

/// What a finished dialog returned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DialogResult {
    Picked(PathBuf),
    Cancelled,
    /// The dialog returned at once without a file: no dialog is available here (no
    /// desktop portal); the app offers the path field instead.
    Unavailable,
}

/// A dialog running on its own thread.
#[derive(Debug)]
pub struct PendingDialog {
    pub purpose: DialogPurpose,
    started: Instant,
    rx: Receiver<Option<PathBuf>>,
}

impl PendingDialog {
    /// Shows the dialog for `purpose`; `suggested` is the file name (save dialogs) or
    /// start folder.
    pub fn spawn(purpose: DialogPurpose, suggested: Option<PathBuf>) -> anyhow::Result<Self> {
        let (tx, rx) = channel();
        std::thread::Builder::new()
            .name("mien-file-dialog".to_owned())
            .spawn(move || {
                let mut dialog = rfd::FileDialog::new();
                if let Some(s) = &suggested {
                    if s.is_dir() {
                        dialog = dialog.set_directory(s);
                    } else {
                        if let Some(parent) = s.parent().filter(|p| p.is_dir()) {
                            dialog = dialog.set_directory(parent);
                        }
                        if let Some(name) = s.file_name() {
                            dialog = dialog.set_file_name(name.to_string_lossy());
                        }
                    }
                }
                let picked = match purpose {
                    DialogPurpose::Open(_) => dialog
                        .set_title("Open mesh or session")
                        .add_filter(
                            "Meshes and sessions",
                            &["obj", "ply", "glb", "gltf", "json"],
                        )
                        .add_filter("Meshes (OBJ, PLY, GLB, glTF)", &MESH_EXTENSIONS)
                        .add_filter("mien sessions (.mien.json)", &["json"])
                        .add_filter("All files", &["*"])
                        .pick_file(),
                    DialogPurpose::OpenBundle => {
                        dialog.set_title("Open a model bundle folder").pick_folder()
                    }
                    DialogPurpose::SaveSession => dialog
                        .set_title("Save session")
                        .add_filter("mien sessions (.mien.json)", &["json"])
                        .save_file(),
                    DialogPurpose::Export(kind) => dialog
                        .set_title(kind.dialog_title())
                        .add_filter(kind.filter_name(), &[kind.extension()])
                        .save_file(),
                    DialogPurpose::OpenScanFolder => dialog
                        .set_title("Open a folder of scan frames or a registration")
                        .pick_folder(),
                    DialogPurpose::OpenImage => dialog
                        .set_title("Open a face photo")
                        .add_filter("Images", &crate::editor::photo_job::PHOTO_EXTENSIONS)
                        .add_filter("All files", &["*"])
                        .pick_file(),
                    DialogPurpose::ExportSequenceGlb => dialog
                        .set_title("Export the registered sequence (GLB)")
                        .add_filter("glTF binary (.glb)", &["glb"])
                        .save_file(),
                };
                let _ = tx.send(picked);
            })
            .context("could not start the file dialog")?;
        Ok(Self {
            purpose,
            started: Instant::now(),
            rx,
        })
    }

    /// The result once the dialog has closed.
    pub fn poll(&self) -> Option<DialogResult> {
        match self.rx.try_recv() {
            Ok(Some(path)) => Some(DialogResult::Picked(path)),
            // A dialog that "returns" within half a second was never shown.
            Ok(None) if self.started.elapsed() < Duration::from_millis(500) => {
                Some(DialogResult::Unavailable)
            }
            Ok(None) => Some(DialogResult::Cancelled),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(DialogResult::Unavailable),
        }
    }
}
