//! Normal-aware voxel subsampling (Vidal et al. 2018): points are binned in cubes of the
//! distance step; within a cube a point is kept only if its normal differs by more than
//! a set angle from every point already kept there, so that thin parts and edges keep
//! both of their sides while flat patches thin out. Deterministic: input order decides.

use glam::Vec3;
use std::collections::HashMap;

/// Indices of the kept points, in input order.
pub fn subsample(points: &[Vec3], normals: &[Vec3], cell: f32, max_normal_angle_rad: f32) -> Vec<usize> {
    let cos_limit = max_normal_angle_rad.cos();
    let inv = 1.0 / cell.max(1e-6);
    let mut cells: HashMap<(i32, i32, i32), Vec<usize>> = HashMap::new();
    let mut kept = Vec::new();
    for (i, (p, n)) in points.iter().zip(normals).enumerate() {
        if !p.is_finite() {
            continue;
        }
        let key = ((p.x * inv).floor() as i32, (p.y * inv).floor() as i32, (p.z * inv).floor() as i32);
        let entry = cells.entry(key).or_default();
        if entry.iter().all(|&j| normals[j].dot(*n) < cos_limit) {
            entry.push(i);
            kept.push(i);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_patch_thins_and_opposite_sides_survive() {
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                pts.push(Vec3::new(i as f32 * 0.01, j as f32 * 0.01, 0.0));
                nrm.push(Vec3::Z);
                pts.push(Vec3::new(i as f32 * 0.01, j as f32 * 0.01, 0.001));
                nrm.push(-Vec3::Z);
            }
        }
        let kept = subsample(&pts, &nrm, 1.0, 0.5);
        assert_eq!(kept.len(), 2);
    }
}
