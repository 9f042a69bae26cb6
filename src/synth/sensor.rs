//! What both sensor simulations share: simulated points, the plan area, and thinning to
//! a target density.

use crate::cloud::Sensor;
use glam::Vec3;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

/// One simulated measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimPoint {
    /// Measured position (with noise), scene frame.
    pub point: Vec3,
    /// Block instance id, or -1 for ground.
    pub instance: i32,
    /// Which sensor measured it.
    pub sensor: Sensor,
    /// From the point back along the beam that measured it to the transducer (MBES); zero
    /// where no single ray measured it (UAV photogrammetry).
    pub to_sensor: Vec3,
}

/// The plan rectangle a survey covers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Area {
    /// Lower x, y corner.
    pub min: [f32; 2],
    /// Upper x, y corner.
    pub max: [f32; 2],
}

impl Area {
    /// True when (x, y) lies inside.
    pub fn contains(&self, p: Vec3) -> bool {
        p.x >= self.min[0] && p.x <= self.max[0] && p.y >= self.min[1] && p.y <= self.max[1]
    }

    /// Plan area (m²).
    pub fn area(&self) -> f32 {
        (self.max[0] - self.min[0]) * (self.max[1] - self.min[1])
    }

    /// Centre of the rectangle at height z.
    pub fn centre(&self, z: f32) -> Vec3 {
        Vec3::new(0.5 * (self.min[0] + self.max[0]), 0.5 * (self.min[1] + self.max[1]), z)
    }
}

/// A seeded random generator for one work item (batch, chunk) of one stream of a scene.
pub fn rng_for(seed: u64, stream: u64, item: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ item);
    r
}

/// Casts rays in parallel chunks until the occupied 1 m cells hold `wanted` points per m²
/// on average (at most 4 rounds): `cast_one` makes one measurement or none. The first
/// round casts `wanted × area` rays, later ones what the shortfall asks for. Chunk `c` of
/// round `r` draws from stream `stream + r`, item `c`, so the result does not depend on
/// the scheduling.
pub fn cast_until_dense(
    area: &Area,
    wanted: f64,
    seed: u64,
    stream: u64,
    cast_one: &(dyn Fn(&mut ChaCha8Rng) -> Option<SimPoint> + Sync),
) -> Vec<SimPoint> {
    use rayon::prelude::*;
    let chunk = 4096;
    let mut points = Vec::new();
    let mut rays = (wanted * area.area() as f64) as usize;
    for round in 0..4u64 {
        let found: Vec<Vec<SimPoint>> = (0..rays.div_ceil(chunk))
            .into_par_iter()
            .map(|c| {
                let mut rng = rng_for(seed, stream + round, c as u64);
                (0..chunk).filter_map(|_| cast_one(&mut rng)).collect()
            })
            .collect();
        points.extend(found.into_iter().flatten());
        let d = occupied_density(&points);
        if d >= wanted || d <= 0.0 {
            break;
        }
        rays = ((wanted / d - 1.0).max(0.1) * rays as f64 * 1.1) as usize;
    }
    points
}

/// Mean points per m² of the occupied 1 m cells (as [`crate::cloud::plan_density`] counts).
pub fn occupied_density(points: &[SimPoint]) -> f64 {
    let mut cells: HashMap<(i64, i64), usize> = HashMap::new();
    for p in points {
        *cells.entry(cell_of(p.point)).or_default() += 1;
    }
    if cells.is_empty() { 0.0 } else { points.len() as f64 / cells.len() as f64 }
}

fn cell_of(p: Vec3) -> (i64, i64) {
    (p.x.floor() as i64, p.y.floor() as i64)
}

/// Thins `points` so that their mean density over occupied 1 m cells is `target` per m²:
/// every cell keeps at most `cap` points (chosen at random), with `cap` the largest that
/// brings the mean down to the target. Cells sparser than the cap keep all points, so
/// occlusion shadows stay shadows. Order of the kept points is preserved.
pub fn thin_to_density(points: Vec<SimPoint>, target: f64, seed: u64) -> Vec<SimPoint> {
    let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        cells.entry(cell_of(p.point)).or_default().push(i);
    }
    if cells.is_empty() {
        return points;
    }
    let occupied = cells.len() as f64;
    let kept_with = |cap: f64| cells.values().map(|v| (v.len() as f64).min(cap)).sum::<f64>() / occupied;
    if kept_with(f64::INFINITY) <= target {
        return points;
    }
    let (mut lo, mut hi) = (0.0f64, cells.values().map(|v| v.len()).max().unwrap_or(0) as f64);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if kept_with(mid) < target { lo = mid } else { hi = mid }
    }
    let cap = hi;
    let mut keep = vec![false; points.len()];
    // Visit cells in a fixed order so that the random choices are deterministic.
    let mut keys: Vec<_> = cells.keys().copied().collect();
    keys.sort_unstable();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for key in keys {
        let Some(ids) = cells.get_mut(&key) else { continue };
        let whole = cap.floor() as usize;
        let n = whole + usize::from(rng.random::<f64>() < cap - whole as f64);
        if ids.len() > n {
            ids.shuffle(&mut rng);
            ids.truncate(n);
        }
        for &i in ids.iter() {
            keep[i] = true;
        }
    }
    points.into_iter().zip(keep).filter_map(|(p, k)| k.then_some(p)).collect()
}

/// A standard normal sample (Box–Muller; rand_distr would do the same).
pub fn gaussian(rng: &mut impl Rng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// A unit vector with angle at most `half_angle` (rad) from `axis`, uniform over the cap.
pub fn jitter_direction(rng: &mut impl Rng, axis: Vec3, half_angle: f32) -> Vec3 {
    let cos_max = half_angle.cos();
    let cos_t = rng.random_range(cos_max..=1.0);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = rng.random_range(0.0..std::f32::consts::TAU);
    let (u, v) = axis.any_orthonormal_pair();
    (axis * cos_t + (u * phi.cos() + v * phi.sin()) * sin_t).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_reaches_the_target_mean() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts: Vec<SimPoint> = (0..20000)
            .map(|_| {
                // Denser towards +x, as from an oblique camera.
                let x: f32 = rng.random::<f32>().sqrt() * 10.0;
                let y: f32 = rng.random::<f32>() * 10.0;
                SimPoint { point: Vec3::new(x, y, 0.0), instance: 1, sensor: Sensor::Uav, to_sensor: Vec3::ZERO }
            })
            .collect();
        let thinned = thin_to_density(pts.clone(), 100.0, 1);
        let d = occupied_density(&thinned);
        assert!((d - 100.0).abs() < 2.0, "density {d}");
        assert_eq!(thin_to_density(pts, 100.0, 1), thinned, "deterministic");
    }
}
