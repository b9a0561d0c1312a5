//! Area-weighted vertex normals (the exporter's own, until mien-mesh offers them).
//!
//! A vertex normal is the normalised sum of the un-normalised face normals (cross
//! products, so larger triangles weigh more) of its triangles; a vertex on no
//! non-degenerate triangle gets +z (out of the face). The result only depends on the
//! vertex's own triangles, bit for bit, so a blendshape that leaves a region untouched
//! leaves its normals exactly equal — which keeps sparse NORMAL deltas sparse.
//! Units do not matter here (normals are unit vectors).

use glam::Vec3;

/// Writes one unit normal per position into `out` (resized to fit).
pub(crate) fn area_weighted_normals(positions: &[Vec3], triangles: &[[u32; 3]], out: &mut Vec<Vec3>) {
    out.clear();
    out.resize(positions.len(), Vec3::ZERO);
    for tri in triangles {
        let [a, b, c] = tri.map(|i| i as usize);
        let (Some(&pa), Some(&pb), Some(&pc)) = (positions.get(a), positions.get(b), positions.get(c)) else {
            continue;
        };
        let face = (pb - pa).cross(pc - pa);
        out[a] += face;
        out[b] += face;
        out[c] += face;
    }
    for n in out.iter_mut() {
        *n = n.try_normalize().unwrap_or(Vec3::Z);
    }
}

/// `n` as a unit vector, or `fallback` when it has no direction.
pub(crate) fn unit_or(n: Vec3, fallback: Vec3) -> Vec3 {
    n.try_normalize().unwrap_or(fallback)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_quad_points_up_z() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let mut n = Vec::new();
        area_weighted_normals(&p, &[[0, 1, 2], [0, 2, 3]], &mut n);
        for v in n {
            assert!((v - Vec3::Z).length() < 1e-6);
        }
    }

    #[test]
    fn isolated_vertex_gets_z() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ONE];
        let mut n = Vec::new();
        area_weighted_normals(&p, &[[0, 2, 1]], &mut n);
        assert!((n[0] + Vec3::Z).length() < 1e-6);
        assert_eq!(n[3], Vec3::Z);
    }
}
