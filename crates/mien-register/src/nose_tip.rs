//! Nose-tip candidates of a scan seen along a direction: the peaks of its depth image
//! that protrude most above their surroundings.
//!
//! The thesis detects the nose tip with a network on the heightmap (§4.2.2, note 2). We
//! rasterise the scan's vertices into a depth grid seen along `forward` (cell
//! `cell_mm`, the largest depth `p · forward` per cell) and score every occupied cell by
//! its *protrusion*: its depth minus the mean depth of the cells on a ring of radius
//! `ring_mm` around it (the cheeks, the upper lip and the nasal bridge around a nose tip
//! lie 15–30 mm behind it; a forehead, hair or a shoulder protrude far less above their
//! own surroundings). Ring cells more than `max_step_mm` behind the centre belong to
//! another surface (the chest behind a chin, the wall behind a silhouette) and do not
//! count; a cell with too few counted ring cells (a border, a silhouette) is skipped. The best peaks at least `separation_mm` apart are returned,
//! best first, as scan points (mm, scan frame).

use glam::{DVec3, Vec3};

use crate::scan::Scan;

/// Options of [`nose_tip_candidates`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoseTipOptions {
    pub cell_mm: f32,
    pub ring_mm: f32,
    /// Samples on the ring; at least `min_ring_fraction` of them must be occupied.
    pub ring_samples: usize,
    pub min_ring_fraction: f32,
    pub max_step_mm: f32,
    pub separation_mm: f32,
    pub candidates: usize,
}

impl Default for NoseTipOptions {
    fn default() -> Self {
        NoseTipOptions {
            cell_mm: 4.0,
            ring_mm: 35.0,
            ring_samples: 24,
            min_ring_fraction: 0.7,
            max_step_mm: 45.0,
            separation_mm: 30.0,
            candidates: 3,
        }
    }
}

/// The most protruding points of `scan` seen along `forward` (unit), best first.
pub fn nose_tip_candidates(scan: &Scan, forward: DVec3, options: &NoseTipOptions) -> Vec<Vec3> {
    let f = forward.normalize().as_vec3();
    let a = if f.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
    let e1 = (a - f * a.dot(f)).normalize();
    let e2 = f.cross(e1);
    let pts = &scan.mesh.positions;
    if pts.is_empty() {
        return Vec::new();
    }
    let (mut lo, mut hi) = (
        glam::Vec2::splat(f32::INFINITY),
        glam::Vec2::splat(f32::NEG_INFINITY),
    );
    for p in pts {
        let q = glam::Vec2::new(p.dot(e1), p.dot(e2));
        lo = lo.min(q);
        hi = hi.max(q);
    }
    let cell = options.cell_mm.max(0.5);
    let w = (((hi.x - lo.x) / cell) as usize + 1).min(2048);
    let h = (((hi.y - lo.y) / cell) as usize + 1).min(2048);
    let mut depth = vec![f32::NEG_INFINITY; w * h];
    let mut point = vec![u32::MAX; w * h];
    for (i, p) in pts.iter().enumerate() {
        let u = (((p.dot(e1) - lo.x) / cell) as usize).min(w - 1);
        let v = (((p.dot(e2) - lo.y) / cell) as usize).min(h - 1);
        let d = p.dot(f);
        if d > depth[v * w + u] {
            depth[v * w + u] = d;
            point[v * w + u] = i as u32;
        }
    }
    let ring: Vec<(i64, i64)> = (0..options.ring_samples.max(4))
        .map(|k| {
            let t = std::f32::consts::TAU * k as f32 / options.ring_samples.max(4) as f32;
            (
                (options.ring_mm * t.cos() / cell).round() as i64,
                (options.ring_mm * t.sin() / cell).round() as i64,
            )
        })
        .collect();
    let need = (options.min_ring_fraction * ring.len() as f32).ceil() as usize;
    let mut scored: Vec<(f32, u32)> = Vec::new();
    for v in 0..h {
        for u in 0..w {
            let d = depth[v * w + u];
            if d == f32::NEG_INFINITY {
                continue;
            }
            let (mut sum, mut n) = (0.0_f32, 0usize);
            for &(du, dv) in &ring {
                let (uu, vv) = (u as i64 + du, v as i64 + dv);
                if uu < 0 || vv < 0 || uu >= w as i64 || vv >= h as i64 {
                    continue;
                }
                let r = depth[vv as usize * w + uu as usize];
                if r > f32::NEG_INFINITY && d - r < options.max_step_mm {
                    sum += r;
                    n += 1;
                }
            }
            if n >= need {
                scored.push((d - sum / n as f32, point[v * w + u]));
            }
        }
    }
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut chosen: Vec<Vec3> = Vec::new();
    for (_, i) in scored {
        if chosen.len() >= options.candidates {
            break;
        }
        let p = pts[i as usize];
        if chosen
            .iter()
            .all(|c| c.distance(p) >= options.separation_mm)
        {
            chosen.push(p);
        }
    }
    chosen
}
