//! Similarity / rigid transforms between coordinate frames.
//!
//! Objective: represent `x ↦ s · R · x + t` (rotation `R`, uniform scale `s > 0`,
//! translation `t` in mm) in f64, apply it to `n × 3` point sets and compose transforms.
//!
//! Naming convention: a value called `b_from_a` maps coordinates in frame `a` to frame
//! `b`; composition reads right to left: `c_from_a = c_from_b * b_from_a`.
//! With `scale == 1` the transform is rigid (what ICP and Kabsch return by default).

use std::ops::Mul;

use glam::{DMat3, DMat4, DQuat, DVec3, Mat4, Vec3};

/// `x ↦ scale · rotation · x + translation`, translation in millimetres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    /// Unit quaternion (a proper rotation, never a reflection).
    pub rotation: DQuat,
    /// Translation in millimetres, applied after rotation and scale.
    pub translation: DVec3,
    /// Uniform scale (1 for a rigid transform), applied before the translation.
    pub scale: f64,
}

impl Default for RigidTransform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl RigidTransform {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
        scale: 1.0,
    };

    /// A rigid transform (scale 1).
    pub fn from_rotation_translation(rotation: DQuat, translation: DVec3) -> Self {
        Self {
            rotation: rotation.normalize(),
            translation,
            scale: 1.0,
        }
    }

    /// The rotation as a 3 × 3 matrix.
    pub fn rotation_matrix(&self) -> DMat3 {
        DMat3::from_quat(self.rotation)
    }

    /// Applies the transform to an f64 point.
    pub fn apply_f64(&self, p: DVec3) -> DVec3 {
        self.scale * (self.rotation * p) + self.translation
    }

    /// Applies the transform to a point (computed in f64).
    pub fn apply(&self, p: Vec3) -> Vec3 {
        self.apply_f64(p.as_dvec3()).as_vec3()
    }

    /// Rotates a direction (normal, tangent): no scale, no translation.
    pub fn apply_to_direction(&self, d: Vec3) -> Vec3 {
        (self.rotation * d.as_dvec3()).as_vec3()
    }

    /// Applies the transform to every point of `points` in place.
    pub fn apply_in_place(&self, points: &mut [Vec3]) {
        let m = self.rotation_matrix() * self.scale;
        for p in points {
            *p = (m * p.as_dvec3() + self.translation).as_vec3();
        }
    }

    /// The inverse transform (`a_from_b` for a `b_from_a`). A zero scale yields a
    /// non-finite result; scales produced by this crate are always positive.
    pub fn inverse(&self) -> Self {
        let inv_rotation = self.rotation.conjugate();
        let inv_scale = 1.0 / self.scale;
        Self {
            rotation: inv_rotation,
            translation: -(inv_scale * (inv_rotation * self.translation)),
            scale: inv_scale,
        }
    }

    /// The 4 × 4 homogeneous matrix in f64 (column vectors: `M · [x, 1]`).
    pub fn to_dmat4(&self) -> DMat4 {
        DMat4::from_scale_rotation_translation(
            DVec3::splat(self.scale),
            self.rotation,
            self.translation,
        )
    }

    /// The 4 × 4 homogeneous matrix in f32, e.g. for the renderer.
    pub fn to_mat4(&self) -> Mat4 {
        self.to_dmat4().as_mat4()
    }

    /// Rotation angle in degrees (0..=180).
    pub fn rotation_angle_deg(&self) -> f64 {
        let q = self.rotation.normalize();
        (2.0 * q.w.abs().min(1.0).acos()).to_degrees()
    }
}

impl Mul for RigidTransform {
    type Output = RigidTransform;
    /// `c_from_b * b_from_a = c_from_a` (apply the right operand first).
    fn mul(self, rhs: RigidTransform) -> RigidTransform {
        RigidTransform {
            rotation: (self.rotation * rhs.rotation).normalize(),
            translation: self.apply_f64(rhs.translation),
            scale: self.scale * rhs.scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_and_composition() {
        let t = RigidTransform {
            rotation: DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
            translation: DVec3::new(1.0, -2.0, 3.0),
            scale: 1.5,
        };
        let p = Vec3::new(4.0, 5.0, -6.0);
        let back = t.inverse().apply(t.apply(p));
        assert!((back - p).length() < 1e-5);
        let id = t.inverse() * t;
        assert!((id.apply(p) - p).length() < 1e-5);
        let m = t.to_mat4().transform_point3(p);
        assert!((m - t.apply(p)).length() < 1e-4);
    }
}
