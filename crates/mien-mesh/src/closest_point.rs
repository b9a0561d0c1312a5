//! Exact closest point on a triangle mesh, accelerated by a [`Bvh`].
//!
//! Objective: for a query point `q` (mm), find the point of the mesh surface nearest to
//! it: the triangle, the point, its barycentric coordinates and the squared distance,
//! optionally only within a maximum distance.
//!
//! Point–triangle distance uses Ericson's Voronoi-region method (*Real-Time Collision
//! Detection*, §5.1.5): the query is classified against the vertex, edge and face regions
//! of the triangle with dot products only, and projected onto the feature it lies in.
//! Degenerate (zero-area) triangles are handled as their three edges. Barycentric
//! coordinates `(u, v, w)` weight the corners `(a, b, c)`: `point = u·a + v·b + w·c`,
//! `u + v + w = 1`, all ≥ 0.
//!
//! Queries are allocation-free: the traversal uses a fixed stack of
//! [`crate::bvh::TRAVERSAL_STACK_SIZE`] entries (the tree depth is bounded at build
//! time), visits the nearer child first and prunes boxes farther than the best hit.

use glam::Vec3;

use crate::bvh::{Bvh, TRAVERSAL_STACK_SIZE};

/// The nearest surface point found by [`Bvh::closest_point`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestHit {
    /// The closest point on the surface, mm.
    pub point: Vec3,
    /// Index of the triangle (in the mesh's numbering) containing `point`.
    pub triangle: u32,
    /// Barycentric coordinates of `point` with respect to the triangle's corners.
    pub barycentric: Vec3,
    /// Squared distance from the query to `point`, mm².
    pub distance_sq: f32,
}

impl ClosestHit {
    /// Distance from the query to the hit, mm.
    pub fn distance(&self) -> f32 {
        self.distance_sq.sqrt()
    }
}

#[inline]
fn safe_div(n: f32, d: f32) -> f32 {
    if d != 0.0 { n / d } else { 0.0 }
}

/// Closest point of segment `a`–`b` to `p` and its parameter along the segment.
fn closest_on_segment(p: Vec3, a: Vec3, b: Vec3) -> (Vec3, f32) {
    let ab = b - a;
    let t = safe_div((p - a).dot(ab), ab.length_squared()).clamp(0.0, 1.0);
    (a + ab * t, t)
}

fn degenerate_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, Vec3) {
    let (pab, tab) = closest_on_segment(p, a, b);
    let (pbc, tbc) = closest_on_segment(p, b, c);
    let (pca, tca) = closest_on_segment(p, c, a);
    let candidates = [
        (pab, Vec3::new(1.0 - tab, tab, 0.0)),
        (pbc, Vec3::new(0.0, 1.0 - tbc, tbc)),
        (pca, Vec3::new(tca, 0.0, 1.0 - tca)),
    ];
    let mut best = candidates[0];
    for cand in &candidates[1..] {
        if (cand.0 - p).length_squared() < (best.0 - p).length_squared() {
            best = *cand;
        }
    }
    best
}

/// Closest point to `p` on triangle `(a, b, c)` and its barycentric coordinates
/// (Ericson's method; see the module documentation).
pub fn closest_point_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, Vec3) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Vec3::X); // vertex region A
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Vec3::Y); // vertex region B
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let denom = d1 - d3;
        if denom <= 0.0 {
            return degenerate_triangle(p, a, b, c);
        }
        let v = d1 / denom; // edge region AB
        return (a + ab * v, Vec3::new(1.0 - v, v, 0.0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Vec3::Z); // vertex region C
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let denom = d2 - d6;
        if denom <= 0.0 {
            return degenerate_triangle(p, a, b, c);
        }
        let w = d2 / denom; // edge region AC
        return (a + ac * w, Vec3::new(1.0 - w, 0.0, w));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let denom = (d4 - d3) + (d5 - d6);
        if denom <= 0.0 {
            return degenerate_triangle(p, a, b, c);
        }
        let w = (d4 - d3) / denom; // edge region BC
        return (b + (c - b) * w, Vec3::new(0.0, 1.0 - w, w));
    }
    let sum = va + vb + vc;
    if sum <= 0.0 || !sum.is_finite() {
        return degenerate_triangle(p, a, b, c);
    }
    let v = vb / sum; // face region
    let w = vc / sum;
    (a + ab * v + ac * w, Vec3::new(1.0 - v - w, v, w))
}

impl Bvh {
    /// The closest surface point to `query`; `None` only for a non-finite query.
    pub fn closest_point(&self, query: Vec3) -> Option<ClosestHit> {
        self.closest_point_within(query, f32::INFINITY)
    }

    /// The closest surface point to `query` no farther than `max_distance` (mm);
    /// `None` when there is none or the query is not finite. Allocation-free.
    pub fn closest_point_within(&self, query: Vec3, max_distance: f32) -> Option<ClosestHit> {
        if !query.is_finite() || max_distance.is_nan() || max_distance < 0.0 {
            return None;
        }
        let mut best_d2 = max_distance * max_distance;
        let mut best: Option<ClosestHit> = None;
        let root = self.nodes.first()?;
        if root.distance_sq(query) > best_d2 {
            return None;
        }
        // Each entry: node index and its box distance, computed when it was pushed.
        let mut stack = [(0u32, 0.0f32); TRAVERSAL_STACK_SIZE];
        let mut len = 1usize;
        while len > 0 {
            len -= 1;
            let (index, box_d2) = stack[len];
            if box_d2 > best_d2 {
                continue;
            }
            let Some(node) = self.nodes.get(index as usize) else {
                continue;
            };
            if node.is_leaf() {
                let start = node.right_or_first as usize;
                let end = start + node.count as usize;
                let (Some(corners), Some(ids)) = (
                    self.corners.get(start..end),
                    self.triangle_ids.get(start..end),
                ) else {
                    continue;
                };
                for (c, &id) in corners.iter().zip(ids) {
                    let (point, barycentric) = closest_point_on_triangle(query, c[0], c[1], c[2]);
                    let d2 = (point - query).length_squared();
                    if d2 <= best_d2 && best.is_none_or(|b| d2 < b.distance_sq) {
                        best_d2 = d2;
                        best = Some(ClosestHit {
                            point,
                            triangle: id,
                            barycentric,
                            distance_sq: d2,
                        });
                    }
                }
                continue;
            }
            let left = index + 1;
            let right = node.right_or_first;
            let dl = self
                .nodes
                .get(left as usize)
                .map_or(f32::INFINITY, |n| n.distance_sq(query));
            let dr = self
                .nodes
                .get(right as usize)
                .map_or(f32::INFINITY, |n| n.distance_sq(query));
            let (near, far) = if dl <= dr {
                ((left, dl), (right, dr))
            } else {
                ((right, dr), (left, dl))
            };
            if len + 2 > TRAVERSAL_STACK_SIZE {
                // Unreachable: the build bounds the depth below the stack size.
                return self.closest_point_brute_force(query, max_distance);
            }
            if far.1 <= best_d2 {
                stack[len] = far;
                len += 1;
            }
            if near.1 <= best_d2 {
                stack[len] = near;
                len += 1;
            }
        }
        best
    }

    /// Reference implementation testing every triangle (for tests and fallbacks).
    pub fn closest_point_brute_force(&self, query: Vec3, max_distance: f32) -> Option<ClosestHit> {
        if !query.is_finite() || max_distance.is_nan() || max_distance < 0.0 {
            return None;
        }
        let mut best_d2 = max_distance * max_distance;
        let mut best: Option<ClosestHit> = None;
        for (c, &id) in self.corners.iter().zip(&self.triangle_ids) {
            let (point, barycentric) = closest_point_on_triangle(query, c[0], c[1], c[2]);
            let d2 = (point - query).length_squared();
            if d2 <= best_d2 && best.is_none_or(|b| d2 < b.distance_sq) {
                best_d2 = d2;
                best = Some(ClosestHit {
                    point,
                    triangle: id,
                    barycentric,
                    distance_sq: d2,
                });
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_of_a_triangle() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let (p, bc) = closest_point_on_triangle(Vec3::new(0.25, 0.25, 1.0), a, b, c);
        assert!((p - Vec3::new(0.25, 0.25, 0.0)).length() < 1e-6);
        assert!((bc - Vec3::new(0.5, 0.25, 0.25)).length() < 1e-6);
        let (p, _) = closest_point_on_triangle(Vec3::new(-1.0, -1.0, 0.0), a, b, c);
        assert_eq!(p, a);
        let (p, _) = closest_point_on_triangle(Vec3::new(2.0, -0.1, 0.0), a, b, c);
        assert_eq!(p, b);
        let (p, bc) = closest_point_on_triangle(Vec3::new(1.0, 1.0, 0.0), a, b, c);
        assert!((p - Vec3::new(0.5, 0.5, 0.0)).length() < 1e-6);
        assert!((bc - Vec3::new(0.0, 0.5, 0.5)).length() < 1e-6);
    }

    #[test]
    fn degenerate_triangles_give_finite_answers() {
        let (p, bc) = closest_point_on_triangle(Vec3::ONE, Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
        assert_eq!(p, Vec3::ZERO);
        assert!(bc.is_finite());
        let (p, bc) =
            closest_point_on_triangle(Vec3::new(0.5, 1.0, 0.0), Vec3::ZERO, Vec3::X, Vec3::X * 2.0);
        assert!((p - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6, "{p}");
        assert!(bc.is_finite());
    }
}
