//! Adding a per-vertex detail layer to a baked rig: every shape (the base and each target
//! fully applied) is moved along its own vertex normals by the same scalar displacement,
//! as the editor draws a face with a detail layer, and the targets' deltas are taken
//! again from the displaced base. So a registered scan's fine detail rides on every
//! expression of the exported rig.
//!
//! Input: `n` displacements, mm, + outwards along the unit vertex normals
//! ([`mien_mesh::compute_vertex_normals`]). Tangents of the base are recomputed.

use glam::Vec3;

use crate::bake::BakedRig;
use crate::error::RigError;

/// Moves `positions` along their vertex normals by `displacement_mm`; returns the
/// displaced positions and their recomputed normals.
fn displaced(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    displacement_mm: &[f32],
) -> Result<(Vec<Vec3>, Vec<Vec3>), RigError> {
    let mut normals = vec![Vec3::ZERO; positions.len()];
    mien_mesh::compute_vertex_normals(positions, triangles, &mut normals)?;
    let moved: Vec<Vec3> = positions
        .iter()
        .zip(&normals)
        .zip(displacement_mm)
        .map(|((p, n), d)| *p + *n * *d)
        .collect();
    mien_mesh::compute_vertex_normals(&moved, triangles, &mut normals)?;
    Ok((moved, normals))
}

/// Adds the detail layer `displacement_mm` (one value per vertex) to the base and every
/// target of `rig`.
pub fn add_detail_layer(rig: &mut BakedRig, displacement_mm: &[f32]) -> Result<(), RigError> {
    let n = rig.base.positions.len();
    if displacement_mm.len() != n {
        return Err(RigError::Options(format!(
            "the detail layer has {} values, the face {n} vertices",
            displacement_mm.len()
        )));
    }
    if let Some(v) = displacement_mm.iter().position(|d| !d.is_finite()) {
        return Err(RigError::NonFiniteOutput {
            what: "the detail layer".into(),
            vertex: v,
        });
    }
    let triangles = rig.base.triangles.clone();
    let (base, base_normals) = displaced(&rig.base.positions, &triangles, displacement_mm)?;
    let mut max_all = 0.0_f32;
    for index in 0..rig.targets.len() {
        let Some(target) = rig.target_positions(index) else {
            continue;
        };
        let (moved, normals) = displaced(&target, &triangles, displacement_mm)?;
        let t = &mut rig.targets[index];
        t.position_deltas = moved.iter().zip(&base).map(|(m, b)| *m - *b).collect();
        t.normal_deltas = normals
            .iter()
            .zip(&base_normals)
            .map(|(m, b)| *m - *b)
            .collect();
        t.max_delta_mm = t
            .position_deltas
            .iter()
            .fold(0.0_f32, |m, d| m.max(d.length()));
        max_all = max_all.max(t.max_delta_mm);
    }
    rig.max_delta_mm = max_all;
    rig.base.positions = base;
    rig.base.tangents = None;
    if let Some(uvs) = &rig.base.uvs {
        match mien_mesh::compute_tangents(&rig.base.positions, &base_normals, uvs, &triangles) {
            Ok(t) => rig.base.tangents = Some(t),
            Err(e) => rig.warnings.push(format!(
                "tangents of the detailed base were not computed: {e}"
            )),
        }
    }
    rig.base.normals = Some(base_normals);
    Ok(())
}
