//! Deterministic procedural meshes for tests, benchmarks and golden images.
//!
//! Objective: give every crate the same reproducible face-like surface (and a sphere)
//! without depending on external data.
//!
//! [`face_like`] builds an open `(r + 1)² × 3` vertex grid (mm, +y up, +z out of the
//! face, centred near the origin) shaped as a displaced ellipsoid cap roughly 150 mm wide,
//! 200 mm tall and 100 mm deep, with a nose, eye sockets, brow, lips and chin, so that it
//! constrains all six rigid degrees of freedom (useful for ICP tests). Its bounding-box
//! diagonal is about 270 mm. Triangles are counter-clockwise seen from +z (outwards);
//! UVs span [0, 1]² with the origin bottom-left; normals are area-weighted.
//!
//! [`icosphere`] builds a closed sphere with outward normals.

use std::collections::HashMap;

use glam::{Vec2, Vec3};

use crate::TriangleMesh;
use crate::normals::vertex_normals;

/// Half-width of the face-like cap, mm.
pub const FACE_HALF_WIDTH_MM: f32 = 75.0;
/// Half-height of the face-like cap, mm.
pub const FACE_HALF_HEIGHT_MM: f32 = 100.0;
/// Depth of the ellipsoid cap at its centre, mm (before the features are added).
pub const FACE_DEPTH_MM: f32 = 80.0;

fn gaussian(x: f32, y: f32, cx: f32, cy: f32, sx: f32, sy: f32) -> f32 {
    let dx = (x - cx) / sx;
    let dy = (y - cy) / sy;
    (-(dx * dx + dy * dy)).exp()
}

/// Height (z, mm) of the face-like surface above the point (x, y) in mm, with
/// `r2` the squared normalised radius of the point in the elliptical footprint.
fn face_height(x: f32, y: f32, r2: f32) -> f32 {
    let cap = FACE_DEPTH_MM * (1.0 - 0.85 * r2).max(0.0).sqrt();
    let nose =
        22.0 * gaussian(x, y, 0.0, -5.0, 11.0, 28.0) + 6.0 * gaussian(x, y, 0.0, -28.0, 8.0, 8.0);
    let eyes =
        -9.0 * (gaussian(x, y, -33.0, 22.0, 15.0, 10.0) + gaussian(x, y, 33.0, 22.0, 15.0, 10.0));
    let brow = 4.0 * gaussian(x, y, 0.0, 38.0, 45.0, 6.0);
    let lips =
        4.0 * gaussian(x, y, 0.0, -52.0, 22.0, 5.0) - 2.0 * gaussian(x, y, 0.0, -52.0, 18.0, 1.5);
    let chin = 6.0 * gaussian(x, y, 0.0, -85.0, 20.0, 12.0);
    // A slight left/right asymmetry so that no mirror symmetry can fool registration.
    let cheek = 3.0 * gaussian(x, y, 40.0, -30.0, 18.0, 18.0);
    cap + nose + eyes + brow + lips + chin + cheek - FACE_DEPTH_MM * 0.5
}

/// A deterministic face-like open surface with `(resolution + 1)²` vertices and
/// `2 · resolution²` triangles (`resolution` is clamped to 2..=2048), with UVs and
/// normals. `face_like(100)` has 10 201 vertices.
pub fn face_like(resolution: u32) -> TriangleMesh {
    let r = resolution.clamp(2, 2048);
    let side = r + 1;
    let count = (side * side) as usize;
    let mut positions = Vec::with_capacity(count);
    let mut uvs = Vec::with_capacity(count);
    for j in 0..side {
        for i in 0..side {
            let s = 2.0 * i as f32 / r as f32 - 1.0;
            let t = 2.0 * j as f32 / r as f32 - 1.0;
            // Square to disc (elliptical grid mapping) so the footprint is an ellipse.
            let a = s * (1.0 - 0.5 * t * t).max(0.0).sqrt();
            let b = t * (1.0 - 0.5 * s * s).max(0.0).sqrt();
            let x = FACE_HALF_WIDTH_MM * a;
            let y = FACE_HALF_HEIGHT_MM * b;
            positions.push(Vec3::new(x, y, face_height(x, y, a * a + b * b)));
            uvs.push(Vec2::new(0.5 * (s + 1.0), 0.5 * (t + 1.0)));
        }
    }
    let mut triangles = Vec::with_capacity(2 * (r * r) as usize);
    for j in 0..r {
        for i in 0..r {
            let a = j * side + i;
            let b = a + 1;
            let c = a + side + 1;
            let d = a + side;
            // Alternate the diagonal so the mesh has no preferred direction.
            if (i + j) % 2 == 0 {
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            } else {
                triangles.push([a, b, d]);
                triangles.push([b, c, d]);
            }
        }
    }
    let normals = vertex_normals(&positions, &triangles).ok();
    TriangleMesh {
        positions,
        triangles,
        uvs: Some(uvs),
        normals,
        tangents: None,
        colors: None,
    }
}

/// A closed icosphere of `radius_mm` centred at the origin, with outward normals and no
/// UVs. `subdivisions` is clamped to 0..=7 (`10 · 4^s + 2` vertices).
pub fn icosphere(radius_mm: f32, subdivisions: u32) -> TriangleMesh {
    let phi = (1.0 + 5.0_f32.sqrt()) * 0.5;
    let mut positions: Vec<Vec3> = [
        (-1.0, phi, 0.0),
        (1.0, phi, 0.0),
        (-1.0, -phi, 0.0),
        (1.0, -phi, 0.0),
        (0.0, -1.0, phi),
        (0.0, 1.0, phi),
        (0.0, -1.0, -phi),
        (0.0, 1.0, -phi),
        (phi, 0.0, -1.0),
        (phi, 0.0, 1.0),
        (-phi, 0.0, -1.0),
        (-phi, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions.min(7) {
        let mut midpoint: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::with_capacity(triangles.len() * 4);
        let mut mid = |a: u32, b: u32, positions: &mut Vec<Vec3>| -> u32 {
            let key = (a.min(b), a.max(b));
            *midpoint.entry(key).or_insert_with(|| {
                let p = (positions[a as usize] + positions[b as usize]).normalize();
                positions.push(p);
                (positions.len() - 1) as u32
            })
        };
        for &[a, b, c] in &triangles {
            let ab = mid(a, b, &mut positions);
            let bc = mid(b, c, &mut positions);
            let ca = mid(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    let normals = positions.clone();
    for p in &mut positions {
        *p *= radius_mm;
    }
    TriangleMesh {
        positions,
        triangles,
        uvs: None,
        normals: Some(normals),
        tangents: None,
        colors: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn face_like_is_valid_and_face_sized() {
        let m = face_like(100);
        assert_eq!(m.vertex_count(), 101 * 101);
        assert_eq!(m.triangle_count(), 2 * 100 * 100);
        m.validate().unwrap();
        let d = m.bounds().unwrap().diagonal();
        assert!((200.0..350.0).contains(&d), "diagonal {d}");
        // Normals point roughly out of the face (+z) in the middle.
        let n = m.normals.as_ref().unwrap()[50 * 101 + 50];
        assert!(n.z > 0.5);
    }

    #[test]
    fn icosphere_counts() {
        let m = icosphere(10.0, 2);
        assert_eq!(m.vertex_count(), 10 * 16 + 2);
        assert_eq!(m.triangle_count(), 20 * 16);
        m.validate().unwrap();
    }
}
