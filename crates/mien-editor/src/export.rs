//! Export of a face as a blendshape rig (GLB: base face + one morph target per preset)
//! or OBJ, through `mien-rig`, on a background thread. A GLB carries the face's normal
//! map (8-bit PNG, `normalTexture.scale` = the view's strength) when one is given
//! ([`ExportRequest::normal_map`], from [`crate::commands::Editor::export_normal_map`]). The export opens its own copy of
//! the bundle (the model worker keeps serving the sliders meanwhile); progress and the
//! result are shown in the status bar.
//!
//! Must not depend on egui or the GPU; the UI shows its progress.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use mien_model::{Bundle, BundleOptions, Codes};
use mien_rig::{BakeOptions, RigGlbOptions, RigObjOptions};

/// Which file is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportKind {
    /// GLB with morph targets (one per preset).
    Glb,
    /// OBJ of the face.
    Obj,
}

impl ExportKind {
    pub fn extension(self) -> &'static str {
        match self {
            ExportKind::Glb => "glb",
            ExportKind::Obj => "obj",
        }
    }

    pub fn dialog_title(self) -> &'static str {
        match self {
            ExportKind::Glb => "Export GLB (blendshape rig)",
            ExportKind::Obj => "Export OBJ",
        }
    }

    pub fn filter_name(self) -> &'static str {
        match self {
            ExportKind::Glb => "glTF binary (.glb)",
            ExportKind::Obj => "Wavefront OBJ (.obj)",
        }
    }
}

/// One export to run.
#[derive(Debug, Clone)]
pub struct ExportRequest {
    pub kind: ExportKind,
    pub path: PathBuf,
    /// The bundle folder of the model.
    pub bundle_dir: PathBuf,
    /// The codes of the face to export.
    pub codes: Codes,
    /// Evaluate with ONNX Runtime (else the native decoder, where the bundle has one).
    pub onnx_runtime: bool,
    pub bake: BakeOptions,
    /// The face's detail layer, put on the base and every target.
    pub detail: Option<std::sync::Arc<crate::detail_layer::DetailLayer>>,
    /// The face's normal map and its strength (`normalTexture.scale`), GLB only.
    pub normal_map: Option<(std::sync::Arc<crate::normal_map_layer::NormalMapLayer>, f32)>,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportSummary {
    pub paths: Vec<PathBuf>,
    pub targets: usize,
    pub elapsed: Duration,
    pub warnings: Vec<String>,
}

impl ExportSummary {
    /// One line for the status bar.
    pub fn describe(&self) -> String {
        let first = self
            .paths
            .first()
            .map(|p| crate::loader::display_name(p))
            .unwrap_or_default();
        format!(
            "Exported {first} ({} morph targets) in {:.1} s",
            self.targets,
            self.elapsed.as_secs_f32()
        )
    }
}

/// Adds the extension when the path has none (dialogs often leave it out).
pub fn with_extension(path: &Path, kind: ExportKind) -> PathBuf {
    match path.extension() {
        Some(_) => path.to_path_buf(),
        None => path.with_extension(kind.extension()),
    }
}

/// Bakes and writes the export on the calling thread.
pub fn run_export(request: &ExportRequest) -> anyhow::Result<ExportSummary> {
    let started = Instant::now();
    let use_ort = request.onnx_runtime && mien_model::init_onnx_runtime().is_ok();
    let options = BundleOptions {
        onnx_runtime: use_ort,
        load_encoder: false,
        ..BundleOptions::default()
    };
    let mut bundle = Bundle::open_with(&request.bundle_dir, &options).with_context(|| {
        format!(
            "could not open the model bundle {}",
            request.bundle_dir.display()
        )
    })?;
    let mut rig = mien_rig::bake_rig(&mut bundle, &request.codes, &request.bake)
        .context("could not bake the blendshape rig")?;
    if let Some(detail) = &request.detail {
        mien_rig::add_detail_layer(&mut rig, detail.displacement_mm())
            .with_context(|| format!("could not add the detail layer {}", detail.name))?;
    }
    let paths = match request.kind {
        ExportKind::Glb => {
            let mut glb = RigGlbOptions::default();
            if let Some((layer, scale)) = &request.normal_map {
                let png = layer.map.to_png8().with_context(|| {
                    format!("could not encode the normal map {} for the GLB", layer.name)
                })?;
                glb.normal_map = Some(mien_rig::mien_gltf::NormalMap { png, scale: *scale });
            }
            mien_rig::write_rig_glb(&rig, &request.path, &glb)?;
            vec![request.path.clone()]
        }
        ExportKind::Obj => mien_rig::write_rig_obj(&rig, &request.path, &RigObjOptions::default())?,
    };
    Ok(ExportSummary {
        paths,
        targets: match request.kind {
            ExportKind::Glb => rig.targets.len(),
            ExportKind::Obj => 0,
        },
        elapsed: started.elapsed(),
        warnings: rig.warnings,
    })
}

/// An export running on its own thread.
#[derive(Debug)]
pub struct ExportJob {
    pub label: String,
    pub started: Instant,
    rx: Receiver<anyhow::Result<ExportSummary>>,
}

impl ExportJob {
    /// Starts `request`; `repaint` is called when it is done.
    pub fn spawn(
        request: ExportRequest,
        repaint: impl Fn() + Send + 'static,
    ) -> anyhow::Result<Self> {
        let label = format!("Exporting {}", crate::loader::display_name(&request.path));
        let (tx, rx) = channel();
        std::thread::Builder::new()
            .name("mien-export".to_owned())
            .spawn(move || {
                let result =
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_export(&request)))
                        .unwrap_or_else(|_| Err(anyhow::anyhow!("internal error while exporting")));
                let _ = tx.send(result);
                repaint();
            })
            .context("could not start the export thread")?;
        Ok(Self {
            label,
            started: Instant::now(),
            rx,
        })
    }

    /// The result once the export has finished.
    pub fn poll(&self) -> Option<anyhow::Result<ExportSummary>> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                Some(Err(anyhow::anyhow!("the export thread stopped")))
            }
        }
    }
}
