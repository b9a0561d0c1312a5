//! The model worker thread: it owns the [`Bundle`] and turns latent codes into vertex positions off the UI thread.
//!
//! The UI sends the latest codes with [`ModelWorker::request`]; the worker always
//! evaluates only the newest request (older ones still queued are dropped), decodes into
//! a buffer it reuses, recomputes normals and sends the positions back as a
//! [`ModelEvent::Decoded`]. Positions are millimetres in template vertex order.
//!
//! Must not depend on egui or the editor's commands.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, TryRecvError, channel};
use std::time::Duration;

use anyhow::{Context as _, anyhow, bail};
use glam::Vec3;
use mien_model::{Bundle, BundleOptions, Codes};

use crate::editor::detail_layer::DetailLayer;
use crate::editor::document::{MeshEntry, MeshSource, UnitInfo};
use crate::editor::faces::ModelInfo;

/// Options of the model worker.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelOptions {
    /// Use ONNX Runtime for decoding (falls back to the native multilinear decoder when
    /// ONNX Runtime cannot be loaded).
    pub onnx_runtime: bool,
    /// Slider range in prior standard deviations.
    pub slider_sigma: f32,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            onnx_runtime: true,
            slider_sigma: 3.0,
        }
    }
}

/// A message from the worker.
#[derive(Debug)]
pub enum ModelEvent {
    /// The bundle opened; `entry` is the template with the prior-mean face decoded.
    Opened {
        info: Arc<ModelInfo>,
        entry: MeshEntry,
        codes: Codes,
    },
    /// The bundle could not be opened (the worker has stopped).
    OpenFailed(anyhow::Error),
    /// Positions of face slot `face` for request `generation`.
    Decoded {
        face: usize,
        generation: u64,
        positions: Vec<Vec3>,
        normals: Vec<Vec3>,
    },
    /// Request `generation` could not be evaluated (the face stays as it was).
    DecodeFailed {
        face: usize,
        generation: u64,
        error: anyhow::Error,
    },
}

struct DecodeRequest {
    face: usize,
    generation: u64,
    codes: Codes,
    /// Added along the normals after decoding (the face's detail layer).
    detail: Option<Arc<DetailLayer>>,
}

/// Handle on the model worker thread; dropping it stops the thread.
#[derive(Debug)]
pub struct ModelWorker {
    requests: Sender<DecodeRequest>,
    /// Position/normal vectors the UI is done with, reused for the next results.
    recycle: Sender<(Vec<Vec3>, Vec<Vec3>)>,
    events: Receiver<ModelEvent>,
    next_generation: u64,
    /// Newest generation requested per face slot.
    latest_per_face: Vec<u64>,
}

impl std::fmt::Debug for DecodeRequest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DecodeRequest")
            .field("generation", &self.generation)
            .finish_non_exhaustive()
    }
}

impl ModelWorker {
    /// Starts a worker that opens the bundle in `dir`. `repaint` is called after each
    /// event so the UI wakes up.
    pub fn spawn(
        dir: PathBuf,
        options: ModelOptions,
        repaint: impl Fn() + Send + 'static,
    ) -> anyhow::Result<Self> {
        let (req_tx, req_rx) = channel::<DecodeRequest>();
        let (ev_tx, ev_rx) = channel::<ModelEvent>();
        let (recycle_tx, recycle_rx) = channel();
        std::thread::Builder::new()
            .name("mien-model".to_owned())
            .spawn(move || {
                let channels = WorkerChannels {
                    requests: req_rx,
                    events: ev_tx,
                    recycle: recycle_rx,
                };
                worker_main(&dir, &options, &channels, &repaint);
            })
            .context("could not start the model worker thread")?;
        Ok(Self {
            requests: req_tx,
            recycle: recycle_tx,
            events: ev_rx,
            next_generation: 0,
            latest_per_face: Vec::new(),
        })
    }

    /// Asks for `codes` of face slot 0 to be evaluated; returns the request's generation.
    pub fn request(&mut self, codes: Codes) -> anyhow::Result<u64> {
        self.request_face(0, codes)
    }

    /// Asks for `codes` of face slot `face` to be evaluated; the newest request of each
    /// slot wins. Returns the request's generation (unique over all slots).
    pub fn request_face(&mut self, face: usize, codes: Codes) -> anyhow::Result<u64> {
        self.request_face_with_detail(face, codes, None)
    }

    /// [`Self::request_face`] with the face's detail layer added along the decoded normals.
    pub fn request_face_with_detail(
        &mut self,
        face: usize,
        codes: Codes,
        detail: Option<Arc<DetailLayer>>,
    ) -> anyhow::Result<u64> {
        self.next_generation += 1;
        let generation = self.next_generation;
        self.requests
            .send(DecodeRequest {
                face,
                generation,
                codes,
                detail,
            })
            .map_err(|_| anyhow!("the model worker has stopped"))?;
        if self.latest_per_face.len() <= face {
            self.latest_per_face.resize(face + 1, 0);
        }
        self.latest_per_face[face] = generation;
        Ok(generation)
    }

    /// The newest generation requested for face slot `face` (0 when none).
    pub fn latest_generation_of(&self, face: usize) -> u64 {
        self.latest_per_face.get(face).copied().unwrap_or(0)
    }

    /// Hands back the vectors of a [`ModelEvent::Decoded`] once they are on the GPU, so
    /// the worker reuses them instead of allocating.
    pub fn recycle(&self, positions: Vec<Vec3>, normals: Vec<Vec3>) {
        // A stopped worker needs nothing back.
        let _ = self.recycle.send((positions, normals));
    }

    /// The generation of the newest request.
    pub fn latest_generation(&self) -> u64 {
        self.next_generation
    }

    /// Events that arrived since the last call.
    pub fn poll(&self) -> Vec<ModelEvent> {
        self.events.try_iter().collect()
    }

    /// Waits up to `timeout` for the next event (tests, headless use).
    pub fn wait(&self, timeout: Duration) -> anyhow::Result<ModelEvent> {
        match self.events.recv_timeout(timeout) {
            Ok(e) => Ok(e),
            Err(RecvTimeoutError::Timeout) => bail!("no answer from the model worker"),
            Err(RecvTimeoutError::Disconnected) => bail!("the model worker has stopped"),
        }
    }
}

struct WorkerChannels {
    requests: Receiver<DecodeRequest>,
    events: Sender<ModelEvent>,
    recycle: Receiver<(Vec<Vec3>, Vec<Vec3>)>,
}

fn worker_main(dir: &Path, options: &ModelOptions, channels: &WorkerChannels, repaint: &dyn Fn()) {
    let WorkerChannels {
        requests,
        events,
        recycle,
    } = channels;
    let send = |e: ModelEvent| {
        let ok = events.send(e).is_ok();
        repaint();
        ok
    };
    let opened = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| open(dir, options)))
        .unwrap_or_else(|_| Err(anyhow!("internal error while opening the model")));
    let (mut bundle, info, entry, codes, mut buffer) = match opened {
        Ok(v) => v,
        Err(e) => {
            send(ModelEvent::OpenFailed(e));
            return;
        }
    };
    let triangles = entry.mesh.triangles.clone();
    if !send(ModelEvent::Opened { info, entry, codes }) {
        return;
    }
    while let Ok(first) = requests.recv() {
        // Only the newest request of each face slot matters.
        let mut newest: Vec<DecodeRequest> = vec![first];
        loop {
            match requests.try_recv() {
                Ok(newer) => match newest.iter_mut().find(|r| r.face == newer.face) {
                    Some(slot) => *slot = newer,
                    None => newest.push(newer),
                },
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
        newest.sort_by_key(|r| r.generation);
        for request in newest {
            let generation = request.generation;
            let face = request.face;
            let spare = recycle.try_iter().last().unwrap_or_default();
            let decoded = decode_with(&mut bundle, &request.codes, &mut buffer, &triangles, spare)
                .and_then(|pn| with_detail(pn, request.detail.as_deref(), &triangles));
            let event = match decoded {
                Ok((positions, normals)) => ModelEvent::Decoded {
                    face,
                    generation,
                    positions,
                    normals,
                },
                Err(error) => ModelEvent::DecodeFailed {
                    face,
                    generation,
                    error,
                },
            };
            if !send(event) {
                return;
            }
        }
    }
}

type Opened = (Bundle, Arc<ModelInfo>, MeshEntry, Codes, Vec<f32>);

fn open(dir: &Path, options: &ModelOptions) -> anyhow::Result<Opened> {
    let use_ort = options.onnx_runtime && mien_model::init_onnx_runtime().is_ok();
    let bundle_options = BundleOptions {
        onnx_runtime: use_ort,
        load_encoder: false,
        ..BundleOptions::default()
    };
    let mut bundle = Bundle::open_with(dir, &bundle_options)
        .with_context(|| format!("Could not open the model bundle {}", dir.display()))?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string());
    let codes = bundle.mean_codes();
    let mut buffer = vec![0.0_f32; 3 * bundle.vertex_count()];
    let template = bundle.template().clone();
    let (positions, normals) = decode(&mut bundle, &codes, &mut buffer, &template.triangles)
        .context("Could not decode the prior-mean face")?;
    let mut mesh = template;
    mesh.positions = positions;
    mesh.normals = Some(normals);
    // Tangents (if any) were computed for the template; the renderer re-orthogonalises.
    let manifest = bundle.manifest();
    let info = Arc::new(ModelInfo {
        id: manifest.id.clone(),
        display_name: if manifest.display_name.is_empty() {
            manifest.id.clone()
        } else {
            manifest.display_name.clone()
        },
        kind: manifest.kind.clone(),
        name: name.clone(),
        dir: dir.to_path_buf(),
        space: Arc::clone(bundle.code_space()),
        component_names: ModelInfo::component_names_of(manifest),
        presets: bundle.presets().to_vec(),
        backend: if use_ort {
            "ONNX Runtime".to_owned()
        } else {
            "native multilinear".to_owned()
        },
        vertex_count: bundle.vertex_count(),
    });
    let entry = MeshEntry::new(
        name,
        MeshSource::Model(dir.to_path_buf()),
        mesh,
        UnitInfo::builtin(),
    );
    Ok((bundle, info, entry, codes, buffer))
}

/// Adds `detail` along the decoded normals and recomputes them (no-op without detail).
fn with_detail(
    (mut positions, mut normals): (Vec<Vec3>, Vec<Vec3>),
    detail: Option<&DetailLayer>,
    triangles: &[[u32; 3]],
) -> anyhow::Result<(Vec<Vec3>, Vec<Vec3>)> {
    if let Some(detail) = detail {
        detail
            .apply(&mut positions, &normals, 1.0)
            .with_context(|| format!("the detail layer {} does not fit the model", detail.name))?;
        mien_mesh::compute_vertex_normals(&positions, triangles, &mut normals)
            .context("could not compute normals of the detailed face")?;
    }
    Ok((positions, normals))
}

/// Decodes `codes` into `buffer` and returns positions and recomputed normals.
fn decode(
    bundle: &mut Bundle,
    codes: &Codes,
    buffer: &mut [f32],
    triangles: &[[u32; 3]],
) -> anyhow::Result<(Vec<Vec3>, Vec<Vec3>)> {
    decode_with(bundle, codes, buffer, triangles, (Vec::new(), Vec::new()))
}

/// [`decode`] into the given vectors (reused when they have the capacity).
fn decode_with(
    bundle: &mut Bundle,
    codes: &Codes,
    buffer: &mut [f32],
    triangles: &[[u32; 3]],
    (mut positions, mut normals): (Vec<Vec3>, Vec<Vec3>),
) -> anyhow::Result<(Vec<Vec3>, Vec<Vec3>)> {
    if let Some((f, v)) = codes
        .values()
        .iter()
        .enumerate()
        .find_map(|(i, v)| v.iter().find(|x| !x.is_finite()).map(|x| (i, *x)))
    {
        bail!("code of factor {f} is not finite ({v})");
    }
    bundle
        .decode_into(codes, buffer)
        .context("the model could not evaluate these codes")?;
    if let Some(k) = buffer.iter().position(|x| !x.is_finite()) {
        bail!(
            "the model produced a non-finite vertex coordinate (vertex {}); the face was kept",
            k / 3
        );
    }
    positions.clear();
    positions.extend(buffer.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])));
    normals.clear();
    normals.resize(positions.len(), Vec3::ZERO);
    mien_mesh::compute_vertex_normals(&positions, triangles, &mut normals)
        .context("could not compute normals of the decoded face")?;
    Ok((positions, normals))
}
