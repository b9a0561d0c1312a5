//! Writing a baked rig: GLB (through `mien-gltf`) and OBJ (through `mien_mesh::io::obj`).
//!
//! GLB: the base face (positions, normals, UVs, tangents, indices; metres on disk), a
//! PBR material (with the normal map of [`RigGlbOptions::normal_map`] when given), one
//! morph target per baked target named through `mesh.extras.targetNames`, and the rig's
//! weight animation when it has one. OBJ has no blendshapes: [`write_rig_obj`] writes the
//! base face, and with [`RigObjOptions::targets`] one more OBJ per target next to it
//! (`face.obj` → `face_happiness.obj`), the usual way to hand blendshapes to tools that
//! read OBJ. Every file is written atomically.

use std::path::{Path, PathBuf};

use mien_gltf::{DEFAULT_BASE_COLOR, GltfExport, GltfOptions, MorphTarget, NormalMap};
use mien_mesh::{ObjNormals, ObjWriteOptions};

use crate::{BakedRig, RigError};

/// GLB export settings of a rig.
#[derive(Debug, Clone, PartialEq)]
pub struct RigGlbOptions {
    /// Name of the glTF mesh and node.
    pub name: String,
    /// Material, storage and tangent settings (mien-gltf's defaults).
    pub gltf: GltfOptions,
    /// A tangent-space normal map PNG for the material.
    pub normal_map: Option<NormalMap>,
    /// Linear RGBA base colour.
    pub base_color: [f32; 4],
    /// Write the rig's weight animation when it has one (default true).
    pub animation: bool,
}

impl Default for RigGlbOptions {
    fn default() -> Self {
        RigGlbOptions {
            name: "mien_face".to_owned(),
            gltf: GltfOptions::default(),
            normal_map: None,
            base_color: DEFAULT_BASE_COLOR,
            animation: true,
        }
    }
}

/// OBJ export settings of a rig.
#[derive(Debug, Clone, PartialEq)]
pub struct RigObjOptions {
    /// Units, UVs and normals of each file (default: mm, UVs, the face's normals or
    /// area-weighted ones).
    pub obj: ObjWriteOptions,
    /// Also write one OBJ per target (`<stem>_<target>.obj`, the name reduced to
    /// letters, digits, `-` and `_`). Default false: the base face only.
    pub targets: bool,
}

impl Default for RigObjOptions {
    fn default() -> Self {
        RigObjOptions {
            obj: ObjWriteOptions {
                normals: ObjNormals::ComputeMissing,
                ..Default::default()
            },
            targets: false,
        }
    }
}

/// The `mien-gltf` export of `rig` (borrows its base mesh).
pub fn rig_export<'a>(rig: &'a BakedRig, options: &RigGlbOptions) -> GltfExport<'a> {
    let mut export = GltfExport::new(options.name.clone(), &rig.base);
    export.morph_targets = (0..rig.targets.len())
        .filter_map(|i| {
            Some(MorphTarget {
                name: rig.targets[i].name.clone(),
                positions: rig.target_positions(i)?,
            })
        })
        .collect();
    export.normal_map = options.normal_map.clone();
    export.base_color = options.base_color;
    if options.animation {
        export.animation = rig.animation.clone();
    }
    export
}

/// Writes `rig` as a GLB file at `path` (atomically; nothing is written on error).
pub fn write_rig_glb(rig: &BakedRig, path: &Path, options: &RigGlbOptions) -> Result<(), RigError> {
    let export = rig_export(rig, options);
    mien_gltf::write_glb(path, &export, &options.gltf).map_err(|source| RigError::Export {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes the base face of `rig` as OBJ at `path` and, with `options.targets`, one OBJ
/// per target; returns every path written, the base first.
pub fn write_rig_obj(
    rig: &BakedRig,
    path: &Path,
    options: &RigObjOptions,
) -> Result<Vec<PathBuf>, RigError> {
    let export_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RigError::ExportObj { path, source }
    };
    mien_mesh::save_obj(path, &rig.base, &options.obj).map_err(export_err(path))?;
    let mut written = vec![path.to_path_buf()];
    if options.targets {
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "face".to_owned());
        for i in 0..rig.targets.len() {
            let Some(positions) = rig.target_positions(i) else {
                continue;
            };
            let mut mesh = rig.base.clone();
            mesh.positions = positions;
            mesh.tangents = None;
            mesh.recompute_normals()?;
            let name: String = rig.targets[i]
                .name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            let target_path = path.with_file_name(format!("{stem}_{name}.obj"));
            mien_mesh::save_obj(&target_path, &mesh, &options.obj)
                .map_err(export_err(&target_path))?;
            written.push(target_path);
        }
    }
    Ok(written)
}
