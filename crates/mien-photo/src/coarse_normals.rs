//! The fitted coarse face's own normal map: its vertex normals rendered through the fit's
//! camera into the photo, in the same frame and encoding as the network's map (camera
//! frame x right, y up, z toward the viewer; photo size) — what the face model alone says
//! about the surface, beside what the photo adds (thesis §6.3, Figure 6.5).
//!
//! Input: the mesh (model frame, mm), the triangles to draw (e.g. the narrow face), the
//! [`FitPose`], the photo size. Per pixel centre: the nearest front-facing triangle
//! covering it (orthographic z-buffer), its interpolated vertex normal rotated into the
//! camera frame. Pixels no triangle covers are (0, 0, 0) with mask false.

use glam::Vec3;

use crate::PhotoError;
use crate::landmark_fit::FitPose;

/// A camera-frame normal map of the photo's size.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraNormals {
    pub width: u32,
    pub height: u32,
    /// `width × height` unit normals, row-major from the top; (0, 0, 0) off the mesh.
    pub normals: Vec<[f32; 3]>,
    pub mask: Vec<bool>,
}

/// Renders the normals of `positions` (with `triangles`) seen through `pose` into a
/// `size` photo. Errors ([`PhotoError::Bake`]): an index out of range, a degenerate mesh.
pub fn render_camera_normals(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    pose: &FitPose,
    size: (u32, u32),
) -> Result<CameraNormals, PhotoError> {
    let normals = mien_mesh::vertex_normals(positions, triangles)
        .map_err(|e| PhotoError::Bake(format!("normals: {e}")))?;
    let (w, h) = (size.0 as usize, size.1 as usize);
    let mut depth = vec![f64::NEG_INFINITY; w * h];
    let mut out = vec![[0.0_f32; 3]; w * h];
    let p: Vec<(f64, f64, f64)> = positions.iter().map(|&v| pose.project(v)).collect();
    for t in triangles {
        let [ia, ib, ic] = t.map(|i| i as usize);
        let (Some(&a), Some(&b), Some(&c)) = (p.get(ia), p.get(ib), p.get(ic)) else {
            return Err(PhotoError::Bake("a triangle index is out of range".into()));
        };
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        if !area.is_finite() || area.abs() < 1e-9 || w == 0 || h == 0 {
            continue;
        }
        let x0 = (a.0.min(b.0).min(c.0) - 0.5).ceil().max(0.0) as usize;
        let y0 = (a.1.min(b.1).min(c.1) - 0.5).ceil().max(0.0) as usize;
        let x1 = (a.0.max(b.0).max(c.0) - 0.5).floor().min(w as f64 - 1.0);
        let y1 = (a.1.max(b.1).max(c.1) - 0.5).floor().min(h as f64 - 1.0);
        if x1 < 0.0 || y1 < 0.0 {
            continue;
        }
        for y in y0..=y1 as usize {
            for x in x0..=x1 as usize {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let wa = ((b.0 - px) * (c.1 - py) - (b.1 - py) * (c.0 - px)) / area;
                let wb = ((c.0 - px) * (a.1 - py) - (c.1 - py) * (a.0 - px)) / area;
                let wc = 1.0 - wa - wb;
                if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                    continue;
                }
                let z = wa * a.2 + wb * b.2 + wc * c.2;
                let k = y * w + x;
                if z <= depth[k] {
                    continue;
                }
                let n = normals[ia] * wa as f32 + normals[ib] * wb as f32 + normals[ic] * wc as f32;
                let n = pose.rotate(n.normalize_or_zero());
                // A back face in front: nothing of the face's front is seen here.
                depth[k] = z;
                out[k] = if n.z > 0.0 { n.to_array() } else { [0.0; 3] };
            }
        }
    }
    let mask: Vec<bool> = out.iter().map(|n| *n != [0.0; 3]).collect();
    Ok(CameraNormals {
        width: size.0,
        height: size.1,
        normals: out,
        mask,
    })
}
