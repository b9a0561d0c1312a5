//! Which parts of the fitted face the photo sees: an orthographic depth buffer of the
//! posed mesh over the photo.
//!
//! Input: the mesh's vertices projected into the photo (photo pixels, x right, y down)
//! with their depth toward the viewer (px, larger = nearer), its triangles. The buffer
//! covers the projected mesh's bounding box clipped to the photo, at most `max_side`
//! cells per side (coarser than the photo for large photos), and keeps per cell the
//! nearest depth of any triangle whose interior covers the cell centre. [`DepthBuffer::
//! is_visible`] asks whether a surface point is within a tolerance of that depth.

/// The depth buffer (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthBuffer {
    /// Photo pixel of the buffer's top-left corner.
    origin: (f64, f64),
    /// Photo pixels per cell.
    cell: f64,
    width: usize,
    height: usize,
    /// Nearest depth per cell, `-inf` where no triangle covers it.
    depth: Vec<f32>,
}

impl DepthBuffer {
    /// Rasterises `triangles` over `points` (photo x, y, depth) within a photo of
    /// `photo_size` pixels.
    pub fn new(
        points: &[[f64; 3]],
        triangles: &[[u32; 3]],
        photo_size: (u32, u32),
        max_side: usize,
    ) -> DepthBuffer {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in points.iter().filter(|p| p.iter().all(|c| c.is_finite())) {
            x0 = x0.min(p[0]);
            y0 = y0.min(p[1]);
            x1 = x1.max(p[0]);
            y1 = y1.max(p[1]);
        }
        x0 = x0.max(0.0);
        y0 = y0.max(0.0);
        x1 = x1.min(f64::from(photo_size.0));
        y1 = y1.min(f64::from(photo_size.1));
        if !(x1 > x0 && y1 > y0) {
            return DepthBuffer {
                origin: (0.0, 0.0),
                cell: 1.0,
                width: 0,
                height: 0,
                depth: Vec::new(),
            };
        }
        let cell = ((x1 - x0).max(y1 - y0) / max_side.max(1) as f64).max(1.0);
        let width = ((x1 - x0) / cell).ceil() as usize;
        let height = ((y1 - y0) / cell).ceil() as usize;
        let mut buffer = DepthBuffer {
            origin: (x0, y0),
            cell,
            width,
            height,
            depth: vec![f32::NEG_INFINITY; width * height],
        };
        for t in triangles {
            let [a, b, c] = t.map(|i| points.get(i as usize).copied());
            if let (Some(a), Some(b), Some(c)) = (a, b, c) {
                buffer.draw(a, b, c);
            }
        }
        buffer
    }

    fn to_cell(&self, p: [f64; 3]) -> [f64; 3] {
        [
            (p[0] - self.origin.0) / self.cell - 0.5,
            (p[1] - self.origin.1) / self.cell - 0.5,
            p[2],
        ]
    }

    fn draw(&mut self, a: [f64; 3], b: [f64; 3], c: [f64; 3]) {
        let (a, b, c) = (self.to_cell(a), self.to_cell(b), self.to_cell(c));
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if !area.is_finite() || area.abs() < 1e-12 {
            return;
        }
        let lo_x = a[0].min(b[0]).min(c[0]).ceil().max(0.0) as usize;
        let lo_y = a[1].min(b[1]).min(c[1]).ceil().max(0.0) as usize;
        let hi_x = (a[0].max(b[0]).max(c[0]).floor() as i64).min(self.width as i64 - 1);
        let hi_y = (a[1].max(b[1]).max(c[1]).floor() as i64).min(self.height as i64 - 1);
        if hi_x < 0 || hi_y < 0 {
            return;
        }
        for y in lo_y..=hi_y as usize {
            for x in lo_x..=hi_x as usize {
                let (px, py) = (x as f64, y as f64);
                let wa = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area;
                let wb = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area;
                let wc = 1.0 - wa - wb;
                if wa < -1e-9 || wb < -1e-9 || wc < -1e-9 {
                    continue;
                }
                let z = (wa * a[2] + wb * b[2] + wc * c[2]) as f32;
                let d = &mut self.depth[y * self.width + x];
                if z > *d {
                    *d = z;
                }
            }
        }
    }

    /// Whether a point at photo pixel `(x, y)` with depth `z` is seen: no surface is
    /// more than `tolerance` (px) nearer at any of the four cells around it.
    pub fn is_visible(&self, x: f64, y: f64, z: f64, tolerance: f64) -> bool {
        if self.width == 0 {
            return false;
        }
        let cx = (x - self.origin.0) / self.cell - 0.5;
        let cy = (y - self.origin.1) / self.cell - 0.5;
        let (fx, fy) = (cx.floor(), cy.floor());
        let mut nearest = f32::NEG_INFINITY;
        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            let (ix, iy) = (fx + dx, fy + dy);
            if ix >= 0.0 && iy >= 0.0 && (ix as usize) < self.width && (iy as usize) < self.height {
                let d = self.depth[iy as usize * self.width + ix as usize];
                // The smallest covered depth: the point's own surface, not a neighbour's.
                if d.is_finite() && (nearest == f32::NEG_INFINITY || d < nearest) {
                    nearest = d;
                }
            }
        }
        nearest == f32::NEG_INFINITY || z >= f64::from(nearest) - tolerance
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nearer_triangle_hides_a_farther_one() {
        // Two overlapping triangles over a 100 × 100 photo; the second is nearer.
        let points = [
            [10.0, 10.0, 0.0],
            [90.0, 10.0, 0.0],
            [10.0, 90.0, 0.0],
            [10.0, 10.0, 50.0],
            [90.0, 10.0, 50.0],
            [10.0, 90.0, 50.0],
        ];
        let buffer = DepthBuffer::new(&points, &[[0, 1, 2], [3, 4, 5]], (100, 100), 64);
        assert!(!buffer.is_visible(30.0, 30.0, 0.0, 1.0));
        assert!(buffer.is_visible(30.0, 30.0, 50.0, 1.0));
        // Outside both: nothing hides it.
        assert!(buffer.is_visible(80.0, 80.0, -10.0, 1.0));
    }
}
