//! Bounding-volume hierarchy over the triangles of a mesh.
//!
//! Objective: a flat, cache-friendly tree of axis-aligned boxes over `m` triangles so
//! that spatial queries (closest point, see [`crate::closest_point`]) visit only a few
//! leaves.
//!
//! Input: `n × 3` positions (mm, finite) and `m × 3` triangle indices.
//!
//! Method: top-down build with the surface-area heuristic evaluated on
//! [`SAH_BINS`] centroid bins along the widest centroid axis; a node becomes a leaf when
//! it holds at most [`MAX_LEAF_TRIANGLES`] triangles, when no split beats the leaf cost,
//! or at depth [`MAX_DEPTH`] (so that a traversal stack of [`TRAVERSAL_STACK_SIZE`]
//! entries always suffices). Nodes are stored depth-first in one `Vec`: an interior
//! node's left child is the next node, its right child is at `right_or_first`. The
//! triangle corners are copied into leaf order so that queries never touch the mesh.
//! [`Bvh::refit`] updates the boxes after the vertices move (same topology), which is
//! much cheaper than a rebuild when the model deforms the mesh.

use glam::Vec3;

use crate::{Aabb, MeshError};

/// Maximum triangles in a leaf.
pub const MAX_LEAF_TRIANGLES: usize = 4;
/// Number of SAH bins per split.
pub const SAH_BINS: usize = 12;
/// Maximum depth of the tree (root = 0).
pub const MAX_DEPTH: usize = 60;
/// Size of the fixed traversal stack; always larger than [`MAX_DEPTH`] + 1.
pub const TRAVERSAL_STACK_SIZE: usize = 64;

/// One node of the flat tree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhNode {
    pub min: Vec3,
    pub max: Vec3,
    /// Interior: index of the right child (the left child is this index + 1).
    /// Leaf: index of the first triangle in [`Bvh::triangle_ids`].
    pub right_or_first: u32,
    /// Number of triangles for a leaf, 0 for an interior node.
    pub count: u32,
}

impl BvhNode {
    pub fn is_leaf(&self) -> bool {
        self.count > 0
    }

    /// Squared distance from `p` to the node's box (0 inside).
    #[inline]
    pub fn distance_sq(&self, p: Vec3) -> f32 {
        let d = (self.min - p).max(p - self.max).max(Vec3::ZERO);
        d.length_squared()
    }
}

/// A BVH over triangles with its own copy of the triangle corners.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    pub(crate) nodes: Vec<BvhNode>,
    /// Corners of each triangle, in leaf order.
    pub(crate) corners: Vec<[Vec3; 3]>,
    /// Original index of each triangle, in leaf order.
    pub(crate) triangle_ids: Vec<u32>,
    /// The mesh's triangles (for [`Bvh::refit`]).
    triangles: Vec<[u32; 3]>,
    vertex_count: usize,
}

struct BuildTriangle {
    min: Vec3,
    max: Vec3,
    centroid: Vec3,
    id: u32,
}

fn surface_area(min: Vec3, max: Vec3) -> f32 {
    let d = (max - min).max(Vec3::ZERO);
    2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
}

impl Bvh {
    /// Builds the tree. Errors: no triangles ([`MeshError::Empty`]), an index out of
    /// range, a non-finite position used by a triangle, more than `u32::MAX` triangles.
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Self, MeshError> {
        if triangles.is_empty() || positions.is_empty() {
            return Err(MeshError::Empty);
        }
        if u32::try_from(triangles.len()).is_err() {
            return Err(MeshError::TooLarge {
                what: "BVH triangles",
                count: triangles.len() as u64,
                limit: u64::from(u32::MAX),
            });
        }
        let mut items = Vec::with_capacity(triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            let c = fetch_corners(positions, tri, t)?;
            let min = c[0].min(c[1]).min(c[2]);
            let max = c[0].max(c[1]).max(c[2]);
            items.push(BuildTriangle {
                min,
                max,
                centroid: (c[0] + c[1] + c[2]) / 3.0,
                id: t as u32,
            });
        }
        let mut nodes = Vec::with_capacity(2 * triangles.len() / MAX_LEAF_TRIANGLES + 1);
        build_node(&mut items, 0, 0, &mut nodes);
        let mut bvh = Bvh {
            nodes,
            corners: Vec::with_capacity(items.len()),
            triangle_ids: items.iter().map(|it| it.id).collect(),
            triangles: triangles.to_vec(),
            vertex_count: positions.len(),
        };
        for &id in &bvh.triangle_ids {
            bvh.corners.push(fetch_corners(
                positions,
                &triangles[id as usize],
                id as usize,
            )?);
        }
        Ok(bvh)
    }

    /// Builds the tree of a mesh.
    pub fn from_mesh(mesh: &crate::TriangleMesh) -> Result<Self, MeshError> {
        Self::build(&mesh.positions, &mesh.triangles)
    }

    /// Updates the triangle corners and all boxes for moved vertices (same topology and
    /// vertex count as at build time). The tree structure is kept, so query speed
    /// degrades gracefully for large deformations; rebuild then.
    pub fn refit(&mut self, positions: &[Vec3]) -> Result<(), MeshError> {
        if positions.len() != self.vertex_count {
            return Err(MeshError::LengthMismatch {
                what: "positions",
                len: positions.len(),
                other: "BVH vertices",
                other_len: self.vertex_count,
            });
        }
        for (slot, &id) in self.corners.iter_mut().zip(&self.triangle_ids) {
            let tri = self
                .triangles
                .get(id as usize)
                .ok_or_else(|| MeshError::Invalid("BVH is corrupt".into()))?;
            *slot = fetch_corners(positions, tri, id as usize)?;
        }
        // Children always follow their parent, so a reverse sweep sees children first.
        for i in (0..self.nodes.len()).rev() {
            let node = self.nodes[i];
            let (min, max) = if node.is_leaf() {
                let start = node.right_or_first as usize;
                let end = start + node.count as usize;
                let mut min = Vec3::splat(f32::INFINITY);
                let mut max = Vec3::splat(f32::NEG_INFINITY);
                for c in self.corners.get(start..end).unwrap_or(&[]) {
                    min = min.min(c[0]).min(c[1]).min(c[2]);
                    max = max.max(c[0]).max(c[1]).max(c[2]);
                }
                (min, max)
            } else {
                let (l, r) = (
                    self.nodes.get(i + 1),
                    self.nodes.get(node.right_or_first as usize),
                );
                match (l, r) {
                    (Some(l), Some(r)) => (l.min.min(r.min), l.max.max(r.max)),
                    _ => return Err(MeshError::Invalid("BVH is corrupt".into())),
                }
            };
            self.nodes[i].min = min;
            self.nodes[i].max = max;
        }
        Ok(())
    }

    /// The flat node array (root first).
    pub fn nodes(&self) -> &[BvhNode] {
        &self.nodes
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangle_ids.len()
    }

    /// Bounds of the whole mesh.
    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(
            Aabb {
                min: Vec3::ZERO,
                max: Vec3::ZERO,
            },
            |n| Aabb {
                min: n.min,
                max: n.max,
            },
        )
    }

    /// Maximum depth of the built tree (root = 0).
    pub fn depth(&self) -> usize {
        let mut max_depth = 0;
        let mut stack = [(0u32, 0usize); TRAVERSAL_STACK_SIZE];
        let mut len = 1;
        while len > 0 {
            len -= 1;
            let (i, d) = stack[len];
            max_depth = max_depth.max(d);
            let Some(node) = self.nodes.get(i as usize) else {
                continue;
            };
            if !node.is_leaf() && len + 2 <= TRAVERSAL_STACK_SIZE {
                stack[len] = (i + 1, d + 1);
                stack[len + 1] = (node.right_or_first, d + 1);
                len += 2;
            }
        }
        max_depth
    }
}

fn fetch_corners(positions: &[Vec3], tri: &[u32; 3], t: usize) -> Result<[Vec3; 3], MeshError> {
    let n = positions.len();
    let mut out = [Vec3::ZERO; 3];
    for (slot, &v) in out.iter_mut().zip(tri) {
        let p = *positions
            .get(v as usize)
            .ok_or(MeshError::IndexOutOfRange {
                triangle: t,
                index: u64::from(v),
                vertex_count: n,
            })?;
        if !p.is_finite() {
            return Err(MeshError::NonFinite {
                what: "position",
                index: v as usize,
            });
        }
        *slot = p;
    }
    Ok(out)
}

/// Builds the subtree over `items` (which it reorders) and returns its node index.
fn build_node(
    items: &mut [BuildTriangle],
    first: usize,
    depth: usize,
    nodes: &mut Vec<BvhNode>,
) -> usize {
    let mut min = Vec3::splat(f32::INFINITY);
    let mut max = Vec3::splat(f32::NEG_INFINITY);
    let mut cmin = Vec3::splat(f32::INFINITY);
    let mut cmax = Vec3::splat(f32::NEG_INFINITY);
    for it in items.iter() {
        min = min.min(it.min);
        max = max.max(it.max);
        cmin = cmin.min(it.centroid);
        cmax = cmax.max(it.centroid);
    }
    let index = nodes.len();
    nodes.push(BvhNode {
        min,
        max,
        right_or_first: first as u32,
        count: items.len() as u32,
    });
    if items.len() <= MAX_LEAF_TRIANGLES || depth >= MAX_DEPTH {
        return index;
    }
    let extent = cmax - cmin;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let lo = cmin[axis];
    let span = extent[axis];
    if span.is_nan() || span <= 0.0 {
        return index; // all centroids coincide: cannot split
    }
    // Binned SAH.
    let mut bin_count = [0usize; SAH_BINS];
    let mut bin_min = [Vec3::splat(f32::INFINITY); SAH_BINS];
    let mut bin_max = [Vec3::splat(f32::NEG_INFINITY); SAH_BINS];
    let bin_of =
        |c: f32| -> usize { (((c - lo) / span * SAH_BINS as f32) as usize).min(SAH_BINS - 1) };
    for it in items.iter() {
        let b = bin_of(it.centroid[axis]);
        bin_count[b] += 1;
        bin_min[b] = bin_min[b].min(it.min);
        bin_max[b] = bin_max[b].max(it.max);
    }
    // Sweep from the right to get the cost of each right part.
    let mut right_area = [0.0f32; SAH_BINS];
    let mut right_count = [0usize; SAH_BINS];
    let (mut rmin, mut rmax, mut rc) = (
        Vec3::splat(f32::INFINITY),
        Vec3::splat(f32::NEG_INFINITY),
        0usize,
    );
    for b in (1..SAH_BINS).rev() {
        rmin = rmin.min(bin_min[b]);
        rmax = rmax.max(bin_max[b]);
        rc += bin_count[b];
        right_area[b] = surface_area(rmin, rmax);
        right_count[b] = rc;
    }
    let (mut lmin, mut lmax, mut lc) = (
        Vec3::splat(f32::INFINITY),
        Vec3::splat(f32::NEG_INFINITY),
        0usize,
    );
    let mut best = (f32::INFINITY, 0usize);
    for split in 1..SAH_BINS {
        lmin = lmin.min(bin_min[split - 1]);
        lmax = lmax.max(bin_max[split - 1]);
        lc += bin_count[split - 1];
        if lc == 0 || right_count[split] == 0 {
            continue;
        }
        let cost =
            surface_area(lmin, lmax) * lc as f32 + right_area[split] * right_count[split] as f32;
        if cost < best.0 {
            best = (cost, split);
        }
    }
    let parent_area = surface_area(min, max).max(f32::MIN_POSITIVE);
    // Leaf cost = count (one intersection per triangle); traversal cost ≈ 1 box test.
    let split_cost = 1.0 + best.0 / parent_area;
    let mid = if best.1 > 0 && split_cost < items.len() as f32 {
        partition(items, |it| bin_of(it.centroid[axis]) < best.1)
    } else if items.len() > 4 * MAX_LEAF_TRIANGLES {
        // SAH found nothing useful but the node is big: median split keeps depth bounded.
        let m = items.len() / 2;
        items.select_nth_unstable_by(m, |a, b| a.centroid[axis].total_cmp(&b.centroid[axis]));
        m
    } else {
        return index;
    };
    if mid == 0 || mid == items.len() {
        return index;
    }
    nodes[index].count = 0;
    let (left, right) = items.split_at_mut(mid);
    build_node(left, first, depth + 1, nodes);
    let right_index = build_node(right, first + mid, depth + 1, nodes);
    nodes[index].right_or_first = right_index as u32;
    index
}

/// In-place partition: items satisfying `pred` first; returns their count.
fn partition(items: &mut [BuildTriangle], pred: impl Fn(&BuildTriangle) -> bool) -> usize {
    let mut i = 0;
    for j in 0..items.len() {
        if pred(&items[j]) {
            items.swap(i, j);
            i += 1;
        }
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural::face_like;

    #[test]
    fn every_triangle_is_in_exactly_one_leaf_and_boxes_nest() {
        let m = face_like(40);
        let bvh = Bvh::from_mesh(&m).unwrap();
        let mut seen = vec![0u32; m.triangle_count()];
        for node in bvh.nodes() {
            if node.is_leaf() {
                for k in node.right_or_first..node.right_or_first + node.count {
                    seen[bvh.triangle_ids[k as usize] as usize] += 1;
                    for c in bvh.corners[k as usize] {
                        assert!(c.cmpge(node.min).all() && c.cmple(node.max).all());
                    }
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
        assert!(bvh.depth() <= MAX_DEPTH);
    }

    #[test]
    fn degenerate_input() {
        assert!(matches!(Bvh::build(&[], &[]), Err(MeshError::Empty)));
        let p = [Vec3::ZERO; 3];
        // All triangles identical: cannot split, still a valid tree.
        let tris = vec![[0u32, 1, 2]; 100];
        let bvh = Bvh::build(&p, &tris).unwrap();
        assert_eq!(bvh.triangle_count(), 100);
        let bad = [Vec3::ZERO, Vec3::NAN, Vec3::X];
        assert!(matches!(
            Bvh::build(&bad, &[[0, 1, 2]]),
            Err(MeshError::NonFinite { index: 1, .. })
        ));
    }
}
