//! Failure detection and recovery for sequences (thesis §4.3.4): a frame whose
//! localisation is off or whose ICP diverged is detected, reported, and recovered by
//! interpolating its pose from the nearest good frames (its codes come from the temporal
//! model fitted to the good frames only).

use glam::DQuat;
use mien_mesh::RigidTransform;

/// Options of [`pose_outliers`] and [`coverage_outliers`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailureOptions {
    /// A pose farther than this from the median of its good neighbours is off (deg).
    pub max_rotation_jump_deg: f64,
    /// Same for the translation (mm).
    pub max_translation_jump_mm: f64,
    /// Neighbours on each side compared with.
    pub window: usize,
    /// A frame matching less than this fraction of the sequence's median coverage is
    /// treated as failed (e.g. half the face missing).
    pub min_relative_coverage: f32,
}

impl Default for FailureOptions {
    fn default() -> Self {
        FailureOptions {
            max_rotation_jump_deg: 20.0,
            max_translation_jump_mm: 30.0,
            window: 3,
            min_relative_coverage: 0.6,
        }
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// For each good frame, a reason if its pose is far from those of its good neighbours.
pub fn pose_outliers(
    poses: &[RigidTransform],
    good: &[bool],
    options: &FailureOptions,
) -> Vec<Option<String>> {
    let f = poses.len();
    (0..f)
        .map(|t| {
            if !good[t] {
                return None;
            }
            let lo = t.saturating_sub(options.window);
            let hi = (t + options.window + 1).min(f);
            let neighbours: Vec<usize> = (lo..hi).filter(|&s| s != t && good[s]).collect();
            if neighbours.len() < 2 {
                return None;
            }
            let mut angles: Vec<f64> = neighbours
                .iter()
                .map(|&s| {
                    poses[t]
                        .rotation
                        .angle_between(poses[s].rotation)
                        .to_degrees()
                })
                .collect();
            let mut shifts: Vec<f64> = neighbours
                .iter()
                .map(|&s| (poses[t].translation - poses[s].translation).length())
                .collect();
            let (a, d) = (median(&mut angles), median(&mut shifts));
            (a > options.max_rotation_jump_deg || d > options.max_translation_jump_mm)
                .then(|| format!("localisation off: pose {a:.0}° / {d:.0} mm from its neighbours"))
        })
        .collect()
}

/// For each good frame, a reason if it matches much less of the face than the sequence's
/// median frame.
pub fn coverage_outliers(
    coverage: &[f32],
    good: &[bool],
    options: &FailureOptions,
) -> Vec<Option<String>> {
    let mut c: Vec<f64> = coverage
        .iter()
        .zip(good)
        .filter(|(_, g)| **g)
        .map(|(c, _)| f64::from(*c))
        .collect();
    if c.len() < 3 {
        return vec![None; coverage.len()];
    }
    let m = median(&mut c) as f32;
    coverage
        .iter()
        .zip(good)
        .map(|(&v, &g)| {
            (g && v < options.min_relative_coverage * m).then(|| {
                format!(
                    "too little of the face in the scan: {:.0} % matched, the sequence's median is {:.0} %",
                    100.0 * v,
                    100.0 * m
                )
            })
        })
        .collect()
}

/// Replaces the poses of bad frames by interpolation between the nearest good frames
/// (slerp / lerp in time; the nearest good pose beyond the ends). Needs one good frame.
pub fn interpolate_poses(poses: &mut [RigidTransform], good: &[bool]) {
    let f = poses.len();
    let good_idx: Vec<usize> = (0..f).filter(|&t| good[t]).collect();
    if good_idx.is_empty() {
        return;
    }
    for t in 0..f {
        if good[t] {
            continue;
        }
        let before = good_idx.iter().rev().find(|&&s| s < t).copied();
        let after = good_idx.iter().find(|&&s| s > t).copied();
        poses[t] = match (before, after) {
            (Some(a), Some(b)) => {
                let u = (t - a) as f64 / (b - a) as f64;
                let rotation: DQuat = poses[a].rotation.slerp(poses[b].rotation, u);
                let translation = poses[a].translation.lerp(poses[b].translation, u);
                RigidTransform::from_rotation_translation(rotation, translation)
            }
            (Some(a), None) => poses[a],
            (None, Some(b)) => poses[b],
            (None, None) => poses[t],
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn pose(deg: f64, x: f64) -> RigidTransform {
        RigidTransform::from_rotation_translation(
            DQuat::from_rotation_y(deg.to_radians()),
            DVec3::new(x, 0.0, 0.0),
        )
    }

    #[test]
    fn a_jump_is_an_outlier_and_gets_interpolated() {
        let mut poses: Vec<_> = (0..7).map(|t| pose(t as f64, t as f64)).collect();
        poses[3] = pose(90.0, 3.0);
        let good = vec![true; 7];
        let out = pose_outliers(&poses, &good, &FailureOptions::default());
        assert!(out[3].is_some());
        assert!(out.iter().enumerate().all(|(t, o)| t == 3 || o.is_none()));
        let good: Vec<bool> = out.iter().map(Option::is_none).collect();
        interpolate_poses(&mut poses, &good);
        assert!((poses[3].rotation_angle_deg() - 3.0).abs() < 1e-6);
        assert!((poses[3].translation.x - 3.0).abs() < 1e-9);
    }

    #[test]
    fn low_coverage_is_flagged() {
        let c = [0.9, 0.92, 0.4, 0.91, 0.9];
        let out = coverage_outliers(&c, &[true; 5], &FailureOptions::default());
        assert!(out[2].is_some() && out.iter().filter(|o| o.is_some()).count() == 1);
    }
}
