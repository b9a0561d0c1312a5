//! MikkTSpace tangents for normal mapping.
//!
//! Objective: per-vertex tangent frames compatible with the MikkTSpace convention used by
//! Blender, Substance and glTF, so that baked normal maps render correctly.
//!
//! Input: `n × 3` positions (mm), `n × 3` unit normals, `n × 2` UVs (origin bottom-left)
//! and `m × 3` triangles. Output: `n × 4` tangents: `xyz` a unit tangent orthogonal to
//! the vertex normal (pointing along increasing `u`), `w = ±1` the handedness such that
//! `bitangent = w · (normal × tangent)`.
//!
//! Method: the `mikktspace` crate computes one tangent per triangle corner. Corners of one
//! vertex that MikkTSpace keeps in one smoothing group receive identical tangents; where
//! it splits a vertex (rare: mirrored UVs or hard edges sharing an index) the corner
//! tangents are averaged, then every tangent is Gram–Schmidt orthogonalised against the
//! normal and normalised. The handedness is the sign of the sum of the corner signs.
//! Vertices without a usable tangent (no UV gradient) get an arbitrary unit vector
//! orthogonal to the normal, `w = 1`.

use glam::{Vec2, Vec3, Vec4};

use crate::{MeshError, TriangleMesh};

struct Geometry<'a> {
    positions: &'a [Vec3],
    normals: &'a [Vec3],
    uvs: &'a [Vec2],
    triangles: &'a [[u32; 3]],
    tangent_sum: Vec<Vec3>,
    sign_sum: Vec<f32>,
}

impl Geometry<'_> {
    fn vertex(&self, face: usize, vert: usize) -> usize {
        self.triangles
            .get(face)
            .and_then(|t| t.get(vert))
            .map_or(0, |&v| v as usize)
    }
}

impl mikktspace::Geometry for Geometry<'_> {
    fn num_faces(&self) -> usize {
        self.triangles.len()
    }
    fn num_vertices_of_face(&self, _face: usize) -> usize {
        3
    }
    fn position(&self, face: usize, vert: usize) -> [f32; 3] {
        self.positions
            .get(self.vertex(face, vert))
            .map_or([0.0; 3], |p| p.to_array())
    }
    fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
        self.normals
            .get(self.vertex(face, vert))
            .map_or([0.0, 0.0, 1.0], |n| n.to_array())
    }
    fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
        self.uvs
            .get(self.vertex(face, vert))
            .map_or([0.0; 2], |t| t.to_array())
    }
    fn set_tangent_encoded(&mut self, tangent: [f32; 4], face: usize, vert: usize) {
        let v = self.vertex(face, vert);
        if let (Some(t), Some(s)) = (self.tangent_sum.get_mut(v), self.sign_sum.get_mut(v)) {
            *t += Vec3::new(tangent[0], tangent[1], tangent[2]);
            *s += tangent[3];
        }
    }
}

/// Computes MikkTSpace tangents (see the module documentation).
///
/// Errors: attribute lengths differ, an index is out of range, a value is not finite,
/// there are no triangles, or MikkTSpace rejects the geometry.
pub fn compute_tangents(
    positions: &[Vec3],
    normals: &[Vec3],
    uvs: &[Vec2],
    triangles: &[[u32; 3]],
) -> Result<Vec<Vec4>, MeshError> {
    let n = positions.len();
    if n == 0 || triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    if normals.len() != n {
        return Err(MeshError::AttributeLength {
            what: "normal",
            len: normals.len(),
            vertex_count: n,
        });
    }
    if uvs.len() != n {
        return Err(MeshError::AttributeLength {
            what: "uv",
            len: uvs.len(),
            vertex_count: n,
        });
    }
    for (t, tri) in triangles.iter().enumerate() {
        if let Some(&v) = tri.iter().find(|&&v| v as usize >= n) {
            return Err(MeshError::IndexOutOfRange {
                triangle: t,
                index: u64::from(v),
                vertex_count: n,
            });
        }
    }
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(MeshError::NonFinite {
            what: "position",
            index: i,
        });
    }
    if let Some(i) = normals.iter().position(|p| !p.is_finite()) {
        return Err(MeshError::NonFinite {
            what: "normal",
            index: i,
        });
    }
    if let Some(i) = uvs.iter().position(|p| !p.is_finite()) {
        return Err(MeshError::NonFinite {
            what: "uv",
            index: i,
        });
    }
    let mut geometry = Geometry {
        positions,
        normals,
        uvs,
        triangles,
        tangent_sum: vec![Vec3::ZERO; n],
        sign_sum: vec![0.0; n],
    };
    let generated = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        mikktspace::generate_tangents(&mut geometry)
    }));
    match generated {
        Ok(true) => {}
        Ok(false) => {
            return Err(MeshError::Degenerate(
                "MikkTSpace could not generate tangents for this geometry".into(),
            ));
        }
        Err(_) => {
            return Err(MeshError::Invalid(
                "MikkTSpace failed internally on this geometry".into(),
            ));
        }
    }
    let tangents = geometry
        .tangent_sum
        .iter()
        .zip(&geometry.sign_sum)
        .zip(normals)
        .map(|((&t, &s), &nrm)| {
            let nrm = nrm.try_normalize().unwrap_or(Vec3::Z);
            let ortho = t - nrm * nrm.dot(t);
            let dir = ortho
                .try_normalize()
                .unwrap_or_else(|| nrm.any_orthonormal_vector());
            dir.extend(if s < 0.0 { -1.0 } else { 1.0 })
        })
        .collect();
    Ok(tangents)
}

impl TriangleMesh {
    /// Fills `self.tangents` from the mesh's normals and UVs (computing normals first if
    /// they are missing). Errors: the mesh has no UVs, or see [`compute_tangents`].
    pub fn compute_tangents(&mut self) -> Result<(), MeshError> {
        if self.normals.is_none() {
            self.recompute_normals()?;
        }
        let (Some(normals), Some(uvs)) = (&self.normals, &self.uvs) else {
            return Err(MeshError::Invalid(
                "tangents need UVs, and this mesh has none".into(),
            ));
        };
        self.tangents = Some(compute_tangents(
            &self.positions,
            normals,
            uvs,
            &self.triangles,
        )?);
        Ok(())
    }
}
