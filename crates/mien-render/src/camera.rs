//! Orbit camera around a target point.
//!
//! Conventions: world space in millimetres, right-handed, +y up. With `yaw = pitch = 0`
//! the eye sits on the +z side of the target looking toward -z (the front view of a
//! face). Positive yaw moves the eye toward +x, positive pitch moves it up. Angles are in
//! radians; pitch is clamped short of ±90° so the view never flips.
//!
//! Matrices act on column vectors. `view_from_world` is a right-handed look-at (camera
//! looks down view -z, +y up); `clip_from_view` is a right-handed perspective with wgpu's
//! NDC depth range `0..1` (near → 0, far → 1); `clip_from_world = clip_from_view *
//! view_from_world`. Near and far planes scale with the orbit distance (`0.01·d` and
//! `100·d`), so a 200 mm face and a 2 m scan both keep depth precision.

use glam::{Mat4, Vec3};
use mien_mesh::Aabb;

/// Largest |pitch|: 89°.
const MAX_PITCH: f32 = 89.0 * std::f32::consts::PI / 180.0;
/// Distance limits in millimetres.
const MIN_DISTANCE: f32 = 1e-3;
const MAX_DISTANCE: f32 = 1e7;
/// Near and far planes as fractions of the orbit distance.
const NEAR_FRACTION: f32 = 0.01;
const FAR_FRACTION: f32 = 100.0;
/// Extra room around the bounding sphere when framing.
const FRAME_MARGIN: f32 = 1.1;

/// A camera orbiting `target` at `distance` (mm), at angles `yaw` and `pitch` (radians),
/// with vertical field of view `fov_y` (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    pub target: Vec3,
    pub distance: f32,
    pub yaw: f32,
    pub pitch: f32,
    pub fov_y: f32,
}

impl Default for OrbitCamera {
    /// Front view of a face-sized object at the origin: 600 mm away, 30° field of view.
    fn default() -> Self {
        Self {
            target: Vec3::ZERO,
            distance: 600.0,
            yaw: 0.0,
            pitch: 0.0,
            fov_y: 30f32.to_radians(),
        }
    }
}

impl OrbitCamera {
    /// Unit vector from the target to the eye.
    fn eye_direction(&self) -> Vec3 {
        let pitch = self.pitch.clamp(-MAX_PITCH, MAX_PITCH);
        Vec3::new(
            self.yaw.sin() * pitch.cos(),
            pitch.sin(),
            self.yaw.cos() * pitch.cos(),
        )
    }

    fn safe_distance(&self) -> f32 {
        if self.distance.is_finite() {
            self.distance.clamp(MIN_DISTANCE, MAX_DISTANCE)
        } else {
            MIN_DISTANCE
        }
    }

    /// Eye position in world space (mm).
    pub fn eye(&self) -> Vec3 {
        self.target + self.safe_distance() * self.eye_direction()
    }

    /// Camera axes in world space: (right, up, back), back pointing from target to eye.
    fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let back = self.eye_direction();
        let right = Vec3::Y.cross(back).normalize_or(Vec3::X);
        let up = back.cross(right);
        (right, up, back)
    }

    /// World → view (rigid): right-handed, camera at the origin looking down -z.
    pub fn view_from_world(&self) -> Mat4 {
        let (right, up, back) = self.basis();
        let eye = self.eye();
        Mat4::from_cols(
            right.extend(0.0),
            up.extend(0.0),
            back.extend(0.0),
            eye.extend(1.0),
        )
        .inverse()
    }

    /// Near and far planes (mm) for the current distance.
    pub fn near_far(&self) -> (f32, f32) {
        let d = self.safe_distance();
        (NEAR_FRACTION * d, FAR_FRACTION * d)
    }

    /// View → clip: right-handed perspective, depth 0 at near and 1 at far.
    pub fn clip_from_view(&self, aspect: f32) -> Mat4 {
        let (near, far) = self.near_far();
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let fov = if self.fov_y.is_finite() {
            self.fov_y.clamp(1f32.to_radians(), 170f32.to_radians())
        } else {
            30f32.to_radians()
        };
        glam::camera::rh::proj::directx::perspective(fov, aspect, near, far)
    }

    /// `clip_from_view(aspect) * view_from_world()`.
    pub fn clip_from_world(&self, aspect: f32) -> Mat4 {
        self.clip_from_view(aspect) * self.view_from_world()
    }

    /// Rotates around the target: yaw += `dx_rad`, pitch += `dy_rad` (clamped).
    pub fn orbit(&mut self, dx_rad: f32, dy_rad: f32) {
        if dx_rad.is_finite() {
            self.yaw = (self.yaw + dx_rad).rem_euclid(std::f32::consts::TAU);
        }
        if dy_rad.is_finite() {
            self.pitch = (self.pitch + dy_rad).clamp(-MAX_PITCH, MAX_PITCH);
        }
    }

    /// Moves the target in the view plane so the content under the cursor follows a drag
    /// of (`dx_px`, `dy_px`) screen pixels (x right, y down) in a viewport
    /// `viewport_height_px` tall.
    pub fn pan(&mut self, dx_px: f32, dy_px: f32, viewport_height_px: f32) {
        let valid = dx_px.is_finite()
            && dy_px.is_finite()
            && viewport_height_px.is_finite()
            && viewport_height_px > 0.0;
        if !valid {
            return;
        }
        let mm_per_px = 2.0 * self.safe_distance() * (0.5 * self.fov_y).tan() / viewport_height_px;
        let (right, up, _) = self.basis();
        self.target += (-dx_px * right + dy_px * up) * mm_per_px;
    }

    /// Divides the distance by `factor`: `factor > 1` moves closer. Ignores non-positive
    /// or non-finite factors.
    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance = (self.safe_distance() / factor).clamp(MIN_DISTANCE, MAX_DISTANCE);
        }
    }

    /// Centres on `bounds` and sets the distance so its bounding sphere fits the vertical
    /// field of view with a 10 % margin. Keeps yaw and pitch.
    pub fn frame(&mut self, bounds: &Aabb) {
        let center = bounds.center();
        if !center.is_finite() {
            return;
        }
        self.target = center;
        let radius = (0.5 * bounds.diagonal()).max(MIN_DISTANCE);
        let half_fov = (0.5 * self.fov_y).clamp(0.01, 1.5);
        self.distance = (FRAME_MARGIN * radius / half_fov.sin()).clamp(MIN_DISTANCE, MAX_DISTANCE);
    }

    /// Looks at the face from the front (+z side).
    pub fn front_view(&mut self) {
        self.yaw = 0.0;
        self.pitch = 0.0;
    }

    /// Looks from the +x side (the subject's left profile).
    pub fn side_view(&mut self) {
        self.yaw = std::f32::consts::FRAC_PI_2;
        self.pitch = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec4Swizzles;

    fn project(cam: &OrbitCamera, p: Vec3) -> Vec3 {
        let c = cam.clip_from_world(1.0) * p.extend(1.0);
        c.xyz() / c.w
    }

    #[test]
    fn front_view_looks_down_minus_z() {
        let cam = OrbitCamera::default();
        assert!((cam.eye() - Vec3::new(0.0, 0.0, 600.0)).length() < 1e-3);
        let v = cam.view_from_world() * Vec4::new(0.0, 0.0, 0.0, 1.0);
        assert!((v.z + 600.0).abs() < 1e-3, "target is in front (-z): {v}");
        // +y up, +x right on screen.
        assert!(project(&cam, Vec3::new(0.0, 50.0, 0.0)).y > 0.0);
        assert!(project(&cam, Vec3::new(50.0, 0.0, 0.0)).x > 0.0);
    }

    use glam::Vec4;

    #[test]
    fn depth_range_is_zero_to_one() {
        let cam = OrbitCamera::default();
        let (near, far) = cam.near_far();
        let p_near = project(&cam, Vec3::new(0.0, 0.0, 600.0 - near));
        let p_far = project(&cam, Vec3::new(0.0, 0.0, 600.0 - far));
        assert!(p_near.z.abs() < 1e-4, "{p_near}");
        assert!((p_far.z - 1.0).abs() < 1e-4, "{p_far}");
        let mid = project(&cam, Vec3::ZERO);
        assert!(mid.z > 0.0 && mid.z < 1.0);
    }

    #[test]
    fn closer_is_smaller_depth() {
        let cam = OrbitCamera::default();
        assert!(project(&cam, Vec3::new(0.0, 0.0, 50.0)).z < project(&cam, Vec3::ZERO).z);
    }

    #[test]
    fn pitch_is_clamped_and_side_view_on_plus_x() {
        let mut cam = OrbitCamera::default();
        cam.orbit(0.0, 10.0);
        assert!(cam.pitch < std::f32::consts::FRAC_PI_2);
        assert!(cam.view_from_world().is_finite());
        cam.side_view();
        assert!(cam.eye().x > 599.0);
    }

    #[test]
    fn frame_fits_bounds_and_scales_planes() {
        let mut cam = OrbitCamera::default();
        let small = Aabb {
            min: Vec3::splat(-100.0),
            max: Vec3::splat(100.0),
        };
        cam.frame(&small);
        let d_small = cam.distance;
        let corner = project(&cam, Vec3::new(0.0, 100.0, 0.0));
        assert!(corner.y < 1.0);
        let big = Aabb {
            min: Vec3::splat(-1000.0),
            max: Vec3::splat(1000.0),
        };
        cam.frame(&big);
        assert!((cam.distance / d_small - 10.0).abs() < 1e-3);
        let (near, far) = cam.near_far();
        assert!(near < cam.distance - 1733.0 && far > cam.distance + 1733.0);
    }

    #[test]
    fn pan_moves_content_with_cursor() {
        let mut cam = OrbitCamera::default();
        let before = project(&cam, Vec3::ZERO);
        cam.pan(10.0, 0.0, 100.0);
        let after = project(&cam, Vec3::ZERO);
        assert!(after.x > before.x, "dragging right moves content right");
        // 10 px of a 100 px viewport = 0.2 NDC units.
        assert!((after.x - before.x - 0.2).abs() < 1e-3);
    }

    #[test]
    fn zoom_divides_distance() {
        let mut cam = OrbitCamera::default();
        cam.zoom(2.0);
        assert!((cam.distance - 300.0).abs() < 1e-3);
        cam.zoom(0.0);
        cam.zoom(f32::NAN);
        assert!((cam.distance - 300.0).abs() < 1e-3);
    }
}
