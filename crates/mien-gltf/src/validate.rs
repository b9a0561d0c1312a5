//! Input checks run before anything is built or written.
//!
//! Refuses (with a [`GltfError`] naming the problem): an empty mesh, NaN/infinity in any
//! array (positions, UVs, normals, tangents, colours, target positions, animation times
//! and weights, material factors), structural mesh errors (indices out of range,
//! attribute lengths), a morph target with the wrong vertex count, empty or duplicate
//! target names, a normal map that is not a PNG or has no UVs to map it, animations
//! whose keys do not match the targets, default weights of the wrong length, and node
//! poses that are not finite or have a zero quaternion.

use std::collections::HashMap;

use glam::{Vec2, Vec3, Vec4};

use crate::{GltfError, GltfExport, GltfOptions};

/// Checks an export request; `Ok` means [`crate::export_glb`] can only fail on size.
pub fn validate(export: &GltfExport<'_>, options: &GltfOptions) -> Result<(), GltfError> {
    let mesh = export.mesh;
    validate_mesh(mesh)?;
    let n = mesh.vertex_count();

    let mut seen: HashMap<&str, usize> = HashMap::new();
    for (i, target) in export.morph_targets.iter().enumerate() {
        if target.name.trim().is_empty() {
            return Err(GltfError::EmptyTargetName { index: i });
        }
        if let Some(&first) = seen.get(target.name.as_str()) {
            return Err(GltfError::DuplicateTargetName {
                name: target.name.clone(),
                first,
                second: i,
            });
        }
        seen.insert(&target.name, i);
        if target.positions.len() != n {
            return Err(GltfError::MorphVertexCount {
                target: target.name.clone(),
                len: target.positions.len(),
                vertex_count: n,
            });
        }
        if let Some(index) = target.positions.iter().position(|p| !p.is_finite()) {
            return Err(GltfError::NonFinite {
                what: format!("morph target \"{}\" position", target.name),
                index,
            });
        }
    }

    for (what, value) in [
        ("base colour red", export.base_color[0]),
        ("base colour green", export.base_color[1]),
        ("base colour blue", export.base_color[2]),
        ("base colour alpha", export.base_color[3]),
        ("metallic", options.metallic),
        ("roughness", options.roughness),
    ] {
        if !(0.0..=1.0).contains(&value) {
            return Err(GltfError::MaterialOutOfRange { what, value });
        }
    }

    if let Some(map) = &export.normal_map {
        check_png(&map.png)?;
        if !map.scale.is_finite() {
            return Err(GltfError::NonFinite {
                what: "normal map scale".into(),
                index: 0,
            });
        }
        if mesh.uvs.is_none() {
            return Err(GltfError::NormalMapWithoutUvs);
        }
    }

    if let Some(anim) = &export.animation {
        let fail = |reason: String| {
            Err(GltfError::Animation {
                name: anim.name.clone(),
                reason,
            })
        };
        let targets = export.morph_targets.len();
        if targets == 0 {
            return fail("the mesh has no morph targets to animate".into());
        }
        if anim.times_s.is_empty() {
            return fail("it has no keys".into());
        }
        if anim.times_s.len() != anim.weights.len() {
            return fail(format!(
                "{} key times but {} weight keys",
                anim.times_s.len(),
                anim.weights.len()
            ));
        }
        for (k, &t) in anim.times_s.iter().enumerate() {
            if !t.is_finite() {
                return Err(GltfError::NonFinite {
                    what: format!("animation \"{}\" key time", anim.name),
                    index: k,
                });
            }
            if t < 0.0 {
                return fail(format!("key {k} has a negative time {t} s"));
            }
            if k > 0 && t <= anim.times_s[k - 1] {
                return fail(format!(
                    "key {k} at {t} s is not after key {} at {} s",
                    k - 1,
                    anim.times_s[k - 1]
                ));
            }
        }
        for (k, w) in anim.weights.iter().enumerate() {
            if w.len() != targets {
                return fail(format!(
                    "key {k} has {} weights for {targets} morph targets",
                    w.len()
                ));
            }
            if let Some(j) = w.iter().position(|x| !x.is_finite()) {
                return Err(GltfError::NonFinite {
                    what: format!("animation \"{}\" key {k} weight", anim.name),
                    index: j,
                });
            }
        }
    }
    if let Some(weights) = &export.default_weights {
        if weights.len() != export.morph_targets.len() {
            return Err(GltfError::Animation {
                name: "default weights".into(),
                reason: format!(
                    "{} default weights for {} morph targets",
                    weights.len(),
                    export.morph_targets.len()
                ),
            });
        }
        non_finite("default weight", weights, f32::is_finite)?;
    }
    if let Some(pose) = &export.node_pose {
        check_pose(pose, "node pose", 0)?;
    }
    if let Some(anim) = &export.node_animation {
        let fail = |reason: String| {
            Err(GltfError::Animation {
                name: anim.name.clone(),
                reason,
            })
        };
        if anim.times_s.is_empty() {
            return fail("it has no keys".into());
        }
        if anim.times_s.len() != anim.poses.len() {
            return fail(format!(
                "{} key times but {} poses",
                anim.times_s.len(),
                anim.poses.len()
            ));
        }
        check_times(&anim.name, &anim.times_s)?;
        for (k, pose) in anim.poses.iter().enumerate() {
            check_pose(pose, &format!("animation \"{}\" pose", anim.name), k)?;
        }
    }
    Ok(())
}

/// A pose's numbers are finite and its quaternion is not zero.
fn check_pose(pose: &crate::NodePose, what: &str, index: usize) -> Result<(), GltfError> {
    if !pose.rotation.is_finite() || !pose.translation_mm.is_finite() {
        return Err(GltfError::NonFinite {
            what: what.to_owned(),
            index,
        });
    }
    if pose.rotation.length() < 1e-6 {
        return Err(GltfError::Animation {
            name: what.to_owned(),
            reason: format!("key {index} has a zero rotation quaternion"),
        });
    }
    Ok(())
}

/// Key times are finite, non-negative and strictly increasing.
fn check_times(name: &str, times: &[f32]) -> Result<(), GltfError> {
    let fail = |reason: String| {
        Err(GltfError::Animation {
            name: name.to_owned(),
            reason,
        })
    };
    for (k, &t) in times.iter().enumerate() {
        if !t.is_finite() {
            return Err(GltfError::NonFinite {
                what: format!("animation \"{name}\" key time"),
                index: k,
            });
        }
        if t < 0.0 {
            return fail(format!("key {k} has a negative time {t} s"));
        }
        if k > 0 && t <= times[k - 1] {
            return fail(format!(
                "key {k} at {t} s is not after key {} at {} s",
                k - 1,
                times[k - 1]
            ));
        }
    }
    Ok(())
}

/// Checks of the base mesh.
fn validate_mesh(mesh: &mien_mesh::TriangleMesh) -> Result<(), GltfError> {
    if mesh.positions.is_empty() || mesh.triangles.is_empty() {
        return Err(GltfError::EmptyMesh {
            vertices: mesh.positions.len(),
            triangles: mesh.triangles.len(),
        });
    }
    non_finite("position", &mesh.positions, Vec3::is_finite)?;
    if let Some(uvs) = &mesh.uvs {
        non_finite("uv", uvs, Vec2::is_finite)?;
    }
    if let Some(normals) = &mesh.normals {
        non_finite("normal", normals, Vec3::is_finite)?;
    }
    if let Some(tangents) = &mesh.tangents {
        non_finite("tangent", tangents, Vec4::is_finite)?;
    }
    if let Some(colors) = &mesh.colors {
        non_finite("color", colors, Vec4::is_finite)?;
    }
    // Index range and attribute lengths.
    mesh.validate()?;
    if mesh.positions.len() > u32::MAX as usize {
        return Err(GltfError::TooLarge {
            what: "vertex count",
            size: mesh.positions.len() as u64,
            limit: u32::MAX as u64,
        });
    }
    Ok(())
}

fn non_finite<T: Copy>(what: &str, values: &[T], finite: fn(T) -> bool) -> Result<(), GltfError> {
    match values.iter().position(|&v| !finite(v)) {
        Some(index) => Err(GltfError::NonFinite {
            what: what.to_owned(),
            index,
        }),
        None => Ok(()),
    }
}

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

/// A PNG starts with its signature and an IHDR chunk with non-zero dimensions.
fn check_png(bytes: &[u8]) -> Result<(), GltfError> {
    if bytes.len() < 8 + 8 + 13 {
        return Err(GltfError::NormalMapNotPng {
            reason: "the data is too short",
        });
    }
    if bytes[..8] != PNG_SIGNATURE {
        return Err(GltfError::NormalMapNotPng {
            reason: "the PNG signature is missing",
        });
    }
    if &bytes[12..16] != b"IHDR" {
        return Err(GltfError::NormalMapNotPng {
            reason: "the IHDR header chunk is missing",
        });
    }
    let dim =
        |at: usize| u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    if dim(16) == 0 || dim(20) == 0 {
        return Err(GltfError::NormalMapNotPng {
            reason: "the image has zero width or height",
        });
    }
    Ok(())
}
