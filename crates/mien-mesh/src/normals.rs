//! Face normals and area-weighted vertex normals.
//!
//! Objective: per-triangle unit normals and per-vertex unit normals, where a vertex
//! normal is the normalised sum of the *unnormalised* normals `(b − a) × (c − a)` of the
//! incident triangles (so each triangle is weighted by twice its area).
//!
//! Input: `n × 3` positions (mm) and `m × 3` triangle indices. Output: `n × 3` (vertex)
//! or `m × 3` (face) unit vectors written into a caller-provided buffer.
//!
//! Sign convention: triangles are counter-clockwise seen from outside, so normals follow
//! the right-hand rule `(b − a) × (c − a)` and point outwards.
//!
//! The `compute_*` functions never allocate: the model produces a new vertex buffer on
//! every slider move and the normals are recomputed into the same buffer each time.
//! A vertex without any non-degenerate incident triangle gets [`FALLBACK_NORMAL`]
//! (+z, out of the face) so that shaders never see a zero or NaN normal.

use glam::Vec3;

use crate::{MeshError, TriangleMesh};

/// Normal given to vertices (and degenerate faces) whose normal is undefined.
pub const FALLBACK_NORMAL: Vec3 = Vec3::Z;

fn corners(positions: &[Vec3], tri: &[u32; 3], t: usize) -> Result<[Vec3; 3], MeshError> {
    let n = positions.len();
    let get = |v: u32| {
        positions
            .get(v as usize)
            .copied()
            .ok_or(MeshError::IndexOutOfRange {
                triangle: t,
                index: u64::from(v),
                vertex_count: n,
            })
    };
    Ok([get(tri[0])?, get(tri[1])?, get(tri[2])?])
}

/// Writes area-weighted unit vertex normals of `positions`/`triangles` into `out`
/// (`out.len()` must equal `positions.len()`). Allocation-free.
///
/// Errors: [`MeshError::AttributeLength`] if `out` has the wrong length,
/// [`MeshError::IndexOutOfRange`] for a bad index (then `out` holds partial sums).
pub fn compute_vertex_normals(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    out: &mut [Vec3],
) -> Result<(), MeshError> {
    if out.len() != positions.len() {
        return Err(MeshError::AttributeLength {
            what: "normal",
            len: out.len(),
            vertex_count: positions.len(),
        });
    }
    out.fill(Vec3::ZERO);
    for (t, tri) in triangles.iter().enumerate() {
        let [a, b, c] = corners(positions, tri, t)?;
        let weighted = (b - a).cross(c - a);
        for &v in tri {
            // In range: checked by `corners`.
            if let Some(slot) = out.get_mut(v as usize) {
                *slot += weighted;
            }
        }
    }
    for nrm in out.iter_mut() {
        *nrm = nrm.try_normalize().unwrap_or(FALLBACK_NORMAL);
    }
    Ok(())
}

/// Writes the unit normal of every triangle into `out` (`out.len()` must equal
/// `triangles.len()`). Degenerate triangles get [`FALLBACK_NORMAL`]. Allocation-free.
pub fn compute_face_normals(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    out: &mut [Vec3],
) -> Result<(), MeshError> {
    if out.len() != triangles.len() {
        return Err(MeshError::AttributeLength {
            what: "face normal",
            len: out.len(),
            vertex_count: triangles.len(),
        });
    }
    for (t, (tri, slot)) in triangles.iter().zip(out.iter_mut()).enumerate() {
        let [a, b, c] = corners(positions, tri, t)?;
        *slot = (b - a)
            .cross(c - a)
            .try_normalize()
            .unwrap_or(FALLBACK_NORMAL);
    }
    Ok(())
}

/// Allocating convenience wrapper around [`compute_vertex_normals`].
pub fn vertex_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Vec<Vec3>, MeshError> {
    let mut out = vec![Vec3::ZERO; positions.len()];
    compute_vertex_normals(positions, triangles, &mut out)?;
    Ok(out)
}

/// Allocating convenience wrapper around [`compute_face_normals`].
pub fn face_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Vec<Vec3>, MeshError> {
    let mut out = vec![Vec3::ZERO; triangles.len()];
    compute_face_normals(positions, triangles, &mut out)?;
    Ok(out)
}

impl TriangleMesh {
    /// Recomputes `self.normals` as area-weighted vertex normals, reusing the existing
    /// buffer when it has the right length.
    pub fn recompute_normals(&mut self) -> Result<(), MeshError> {
        let n = self.positions.len();
        let mut buf = self.normals.take().unwrap_or_default();
        buf.resize(n, Vec3::ZERO);
        let result = compute_vertex_normals(&self.positions, &self.triangles, &mut buf);
        self.normals = Some(buf);
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_triangle_points_along_plus_z() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let mut out = [Vec3::ZERO; 3];
        compute_vertex_normals(&p, &[[0, 1, 2]], &mut out).unwrap();
        for n in out {
            assert!((n - Vec3::Z).length() < 1e-6);
        }
    }

    #[test]
    fn wrong_buffer_length_and_bad_index_are_errors() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let mut short = [Vec3::ZERO; 2];
        assert!(compute_vertex_normals(&p, &[[0, 1, 2]], &mut short).is_err());
        let mut out = [Vec3::ZERO; 3];
        assert!(matches!(
            compute_vertex_normals(&p, &[[0, 1, 7]], &mut out),
            Err(MeshError::IndexOutOfRange {
                triangle: 0,
                index: 7,
                ..
            })
        ));
    }

    #[test]
    fn isolated_vertex_gets_fallback() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ONE];
        let n = vertex_normals(&p, &[[0, 1, 2]]).unwrap();
        assert_eq!(n[3], FALLBACK_NORMAL);
    }
}
