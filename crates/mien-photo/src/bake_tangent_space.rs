//! The photo's normals baked into the face template's UV as a tangent-space normal map
//! relative to the fitted coarse face, so the detail follows the face when its codes
//! change (issue 26, deliverable 5; thesis §6.3, Figure 6.5: coarse shape + estimated
//! normals).
//!
//! Input: the fitted mesh (template topology, model frame, mm) with its UVs (origin
//! bottom-left) and triangles, the fit's camera ([`FitPose`]), and the photo's normal map
//! ([`PhotoNormals`]: camera frame, x right, y up, z toward the viewer). Output: a
//! [`UvNormalMap`] (its module documents the encoding).
//!
//! Per texel inside a UV triangle: the surface point `p`, the interpolated vertex normal
//! `N` and MikkTSpace tangent `T` (with handedness `w`), exactly the frame the renderer's
//! shader builds (`t = normalize(T − N (N·T))`, `b = w · N × t`) and glTF viewers use.
//! The point is projected into the photo; where it is seen ([`DepthBuffer`]), faces the
//! camera and lands on face pixels, the photo normal `n` (bilinear over face pixels,
//! rotated into the model frame by `Rᵀ`) becomes `m = (t·n, b·n, N·n)`. Towards grazing
//! view (`N` turned from the camera by `grazing_start_deg` … `grazing_end_deg`) `m` fades
//! to the flat normal, where the photo says little; `m` stays within 84° of the face's
//! normal (`m_z ≥ 0.1`). Other texels hold (0, 0, 1); within `feather` of them the
//! detail fades to flat, so the map has no seam where the photo's coverage ends.

use glam::{Vec2, Vec3, Vec4};

use crate::PhotoError;
use crate::landmark_fit::FitPose;
use crate::normal_net::PhotoNormals;
use crate::photo_depth::DepthBuffer;
pub use crate::uv_normal_map::UvNormalMap;

/// Smallest tangent-space z kept: a photo normal more than 84° from the coarse face's is
/// brought back to 84° (the shader, like glTF viewers, needs the upper hemisphere).
const MIN_Z: f32 = 0.1;

/// Everything [`bake_tangent_space`] can be told.
#[derive(Debug, Clone, PartialEq)]
pub struct BakeOptions {
    /// Side of the square map, texels.
    pub size: u32,
    /// View angle (between the surface normal and the direction to the camera) from
    /// which the photo's normal starts to fade out.
    pub grazing_start_deg: f32,
    /// View angle beyond which the photo is not used.
    pub grazing_end_deg: f32,
    /// How far behind the nearest surface a point still counts as seen, mm.
    pub depth_tolerance_mm: f32,
    /// Most cells per side of the visibility buffer.
    pub depth_buffer_side: usize,
    /// Width of the fade to flat at the edge of the covered texels, as a share of the
    /// map's side (no seam where the photo's detail ends).
    pub feather: f32,
}

impl Default for BakeOptions {
    fn default() -> Self {
        Self {
            size: 1024,
            grazing_start_deg: 60.0,
            grazing_end_deg: 80.0,
            depth_tolerance_mm: 2.0,
            depth_buffer_side: 1024,
            feather: 0.012,
        }
    }
}

/// The mesh the normals are baked onto.
#[derive(Debug, Clone, Copy)]
pub struct BakeMesh<'a> {
    /// Model frame, mm.
    pub positions: &'a [Vec3],
    pub triangles: &'a [[u32; 3]],
    /// Origin bottom-left.
    pub uvs: &'a [Vec2],
}

/// Bakes `photo` onto `mesh` seen through `pose` (see the module documentation).
///
/// Errors ([`PhotoError::Bake`]): attribute lengths that differ, a map size of 0 or
/// above 8192, geometry MikkTSpace rejects.
pub fn bake_tangent_space(
    mesh: BakeMesh<'_>,
    pose: &FitPose,
    photo: &PhotoNormals,
    options: &BakeOptions,
) -> Result<UvNormalMap, PhotoError> {
    let n = mesh.positions.len();
    if mesh.uvs.len() != n {
        return Err(PhotoError::Bake(format!(
            "{} UVs for {n} vertices",
            mesh.uvs.len()
        )));
    }
    if options.size == 0 || options.size > crate::uv_normal_map::MAX_UV_MAP_SIDE {
        return Err(PhotoError::Bake(format!(
            "map size {} is out of range",
            options.size
        )));
    }
    let pixels = photo.width as usize * photo.height as usize;
    if photo.normals.len() != pixels || photo.mask.len() != pixels {
        return Err(PhotoError::Bake(
            "the photo's normal map has the wrong size".into(),
        ));
    }
    let normals = mien_mesh::vertex_normals(mesh.positions, mesh.triangles)
        .map_err(|e| PhotoError::Bake(format!("normals: {e}")))?;
    let tangents = mien_mesh::compute_tangents(mesh.positions, &normals, mesh.uvs, mesh.triangles)
        .map_err(|e| PhotoError::Bake(format!("tangents: {e}")))?;
    let projected: Vec<[f64; 3]> = mesh
        .positions
        .iter()
        .map(|&p| {
            let (x, y, z) = pose.project(p);
            [x, y, z]
        })
        .collect();
    let depth = DepthBuffer::new(
        &projected,
        mesh.triangles,
        (photo.width, photo.height),
        options.depth_buffer_side,
    );
    let tolerance = f64::from(options.depth_tolerance_mm) * pose.scale;
    let cos_start = options.grazing_start_deg.to_radians().cos();
    let cos_end = options.grazing_end_deg.to_radians().cos();
    let to_camera = pose.unrotate(Vec3::Z);

    let size = options.size;
    let mut map = UvNormalMap::flat(size, size);
    let texel = |uv: Vec2| -> Vec2 {
        Vec2::new(uv.x * size as f32 - 0.5, (1.0 - uv.y) * size as f32 - 0.5)
    };
    for tri in mesh.triangles {
        let [ia, ib, ic] = tri.map(|i| i as usize);
        if ia >= n || ib >= n || ic >= n {
            return Err(PhotoError::Bake("a triangle index is out of range".into()));
        }
        let (a, b, c) = (
            texel(mesh.uvs[ia]),
            texel(mesh.uvs[ib]),
            texel(mesh.uvs[ic]),
        );
        let area = (b - a).perp_dot(c - a);
        if !area.is_finite() || area.abs() < 1e-12 {
            continue;
        }
        let lo = a.min(b).min(c).ceil().max(Vec2::ZERO);
        let hi = a.max(b).max(c).floor().min(Vec2::splat(size as f32 - 1.0));
        if hi.x < lo.x || hi.y < lo.y {
            continue;
        }
        for y in lo.y as u32..=hi.y as u32 {
            for x in lo.x as u32..=hi.x as u32 {
                let q = Vec2::new(x as f32, y as f32);
                let wa = (b - q).perp_dot(c - q) / area;
                let wb = (c - q).perp_dot(a - q) / area;
                let wc = 1.0 - wa - wb;
                if wa < -1e-6 || wb < -1e-6 || wc < -1e-6 {
                    continue;
                }
                let w = Vec3::new(wa, wb, wc);
                let p = interpolate(
                    w,
                    mesh.positions[ia],
                    mesh.positions[ib],
                    mesh.positions[ic],
                );
                let nn = interpolate(w, normals[ia], normals[ib], normals[ic]).normalize_or_zero();
                let t4 = interpolate4(w, tangents[ia], tangents[ib], tangents[ic]);
                let Some(frame) = tangent_frame(nn, t4) else {
                    continue;
                };
                let facing = nn.dot(to_camera);
                let fade = smoothstep(cos_end, cos_start, facing);
                if fade <= 0.0 {
                    continue;
                }
                let (px, py, pz) = pose.project(p);
                if !depth.is_visible(px, py, pz, tolerance) {
                    continue;
                }
                let Some(n_cam) = sample_normal(photo, px, py) else {
                    continue;
                };
                let n_model = pose.unrotate(n_cam);
                let m = frame.to_tangent(n_model);
                let mut m = Vec3::Z.lerp(m, fade).normalize_or_zero();
                if m.z < MIN_Z {
                    let side = Vec3::new(m.x, m.y, 0.0).normalize_or_zero();
                    m = if side == Vec3::ZERO {
                        Vec3::Z
                    } else {
                        side * (1.0 - MIN_Z * MIN_Z).sqrt() + Vec3::Z * MIN_Z
                    };
                }
                if m != Vec3::ZERO {
                    map.set(x, y, m, true);
                }
            }
        }
    }
    feather_edges(&mut map, options.feather * size as f32);
    Ok(map)
}

/// Fades covered texels to flat within `width` texels of an uncovered one (chamfer
/// distance, 1 / √2 steps), with a smoothstep.
fn feather_edges(map: &mut UvNormalMap, width: f32) {
    if width <= 0.0 {
        return;
    }
    let (w, h) = (map.width as usize, map.height as usize);
    let mut d: Vec<f32> = map
        .covered
        .iter()
        .map(|&c| if c { f32::INFINITY } else { 0.0 })
        .collect();
    let diag = std::f32::consts::SQRT_2;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut v = d[i];
            if x > 0 {
                v = v.min(d[i - 1] + 1.0);
            }
            if y > 0 {
                v = v.min(d[i - w] + 1.0);
                if x > 0 {
                    v = v.min(d[i - w - 1] + diag);
                }
                if x + 1 < w {
                    v = v.min(d[i - w + 1] + diag);
                }
            }
            d[i] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let i = y * w + x;
            let mut v = d[i];
            if x + 1 < w {
                v = v.min(d[i + 1] + 1.0);
            }
            if y + 1 < h {
                v = v.min(d[i + w] + 1.0);
                if x + 1 < w {
                    v = v.min(d[i + w + 1] + diag);
                }
                if x > 0 {
                    v = v.min(d[i + w - 1] + diag);
                }
            }
            d[i] = v;
        }
    }
    for y in 0..map.height {
        for x in 0..map.width {
            let dist = d[y as usize * w + x as usize];
            if dist > 0.0
                && dist < width
                && let Some(n) = map.normal(x, y)
            {
                let blended = Vec3::Z
                    .lerp(n, smoothstep(0.0, width, dist))
                    .normalize_or_zero();
                map.set(x, y, blended, true);
            }
        }
    }
}

/// The renderer's per-pixel tangent frame.
#[derive(Debug, Clone, Copy)]
struct TangentFrame {
    t: Vec3,
    b: Vec3,
    n: Vec3,
}

impl TangentFrame {
    fn to_tangent(self, v: Vec3) -> Vec3 {
        Vec3::new(self.t.dot(v), self.b.dot(v), self.n.dot(v))
    }
}

/// `t = normalize(T − N (N·T))`, `b = w · N × t` (as `shaders/mesh.wgsl`'s `fs_main`).
fn tangent_frame(n: Vec3, t4: Vec4) -> Option<TangentFrame> {
    if n == Vec3::ZERO {
        return None;
    }
    let t_raw = t4.truncate() - n * n.dot(t4.truncate());
    if t_raw.length_squared() <= 1e-12 {
        return None;
    }
    let t = t_raw.normalize();
    let sign = if t4.w < 0.0 { -1.0 } else { 1.0 };
    Some(TangentFrame {
        t,
        b: sign * n.cross(t),
        n,
    })
}

fn interpolate(w: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    a * w.x + b * w.y + c * w.z
}

fn interpolate4(w: Vec3, a: Vec4, b: Vec4, c: Vec4) -> Vec4 {
    a * w.x + b * w.y + c * w.z
}

fn smoothstep(edge0: f32, edge1: f32, x: f32) -> f32 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Bilinear photo normal at photo pixel `(x, y)` (continuous, centres at +0.5) over the
/// face pixels among the four around it; `None` when they weigh less than half.
fn sample_normal(photo: &PhotoNormals, x: f64, y: f64) -> Option<Vec3> {
    let (w, h) = (photo.width as i64, photo.height as i64);
    let (cx, cy) = (x - 0.5, y - 0.5);
    let (x0, y0) = (cx.floor(), cy.floor());
    let (fx, fy) = ((cx - x0) as f32, (cy - y0) as f32);
    let mut sum = Vec3::ZERO;
    let mut weight = 0.0;
    for (dx, dy, wt) in [
        (0, 0, (1.0 - fx) * (1.0 - fy)),
        (1, 0, fx * (1.0 - fy)),
        (0, 1, (1.0 - fx) * fy),
        (1, 1, fx * fy),
    ] {
        let (ix, iy) = (x0 as i64 + dx, y0 as i64 + dy);
        if ix < 0 || iy < 0 || ix >= w || iy >= h {
            continue;
        }
        let i = (iy * w + ix) as usize;
        if photo.mask[i] {
            sum += Vec3::from(photo.normals[i]) * wt;
            weight += wt;
        }
    }
    (weight >= 0.5)
        .then(|| sum.normalize_or_zero())
        .filter(|v| *v != Vec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feathering_fades_the_edge_and_keeps_the_inside() {
        let mut map = UvNormalMap::flat(40, 1);
        let tilted = Vec3::new(0.5, 0.0, 0.8).normalize();
        for x in 10..40 {
            map.set(x, 0, tilted, true);
        }
        feather_edges(&mut map, 8.0);
        let angle = |x: u32| map.normal(x, 0).unwrap().angle_between(Vec3::Z);
        assert!(angle(9) < 1e-3);
        assert!(angle(10) < 0.1 * tilted.angle_between(Vec3::Z));
        assert!(angle(12) < angle(14) && angle(14) < angle(16));
        assert!((angle(30) - tilted.angle_between(Vec3::Z)).abs() < 1e-3);
        assert!(map.covered[12]);
    }

    #[test]
    fn the_tangent_frame_is_orthonormal_and_right_handed_for_positive_w() {
        let f = tangent_frame(Vec3::Z, Vec4::new(1.0, 0.2, 0.3, 1.0)).unwrap();
        assert!(f.t.dot(f.n).abs() < 1e-6 && f.b.dot(f.n).abs() < 1e-6);
        assert!((f.t.cross(f.b) - f.n).length() < 1e-5);
        let g = tangent_frame(Vec3::Z, Vec4::new(1.0, 0.0, 0.0, -1.0)).unwrap();
        assert!((g.b + Vec3::Y).length() < 1e-6);
        assert!(tangent_frame(Vec3::Z, Vec4::new(0.0, 0.0, 1.0, 1.0)).is_none());
    }
}
