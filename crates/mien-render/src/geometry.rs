//! CPU fallbacks for missing vertex attributes: area-weighted normals and per-vertex
//! tangents.
//!
//! Conventions: triangles are counter-clockwise seen from outside, so
//! `(b - a) × (c - a)` points outward. Tangents follow the MikkTSpace layout: xyz is the
//! unit tangent along +u, w = ±1 such that `bitangent = w · (normal × tangent)` points
//! along +v. They are computed with Lengyel's per-triangle accumulation plus
//! Gram-Schmidt, which matches MikkTSpace on smooth, well-parameterised meshes (not on
//! seams or degenerate UVs).
//!
//! These are private helpers until `mien_mesh::normals` / tangent generation land.

use glam::{Vec2, Vec3, Vec4};

/// Area-weighted vertex normals written into `out` (resized to `positions.len()`, so a
/// reused `out` does not allocate). Vertices with no (non-degenerate) triangle get +z.
pub(crate) fn compute_vertex_normals_into(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    out: &mut Vec<Vec3>,
) {
    out.clear();
    out.resize(positions.len(), Vec3::ZERO);
    let n = positions.len();
    for &[a, b, c] in triangles {
        let (a, b, c) = (a as usize, b as usize, c as usize);
        if a >= n || b >= n || c >= n {
            continue;
        }
        // The cross product's length is twice the area: area weighting for free.
        let face = (positions[b] - positions[a]).cross(positions[c] - positions[a]);
        if face.is_finite() {
            out[a] += face;
            out[b] += face;
            out[c] += face;
        }
    }
    for v in out.iter_mut() {
        *v = v.normalize_or(Vec3::Z);
    }
}

/// Per-vertex tangents (xyz unit, w = ±1) from positions, normals and UVs. Vertices whose
/// UVs are degenerate get a tangent perpendicular to the normal, w = +1.
pub(crate) fn compute_tangents(
    positions: &[Vec3],
    normals: &[Vec3],
    uvs: &[Vec2],
    triangles: &[[u32; 3]],
) -> Vec<Vec4> {
    let n = positions.len();
    let mut tan = vec![Vec3::ZERO; n];
    let mut bit = vec![Vec3::ZERO; n];
    for &[a, b, c] in triangles {
        let (a, b, c) = (a as usize, b as usize, c as usize);
        if a >= n || b >= n || c >= n || a >= uvs.len() || b >= uvs.len() || c >= uvs.len() {
            continue;
        }
        let e1 = positions[b] - positions[a];
        let e2 = positions[c] - positions[a];
        let d1 = uvs[b] - uvs[a];
        let d2 = uvs[c] - uvs[a];
        let det = d1.x * d2.y - d2.x * d1.y;
        if det.abs() < 1e-12 || !det.is_finite() {
            continue;
        }
        let r = 1.0 / det;
        let t = (e1 * d2.y - e2 * d1.y) * r;
        let bt = (e2 * d1.x - e1 * d2.x) * r;
        // Weight by triangle area in 3D so tiny slivers do not dominate.
        let w = e1.cross(e2).length();
        let (t, bt) = (t.normalize_or_zero() * w, bt.normalize_or_zero() * w);
        for v in [a, b, c] {
            tan[v] += t;
            bit[v] += bt;
        }
    }
    (0..n)
        .map(|i| {
            let nrm = normals.get(i).copied().unwrap_or(Vec3::Z).normalize_or(Vec3::Z);
            let t = tan[i] - nrm * nrm.dot(tan[i]);
            let t = if t.length_squared() > 1e-20 {
                t.normalize()
            } else {
                nrm.any_orthonormal_vector()
            };
            let w = if nrm.cross(t).dot(bit[i]) < 0.0 { -1.0 } else { 1.0 };
            t.extend(w)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit square in the xy plane, facing +z, with UVs = xy.
    fn quad() -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<Vec2>) {
        let p = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let t = vec![[0, 1, 2], [0, 2, 3]];
        let uv = p.iter().map(|v| v.truncate()).collect();
        (p, t, uv)
    }

    #[test]
    fn normals_point_out_of_ccw_faces() {
        let (p, t, _) = quad();
        let mut n = Vec::new();
        compute_vertex_normals_into(&p, &t, &mut n);
        assert_eq!(n.len(), 4);
        for v in n {
            assert!((v - Vec3::Z).length() < 1e-6);
        }
    }

    #[test]
    fn area_weighting() {
        // Two triangles sharing vertex 0: a big one facing +z, a small one facing +x.
        let p = vec![
            Vec3::ZERO,
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(0.0, 10.0, 0.0),
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let t = vec![[0, 1, 2], [0, 3, 4]];
        let mut n = Vec::new();
        compute_vertex_normals_into(&p, &t, &mut n);
        assert!(n[0].z > 0.95 && n[0].x > 0.0, "{}", n[0]);
    }

    #[test]
    fn tangents_follow_u_and_sign_follows_mirroring() {
        let (p, t, uv) = quad();
        let normals = vec![Vec3::Z; 4];
        let tg = compute_tangents(&p, &normals, &uv, &t);
        for v in &tg {
            assert!((v.truncate() - Vec3::X).length() < 1e-5, "{v}");
            assert_eq!(v.w, 1.0);
        }
        // Mirror the UVs in v: the bitangent flips, so w = -1.
        let mirrored: Vec<Vec2> = uv.iter().map(|u| Vec2::new(u.x, 1.0 - u.y)).collect();
        let tg = compute_tangents(&p, &normals, &mirrored, &t);
        assert!(tg.iter().all(|v| v.w == -1.0));
    }
}
