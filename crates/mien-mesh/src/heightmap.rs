//! Orthographic heightmap of a mesh, format v1 (docs/heightmap.md): the encoder input of
//! the multilinear autoencoder.
//!
//! Frame: millimetres, +y up, +z towards the viewer; the image looks down −z. The output
//! is `R × R` float32, row-major, row 0 at the top: pixel `(i, j)` has its centre at
//! `x = cx + ((j + 0.5) / R − 0.5) · E`, `y = cy + (0.5 − (i + 0.5) / R) · E`. A pixel
//! centre is covered by a projected triangle when its barycentric coordinates are all
//! ≥ −1e-6 (either orientation; triangles with |projected area| < 1e-12 mm² are skipped);
//! it keeps the largest interpolated `z` and stores
//! `clamp((z − z_far) / (z_near − z_far), 0, 1)`; uncovered pixels are exactly 0.
//!
//! Arithmetic is float64 per triangle over the pixel centres inside its projected bounding
//! box, with the same operations in the same order as the Python twin
//! (`training/mien_training/heightmap.py`), so both give identical images on float64
//! input ([`render_heightmap_f64`]). [`render_heightmap`] allocates
//! nothing: the output buffer doubles as the depth buffer (it holds the oriented,
//! unclamped value while rasterizing; the mapping is monotonic in `z` and float32
//! rounding is monotonic, so keeping the largest rounded value equals rounding the
//! largest value).

use glam::Vec3;

use crate::MeshError;

/// Barycentric tolerance of the coverage test.
pub const COVERAGE_EPSILON: f64 = 1e-6;
/// Triangles whose projected area (mm²) is below this are skipped.
pub const MIN_PROJECTED_AREA_MM2: f64 = 1e-12;

/// Parameters of a heightmap (the bundle manifest's `"heightmap"` object).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeightmapSpec {
    /// The image is `resolution × resolution` pixels.
    pub resolution: usize,
    /// `[cx, cy]`: window centre in the model frame, mm.
    pub center_mm: [f64; 2],
    /// Side length `E` of the square window, mm.
    pub extent_mm: f64,
    /// `z` (mm) mapped to 1 (in front of the face).
    pub z_near_mm: f64,
    /// `z` (mm) mapped to 0 (behind the face).
    pub z_far_mm: f64,
}

impl Default for HeightmapSpec {
    /// The window of the shipped ICT bundle (`assets/models/ict-mae`, the training side's
    /// `DEFAULT_HEIGHTMAP_SPEC`). A bundle's own spec is in its manifest and wins
    /// (`mien_model::Bundle::heightmap_spec`).
    fn default() -> Self {
        HeightmapSpec {
            resolution: 128,
            center_mm: [0.0, -21.0],
            extent_mm: 315.0,
            z_near_mm: 79.0,
            z_far_mm: -117.0,
        }
    }
}

impl HeightmapSpec {
    /// Number of pixels, `R²`.
    pub fn pixel_count(&self) -> usize {
        self.resolution * self.resolution
    }

    /// Centre `(x, y)` in mm of pixel `(row, col)`.
    pub fn pixel_center(&self, row: usize, col: usize) -> (f64, f64) {
        let r = self.resolution as f64;
        let x = self.center_mm[0] + ((col as f64 + 0.5) / r - 0.5) * self.extent_mm;
        let y = self.center_mm[1] + (0.5 - (row as f64 + 0.5) / r) * self.extent_mm;
        (x, y)
    }

    /// Checks `resolution > 0`, finite parameters, `extent > 0`, `z_near != z_far`.
    pub fn validate(&self) -> Result<(), MeshError> {
        let finite = self.center_mm.iter().all(|c| c.is_finite())
            && self.extent_mm.is_finite()
            && self.z_near_mm.is_finite()
            && self.z_far_mm.is_finite();
        if self.resolution == 0
            || !finite
            || self.extent_mm <= 0.0
            || self.z_near_mm == self.z_far_mm
        {
            return Err(MeshError::Invalid(format!(
                "invalid heightmap spec {self:?}: needs resolution > 0, finite values, extent_mm > 0, z_near_mm != z_far_mm"
            )));
        }
        Ok(())
    }
}

/// Renders the heightmap of a mesh (positions in mm, model frame) into `out`
/// (`resolution²` floats, row-major). Allocation-free.
///
/// Fails if the spec is invalid, `out` has the wrong length, or a triangle index is out
/// of range. Triangles with a non-finite projected area are skipped.
pub fn render_heightmap(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    spec: &HeightmapSpec,
    out: &mut [f32],
) -> Result<(), MeshError> {
    rasterize(
        positions.len(),
        |v| {
            let q = positions[v];
            [q.x as f64, q.y as f64, q.z as f64]
        },
        triangles,
        spec,
        out,
    )
}

/// [`render_heightmap`] for float64 positions (mm), e.g. to reproduce the Python twin's
/// results bit for bit on its own float64 input.
pub fn render_heightmap_f64(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    spec: &HeightmapSpec,
    out: &mut [f32],
) -> Result<(), MeshError> {
    rasterize(positions.len(), |v| positions[v], triangles, spec, out)
}

fn rasterize(
    n: usize,
    position: impl Fn(usize) -> [f64; 3],
    triangles: &[[u32; 3]],
    spec: &HeightmapSpec,
    out: &mut [f32],
) -> Result<(), MeshError> {
    spec.validate()?;
    let res = spec.resolution;
    if out.len() != spec.pixel_count() {
        return Err(MeshError::Invalid(format!(
            "heightmap buffer has {} floats, expected {res} × {res} = {}",
            out.len(),
            spec.pixel_count()
        )));
    }
    for (t, tri) in triangles.iter().enumerate() {
        if let Some(&v) = tri.iter().find(|&&v| v as usize >= n) {
            return Err(MeshError::IndexOutOfRange {
                triangle: t,
                index: v as u64,
                vertex_count: n,
            });
        }
    }

    // While rasterizing, out holds s · (z − z_far) / (z_near − z_far) with s = ±1 chosen so
    // that larger stored values mean larger z; −∞ marks an uncovered pixel.
    out.fill(f32::NEG_INFINITY);
    let denom = spec.z_near_mm - spec.z_far_mm;
    let sign = if denom > 0.0 { 1.0 } else { -1.0 };
    let r = res as f64;
    let (cx, cy, e) = (spec.center_mm[0], spec.center_mm[1], spec.extent_mm);
    let last = (res - 1) as f64;

    for tri in triangles {
        let [x0, y0, z0] = position(tri[0] as usize);
        let [x1, y1, z1] = position(tri[1] as usize);
        let [x2, y2, z2] = position(tri[2] as usize);
        // Twice the signed projected area.
        let d = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
        if !d.is_finite() || 0.5 * d.abs() < MIN_PROJECTED_AREA_MM2 {
            continue;
        }
        // Pixel centres inside the projected bounding box (continuous pixel coordinates:
        // col = ((x − cx) / E + 0.5) R − 0.5, row = (0.5 − (y − cy) / E) R − 0.5).
        let (xmin, xmax) = (x0.min(x1).min(x2), x0.max(x1).max(x2));
        let (ymin, ymax) = (y0.min(y1).min(y2), y0.max(y1).max(y2));
        let j_lo = (((xmin - cx) / e + 0.5) * r - 0.5).ceil().max(0.0);
        let j_hi = (((xmax - cx) / e + 0.5) * r - 0.5).floor().min(last);
        let i_lo = ((0.5 - (ymax - cy) / e) * r - 0.5).ceil().max(0.0);
        let i_hi = ((0.5 - (ymin - cy) / e) * r - 0.5).floor().min(last);
        if !(j_lo <= j_hi && i_lo <= i_hi) {
            continue;
        }
        for i in i_lo as usize..=i_hi as usize {
            let py = cy + (0.5 - (i as f64 + 0.5) / r) * e;
            let dy = py - y0;
            let row = &mut out[i * res..(i + 1) * res];
            for (j, px) in row
                .iter_mut()
                .enumerate()
                .take(j_hi as usize + 1)
                .skip(j_lo as usize)
            {
                let dx = (cx + ((j as f64 + 0.5) / r - 0.5) * e) - x0;
                let b1 = (dx * (y2 - y0) - (x2 - x0) * dy) / d;
                let b2 = ((x1 - x0) * dy - dx * (y1 - y0)) / d;
                let b0 = 1.0 - b1 - b2;
                if b0 >= -COVERAGE_EPSILON && b1 >= -COVERAGE_EPSILON && b2 >= -COVERAGE_EPSILON {
                    let z = b0 * z0 + b1 * z1 + b2 * z2;
                    let v = (sign * ((z - spec.z_far_mm) / denom)) as f32;
                    if v > *px {
                        *px = v;
                    }
                }
            }
        }
    }
    for px in out.iter_mut() {
        *px = if *px == f32::NEG_INFINITY {
            0.0
        } else {
            (sign as f32 * *px).clamp(0.0, 1.0)
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(res: usize) -> HeightmapSpec {
        HeightmapSpec {
            resolution: res,
            center_mm: [0.0, 0.0],
            extent_mm: 100.0,
            z_near_mm: 100.0,
            z_far_mm: 0.0,
        }
    }

    /// A square of side `half * 2` centred at the origin, as two triangles, with the given
    /// corner depths (bottom-left, bottom-right, top-right, top-left).
    fn square(half: f32, z: [f32; 4]) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let p = vec![
            Vec3::new(-half, -half, z[0]),
            Vec3::new(half, -half, z[1]),
            Vec3::new(half, half, z[2]),
            Vec3::new(-half, half, z[3]),
        ];
        (p, vec![[0, 1, 2], [0, 2, 3]])
    }

    #[test]
    fn plane_at_known_depth_fills_covered_pixels_only() {
        let s = spec(20);
        // Covers x, y in [-25, 25]: the window is [-50, 50], so the middle half.
        let (p, t) = square(25.0, [40.0; 4]);
        let mut out = vec![f32::NAN; s.pixel_count()];
        render_heightmap(&p, &t, &s, &mut out).unwrap();
        for i in 0..20 {
            for j in 0..20 {
                let (x, y) = s.pixel_center(i, j);
                let v = out[i * 20 + j];
                if x.abs() < 25.0 && y.abs() < 25.0 {
                    assert!((v - 0.4).abs() < 1e-6, "pixel ({i},{j}) = {v}");
                } else {
                    assert_eq!(v, 0.0, "uncovered pixel ({i},{j}) must be exactly 0");
                }
            }
        }
    }

    #[test]
    fn ramp_in_x_is_linear_and_row_zero_is_top() {
        let s = spec(10);
        // z = x + 50 over the whole window: value = (x + 50) / 100.
        let (p, t) = square(60.0, [-10.0, 110.0, 110.0, -10.0]);
        let mut out = vec![0.0; 100];
        render_heightmap(&p, &t, &s, &mut out).unwrap();
        for i in 0..10 {
            for j in 0..10 {
                let (x, _) = s.pixel_center(i, j);
                let expected = ((x + 50.0) / 100.0) as f32;
                assert!((out[i * 10 + j] - expected).abs() < 1e-6);
            }
        }
        // A ramp in y: top rows (large y) are nearer.
        let (p, t) = square(60.0, [-10.0, -10.0, 110.0, 110.0]);
        render_heightmap(&p, &t, &s, &mut out).unwrap();
        assert!(out[0] > out[90], "row 0 is the top of the image (+y)");
        let (_, y) = s.pixel_center(0, 0);
        assert!((out[0] - ((y + 50.0) / 100.0) as f32).abs() < 1e-6);
    }

    #[test]
    fn front_most_surface_wins_and_values_clamp() {
        let s = spec(8);
        let (mut p, mut t) = square(60.0, [30.0; 4]);
        let (p2, t2) = square(60.0, [70.0; 4]);
        let base = p.len() as u32;
        p.extend(p2);
        t.extend(t2.iter().map(|tri| tri.map(|v| v + base)));
        let mut out = vec![0.0; 64];
        render_heightmap(&p, &t, &s, &mut out).unwrap();
        assert!(out.iter().all(|&v| (v - 0.7).abs() < 1e-6));
        // Beyond z_near clamps to 1.
        let (p, t) = square(60.0, [500.0; 4]);
        render_heightmap(&p, &t, &s, &mut out).unwrap();
        assert!(out.iter().all(|&v| v == 1.0));
    }

    #[test]
    fn back_faces_count_and_degenerate_are_skipped() {
        let s = spec(8);
        let (p, t) = square(60.0, [50.0; 4]);
        let flipped: Vec<[u32; 3]> = t.iter().map(|&[a, b, c]| [a, c, b]).collect();
        let mut a = vec![0.0; 64];
        let mut b = vec![0.0; 64];
        render_heightmap(&p, &t, &s, &mut a).unwrap();
        render_heightmap(&p, &flipped, &s, &mut b).unwrap();
        assert_eq!(a, b);
        // A triangle seen edge-on (zero projected area) covers nothing.
        let edge_on = vec![
            Vec3::new(-60.0, 0.0, 0.0),
            Vec3::new(60.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 90.0),
        ];
        render_heightmap(&edge_on, &[[0, 1, 2]], &s, &mut a).unwrap();
        assert!(a.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn inverted_depth_range_and_errors() {
        // z_near < z_far is allowed: the largest z is still the one kept.
        let s = HeightmapSpec {
            z_near_mm: 0.0,
            z_far_mm: 100.0,
            ..spec(4)
        };
        let (mut p, mut t) = square(60.0, [30.0; 4]);
        let (p2, t2) = square(60.0, [70.0; 4]);
        p.extend(p2);
        t.extend(t2.iter().map(|tri| tri.map(|v| v + 4)));
        let mut out = vec![0.0; 16];
        render_heightmap(&p, &t, &s, &mut out).unwrap();
        assert!(out.iter().all(|&v| (v - 0.3).abs() < 1e-6));
        assert!(render_heightmap(&p, &t, &s, &mut [0.0; 3]).is_err());
        assert!(render_heightmap(&p, &[[0, 1, 99]], &s, &mut out).is_err());
        let bad = HeightmapSpec {
            extent_mm: 0.0,
            ..s
        };
        assert!(render_heightmap(&p, &t, &bad, &mut out).is_err());
    }
}
