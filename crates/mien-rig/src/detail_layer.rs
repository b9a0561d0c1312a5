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

#[cfg(test)]
mod tests {
    use mien_mesh::TriangleMesh;
    use mien_model::{CodeSpace, FactorPrior};

    use super::*;
    use crate::bake::BakedTarget;

    /// A 5 × 5 grid in the z = 0 plane, a target that lifts it by 2 mm and one that tilts it.
    fn rig() -> BakedRig {
        let mut positions = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                positions.push(Vec3::new(i as f32 * 10.0, j as f32 * 10.0, 0.0));
            }
        }
        let mut triangles = Vec::new();
        for i in 0..4u32 {
            for j in 0..4u32 {
                let a = i * 5 + j;
                triangles.push([a, a + 5, a + 1]);
                triangles.push([a + 1, a + 5, a + 6]);
            }
        }
        let space = CodeSpace::new(vec![FactorPrior {
            name: "identity".into(),
            mean: vec![0.0],
            std: vec![1.0],
        }])
        .unwrap();
        let lift: Vec<Vec3> = positions.iter().map(|_| Vec3::new(0.0, 0.0, 2.0)).collect();
        let tilt: Vec<Vec3> = positions
            .iter()
            .map(|p| Vec3::new(0.0, 0.0, 0.5 * p.x))
            .collect();
        let target = |name: &str, deltas: Vec<Vec3>| BakedTarget {
            name: name.into(),
            group: "test".into(),
            factor: "identity".into(),
            normal_deltas: vec![Vec3::ZERO; deltas.len()],
            max_delta_mm: 0.0,
            position_deltas: deltas,
        };
        BakedRig {
            model: "grid".into(),
            base: TriangleMesh {
                positions,
                triangles,
                ..TriangleMesh::default()
            },
            base_codes: space.prior_mean(),
            neutrals: Vec::new(),
            targets: vec![target("lift", lift), target("tilt", tilt)],
            max_delta_mm: 0.0,
            animation: None,
            warnings: Vec::new(),
        }
    }

    #[test]
    fn every_shape_is_displaced_along_its_own_normals() {
        let mut rig = rig();
        let tilted = rig.target_positions(1).unwrap();
        add_detail_layer(&mut rig, &[1.5; 25]).unwrap();
        // The base plane faces +z: it moves up by 1.5 mm.
        for p in &rig.base.positions {
            assert!((p.z - 1.5).abs() < 1e-5, "{p}");
        }
        // A lift keeps its delta.
        for d in &rig.targets[0].position_deltas {
            assert!((*d - Vec3::new(0.0, 0.0, 2.0)).length() < 1e-5, "{d}");
        }
        // The tilted plane (slope 0.5) moves along its own normal.
        let n = Vec3::new(-0.5, 0.0, 1.0).normalize();
        for ((b, d), t) in rig
            .base
            .positions
            .iter()
            .zip(&rig.targets[1].position_deltas)
            .zip(&tilted)
        {
            let expected = *t + n * 1.5;
            assert!(
                (*b + *d - expected).length() < 1e-4,
                "{} vs {expected}",
                *b + *d
            );
        }
        assert!(rig.max_delta_mm > 19.0, "{}", rig.max_delta_mm);
        assert!(rig.base.normals.is_some());
    }

    #[test]
    fn a_layer_of_the_wrong_length_or_with_nan_is_refused() {
        let mut rig = rig();
        let before = rig.base.positions.clone();
        assert!(matches!(
            add_detail_layer(&mut rig, &[0.0; 3]),
            Err(RigError::Options(_))
        ));
        let mut bad = vec![0.0; 25];
        bad[4] = f32::NAN;
        assert!(matches!(
            add_detail_layer(&mut rig, &bad),
            Err(RigError::NonFiniteOutput { vertex: 4, .. })
        ));
        assert_eq!(rig.base.positions, before, "the rig is unchanged");
    }
}
