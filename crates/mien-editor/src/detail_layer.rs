//! A per-vertex detail layer of a face slot: scalar displacements along the face's
//! vertex normals, added after the model is evaluated, so the detail follows every
//! expression, viseme, preset and transfer edit of the face (thesis §3.4.3, "Expression
//! synthesis on raw data": the fine detail of a registered scan kept on top of the model).
//!
//! Input: one displacement per template vertex, mm, positive outwards (along the unit
//! vertex normal of the decoded face). Must not depend on egui or the GPU.

use std::sync::Arc;

use glam::Vec3;

/// Largest displacement a detail layer may hold, mm: registration refinements stay
/// within a few millimetres; anything larger is a broken file, not detail.
pub const MAX_DETAIL_MM: f32 = 25.0;

/// Why a detail layer was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetailError {
    #[error("the detail layer has {got} values, the model has {expected} vertices")]
    Length { got: usize, expected: usize },
    #[error("detail value {value} at vertex {vertex} is not finite")]
    NotFinite { vertex: usize, value: f32 },
    #[error("detail value {value} mm at vertex {vertex} exceeds ±{MAX_DETAIL_MM} mm")]
    TooLarge { vertex: usize, value: f32 },
}

/// Displacements along the normals of a face, with where they came from.
#[derive(Debug, Clone, PartialEq)]
pub struct DetailLayer {
    /// What the detail is ("scan_0007.ply, frame 8").
    pub name: String,
    displacement_mm: Arc<[f32]>,
}

impl DetailLayer {
    /// A layer of `displacement_mm` (one value per vertex, mm, + outwards); refused when a
    /// value is not finite or beyond [`MAX_DETAIL_MM`].
    pub fn new(name: String, displacement_mm: Vec<f32>) -> Result<Self, DetailError> {
        for (vertex, &value) in displacement_mm.iter().enumerate() {
            if !value.is_finite() {
                return Err(DetailError::NotFinite { vertex, value });
            }
            if value.abs() > MAX_DETAIL_MM {
                return Err(DetailError::TooLarge { vertex, value });
            }
        }
        Ok(Self {
            name,
            displacement_mm: displacement_mm.into(),
        })
    }

    pub fn displacement_mm(&self) -> &[f32] {
        &self.displacement_mm
    }

    pub fn vertex_count(&self) -> usize {
        self.displacement_mm.len()
    }

    /// Checks that the layer fits a model of `vertex_count` vertices.
    pub fn check_fits(&self, vertex_count: usize) -> Result<(), DetailError> {
        if self.vertex_count() == vertex_count {
            Ok(())
        } else {
            Err(DetailError::Length {
                got: self.vertex_count(),
                expected: vertex_count,
            })
        }
    }

    /// Largest |displacement|, mm.
    pub fn max_abs_mm(&self) -> f32 {
        self.displacement_mm
            .iter()
            .fold(0.0_f32, |m, d| m.max(d.abs()))
    }

    /// Moves each vertex along its unit normal by its displacement, scaled by `strength`
    /// (1 = as registered). The caller recomputes the normals afterwards.
    pub fn apply(
        &self,
        positions: &mut [Vec3],
        normals: &[Vec3],
        strength: f32,
    ) -> Result<(), DetailError> {
        self.check_fits(positions.len())?;
        if normals.len() != positions.len() {
            return Err(DetailError::Length {
                got: normals.len(),
                expected: positions.len(),
            });
        }
        for ((p, n), d) in positions
            .iter_mut()
            .zip(normals)
            .zip(self.displacement_mm.iter())
        {
            *p += *n * (*d * strength);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apply_moves_along_the_normals() {
        let layer = DetailLayer::new("t".into(), vec![1.0, -0.5]).unwrap();
        let mut p = vec![Vec3::ZERO, Vec3::new(1.0, 0.0, 0.0)];
        let n = vec![Vec3::Z, Vec3::Y];
        layer.apply(&mut p, &n, 1.0).unwrap();
        assert_eq!(p, vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, -0.5, 0.0)]);
        layer.apply(&mut p, &n, 0.0).unwrap();
        assert_eq!(p[0], Vec3::new(0.0, 0.0, 1.0), "strength 0 changes nothing");
        assert_eq!(layer.max_abs_mm(), 1.0);
    }

    #[test]
    fn bad_layers_are_refused() {
        assert!(matches!(
            DetailLayer::new("t".into(), vec![0.0, f32::NAN]),
            Err(DetailError::NotFinite { vertex: 1, .. })
        ));
        assert!(matches!(
            DetailLayer::new("t".into(), vec![40.0]),
            Err(DetailError::TooLarge { vertex: 0, .. })
        ));
        let layer = DetailLayer::new("t".into(), vec![0.0; 3]).unwrap();
        let mut p = vec![Vec3::ZERO; 2];
        assert!(matches!(
            layer.apply(&mut p, &[Vec3::Z; 2], 1.0),
            Err(DetailError::Length {
                got: 3,
                expected: 2
            })
        ));
    }
}
