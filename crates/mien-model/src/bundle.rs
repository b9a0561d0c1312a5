//! Opening a model bundle folder (docs/bundle-format.md): manifest, template, graphs and
//! native tensors, all validated before anything is returned.
//!
//! `Bundle::open("assets/models/ict-mae")` reads `manifest.json`, checks every rule of the
//! format, checks that every listed file exists, loads `template.obj` (n vertices, mm),
//! reads `multilinear.bin` if listed, loads ONNX Runtime, opens `decoder.onnx` (and
//! `encoder.onnx` if listed) and checks each graph's real inputs and outputs against the
//! manifest. Errors name the file and, for the manifest, the field.

use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

use mien_mesh::TriangleMesh;
use mien_mesh::heightmap::HeightmapSpec;

use crate::codes::{CodeSpace, Codes, Preset};
use crate::decoder::Decoder;
use crate::encoder::Encoder;
use crate::manifest::{GraphSpec, Manifest};
use crate::native_multilinear::NativeMultilinear;
use crate::runtime::{SessionOptions, open_session};
use crate::{ModelError, template, validate};

/// What [`Bundle::open_with`] loads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BundleOptions {
    /// Open the ONNX graphs with ONNX Runtime (default true). When false the bundle is
    /// still fully validated except the graphs' contents, and decoding uses the native
    /// multilinear decoder (if the bundle has one).
    pub onnx_runtime: bool,
    /// Open the encoder graph if the bundle has one (default true).
    pub load_encoder: bool,
    /// Read the native multilinear tensors if the bundle has them (default true).
    pub load_native: bool,
    /// ONNX Runtime session options.
    pub session: SessionOptions,
}

impl Default for BundleOptions {
    fn default() -> Self {
        BundleOptions {
            onnx_runtime: true,
            load_encoder: true,
            load_native: true,
            session: SessionOptions::default(),
        }
    }
}

/// A validated, loaded model bundle.
#[derive(Debug)]
pub struct Bundle {
    dir: PathBuf,
    manifest: Manifest,
    space: Arc<CodeSpace>,
    template: TriangleMesh,
    decoder: Option<Decoder>,
    encoder: Option<Encoder>,
    native: Option<NativeMultilinear>,
}

impl Bundle {
    /// Opens and validates the bundle in `dir` with [`BundleOptions::default`].
    pub fn open(dir: impl AsRef<Path>) -> Result<Bundle, ModelError> {
        Bundle::open_with(dir, &BundleOptions::default())
    }

    /// Opens and validates the bundle in `dir`.
    pub fn open_with(dir: impl AsRef<Path>, options: &BundleOptions) -> Result<Bundle, ModelError> {
        let dir = dir.as_ref();
        let manifest_path = dir.join("manifest.json");
        if !manifest_path.is_file() {
            let needed_by = if dir.is_dir() {
                "every model bundle".to_string()
            } else {
                format!(
                    "every model bundle; the folder {} does not exist",
                    dir.display()
                )
            };
            return Err(ModelError::MissingFile {
                path: manifest_path,
                needed_by,
            });
        }
        let text = std::fs::read_to_string(&manifest_path).map_err(|source| ModelError::Io {
            path: manifest_path.clone(),
            source,
        })?;
        let manifest = Manifest::parse(&text).map_err(|e| ModelError::ManifestSyntax {
            path: manifest_path.clone(),
            message: e.to_string(),
        })?;
        validate::manifest(&manifest, &manifest_path)?;

        let file = |field: &str, name: &str| -> Result<PathBuf, ModelError> {
            let rel = Path::new(name);
            let inside =
                !name.is_empty() && rel.components().all(|c| matches!(c, Component::Normal(_)));
            if !inside {
                return Err(ModelError::invalid(
                    &manifest_path,
                    field,
                    format!("{name:?} must be a relative path inside the bundle folder"),
                ));
            }
            let path = dir.join(rel);
            if path.is_file() {
                Ok(path)
            } else {
                Err(ModelError::MissingFile {
                    path,
                    needed_by: format!("{field} in manifest.json"),
                })
            }
        };
        let template_path = file("template.mesh", &manifest.template.mesh)?;
        if let Some(card) = &manifest.model_card {
            file("model_card", card)?;
        }
        let decoder_path = file("graphs.decoder.file", &manifest.graphs.decoder.file)?;
        let encoder_path = match &manifest.graphs.encoder {
            Some(e) => Some(file("graphs.encoder.file", &e.file)?),
            None => None,
        };
        if let Some(n) = &manifest.native {
            file("native.file", &n.file)?;
        }

        let template = template::load(&template_path, &manifest.template)?;
        let space = CodeSpace::from_manifest(&manifest)?;
        let native = match (&manifest.native, options.load_native) {
            (Some(n), true) => Some(NativeMultilinear::load(dir, &manifest, n)?),
            _ => None,
        };

        let (decoder, encoder) = if options.onnx_runtime {
            let session = open_graph(
                &decoder_path,
                &manifest.graphs.decoder,
                "graphs.decoder",
                options,
            )?;
            let decoder = Decoder::new(&decoder_path, session, &manifest)?;
            let encoder = match (&manifest.graphs.encoder, encoder_path, options.load_encoder) {
                (Some(spec), Some(path), true) => {
                    let session = open_graph(&path, spec, "graphs.encoder", options)?;
                    Some(Encoder::new(&path, session, &manifest)?)
                }
                _ => None,
            };
            (Some(decoder), encoder)
        } else {
            (None, None)
        };

        Ok(Bundle {
            dir: dir.to_path_buf(),
            manifest,
            space,
            template,
            decoder,
            encoder,
            native,
        })
    }

    /// The folder the bundle was opened from.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }
    /// The factors and priors.
    pub fn code_space(&self) -> &Arc<CodeSpace> {
        &self.space
    }
    /// Codes at the prior mean.
    pub fn mean_codes(&self) -> Codes {
        self.space.prior_mean()
    }
    /// The template mesh (mm); decoded vertices follow its vertex order.
    pub fn template(&self) -> &TriangleMesh {
        &self.template
    }
    pub fn vertex_count(&self) -> usize {
        self.manifest.template.vertex_count
    }
    pub fn presets(&self) -> &[Preset] {
        &self.manifest.presets
    }
    /// The preset called `name`.
    pub fn preset(&self, name: &str) -> Result<&Preset, ModelError> {
        self.manifest
            .presets
            .iter()
            .find(|p| p.name == name)
            .ok_or_else(|| ModelError::Unknown {
                what: "preset",
                name: name.to_string(),
                known: self
                    .manifest
                    .presets
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
    /// The encoder input definition, if the bundle has one.
    pub fn heightmap_spec(&self) -> Option<HeightmapSpec> {
        self.manifest.heightmap.map(|h| HeightmapSpec {
            resolution: h.resolution,
            center_mm: h.center_mm,
            extent_mm: h.extent_mm,
            z_near_mm: h.z_near_mm,
            z_far_mm: h.z_far_mm,
        })
    }

    /// The ONNX decoder (absent when opened with `onnx_runtime: false`).
    pub fn decoder_mut(&mut self) -> Option<&mut Decoder> {
        self.decoder.as_mut()
    }
    /// The ONNX encoder (absent if the bundle has none or it was not loaded).
    pub fn encoder_mut(&mut self) -> Option<&mut Encoder> {
        self.encoder.as_mut()
    }
    /// The native multilinear decoder (absent if the bundle has no `native` section).
    pub fn native(&self) -> Option<&NativeMultilinear> {
        self.native.as_ref()
    }
    pub fn native_mut(&mut self) -> Option<&mut NativeMultilinear> {
        self.native.as_mut()
    }

    /// Decodes with the ONNX decoder, or the native one when ONNX Runtime is not used.
    /// `out` is `3 · vertex_count` floats, xyz interleaved, mm.
    pub fn decode_into(&mut self, codes: &Codes, out: &mut [f32]) -> Result<(), ModelError> {
        if let Some(d) = self.decoder.as_mut() {
            d.decode_into(codes, out)
        } else if let Some(n) = self.native.as_mut() {
            n.decode_into(codes, out)
        } else {
            Err(ModelError::Unsupported(format!(
                "{}: no decoder loaded (ONNX Runtime disabled and no native tensors)",
                self.dir.display()
            )))
        }
    }

    /// Splits the bundle into its evaluators, to move them to a worker thread.
    pub fn take_evaluators(
        &mut self,
    ) -> (Option<Decoder>, Option<Encoder>, Option<NativeMultilinear>) {
        (self.decoder.take(), self.encoder.take(), self.native.take())
    }
}

/// Opens one graph and checks its inputs and outputs against the manifest.
fn open_graph(
    path: &Path,
    spec: &GraphSpec,
    field: &str,
    options: &BundleOptions,
) -> Result<ort::session::Session, ModelError> {
    let session = open_session(path, &options.session)?;
    validate::graph_outlets(
        session.inputs(),
        &spec.inputs,
        &format!("{field}.inputs"),
        path,
    )?;
    validate::graph_outlets(
        session.outputs(),
        &spec.outputs,
        &format!("{field}.outputs"),
        path,
    )?;
    Ok(session)
}
