//! The triangle mesh every part of mien exchanges.
//!
//! Positions are in millimetres, in a right-handed frame with +y up and +z pointing out
//! of the face (the ICT Face Model convention). Triangles are counter-clockwise when seen
//! from outside (their right-hand normal points outwards).

use glam::{Vec2, Vec3, Vec4};

use crate::MeshError;

/// Axis-aligned bounding box, in millimetres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    /// The box of a point set; `None` for an empty set.
    pub fn from_points(points: &[Vec3]) -> Option<Self> {
        let first = *points.first()?;
        let mut b = Aabb {
            min: first,
            max: first,
        };
        for &p in &points[1..] {
            b.min = b.min.min(p);
            b.max = b.max.max(p);
        }
        Some(b)
    }
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }
    /// Length of the diagonal.
    pub fn diagonal(&self) -> f32 {
        self.size().length()
    }
}

/// An indexed triangle mesh with optional per-vertex attributes.
///
/// Every optional attribute, when present, has exactly one entry per position
/// (`validate` checks this). Attributes are per vertex: loaders split vertices where a
/// file has seams (different UVs or normals at one position).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    /// `n × 3` vertex positions in millimetres.
    pub positions: Vec<Vec3>,
    /// `m × 3` vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// `n × 2` texture coordinates, origin bottom-left (OBJ convention), or `None`.
    pub uvs: Option<Vec<Vec2>>,
    /// `n × 3` unit normals, or `None`.
    pub normals: Option<Vec<Vec3>>,
    /// `n × 4` tangents: xyz unit tangent, w = ±1 bitangent sign (MikkTSpace), or `None`.
    pub tangents: Option<Vec<Vec4>>,
    /// `n × 4` linear RGBA colours in [0, 1], or `None`.
    pub colors: Option<Vec<Vec4>>,
}

impl TriangleMesh {
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::from_points(&self.positions)
    }

    /// Checks the invariants: at least one triangle, finite positions, indices in range,
    /// attribute lengths equal to the vertex count, finite attributes.
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.positions.is_empty() || self.triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        let n = self.positions.len();
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(MeshError::NonFinite {
                what: "position",
                index: i,
            });
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            for &v in tri {
                if v as usize >= n {
                    return Err(MeshError::IndexOutOfRange {
                        triangle: t,
                        index: v as u64,
                        vertex_count: n,
                    });
                }
            }
        }
        fn check_len<T>(
            what: &'static str,
            attr: &Option<Vec<T>>,
            n: usize,
        ) -> Result<(), MeshError> {
            match attr {
                Some(a) if a.len() != n => Err(MeshError::AttributeLength {
                    what,
                    len: a.len(),
                    vertex_count: n,
                }),
                _ => Ok(()),
            }
        }
        check_len("uv", &self.uvs, n)?;
        check_len("normal", &self.normals, n)?;
        check_len("tangent", &self.tangents, n)?;
        check_len("color", &self.colors, n)?;
        if let Some(i) = self
            .uvs
            .as_ref()
            .and_then(|a| a.iter().position(|x| !x.is_finite()))
        {
            return Err(MeshError::NonFinite {
                what: "uv",
                index: i,
            });
        }
        if let Some(i) = self
            .normals
            .as_ref()
            .and_then(|a| a.iter().position(|x| !x.is_finite()))
        {
            return Err(MeshError::NonFinite {
                what: "normal",
                index: i,
            });
        }
        if let Some(i) = self
            .tangents
            .as_ref()
            .and_then(|a| a.iter().position(|x| !x.is_finite()))
        {
            return Err(MeshError::NonFinite {
                what: "tangent",
                index: i,
            });
        }
        if let Some(i) = self
            .colors
            .as_ref()
            .and_then(|a| a.iter().position(|x| !x.is_finite()))
        {
            return Err(MeshError::NonFinite {
                what: "color",
                index: i,
            });
        }
        Ok(())
    }

    /// Number of degenerate triangles: repeated indices, or an area below
    /// `1e-12 · (longest edge)²` (zero-area slivers). Out-of-range indices count as
    /// degenerate too (use [`TriangleMesh::validate`] to reject them).
    pub fn count_degenerate_triangles(&self) -> usize {
        self.triangles
            .iter()
            .filter(|t| {
                if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                    return true;
                }
                let (Some(a), Some(b), Some(c)) = (
                    self.positions.get(t[0] as usize),
                    self.positions.get(t[1] as usize),
                    self.positions.get(t[2] as usize),
                ) else {
                    return true;
                };
                let (a, b, c) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
                let double_area = (b - a).cross(c - a).length();
                let longest = (b - a)
                    .length_squared()
                    .max((c - b).length_squared())
                    .max((a - c).length_squared());
                double_area <= 2e-12 * longest
            })
            .count()
    }

    /// Multiplies every position by `factor` (e.g. 10 to go from cm to mm).
    pub fn scale(&mut self, factor: f32) {
        for p in &mut self.positions {
            *p *= factor;
        }
    }
}
