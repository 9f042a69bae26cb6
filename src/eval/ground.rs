//! False detections on bare ground: evaluated blocks that are not correct and where
//! (almost) only ground was measured around them, per 100 m² of the bed the survey shows.
//! Needs the points with their truth labels (a label ≤ 0 is no block).

use crate::plan::Plan;
use glam::{DVec3, Vec3};
use serde::Serialize;
use std::collections::{HashMap, HashSet};

/// Side of the plan cells the exposed bed is counted in (m).
pub const BED_CELL_M: f64 = 0.5;
/// A cell (or a block's neighbourhood) is ground when at least this share of its points is.
pub const GROUND_SHARE: f64 = 0.9;
/// Radius of the neighbourhood of a block's position that decides whether it sits on bare ground (m).
pub const NEIGHBOURHOOD_M: f64 = 1.0;
/// Fewest points a cell or neighbourhood needs to count.
const MIN_POINTS: usize = 4;

/// What [`evaluate_bare_ground`] found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BareGroundReport {
    /// Plan area of the cells whose points are at least [`GROUND_SHARE`] ground (m²).
    pub exposed_bed_m2: f64,
    /// Evaluated blocks, not correct, whose neighbourhood is at least [`GROUND_SHARE`] ground.
    pub false_on_ground: usize,
    /// [`Self::false_on_ground`] per 100 m² of exposed bed; `None` without exposed bed.
    pub per_100_m2: Option<f64>,
    /// Their ids.
    pub ids: Vec<u32>,
}

fn cell(p: Vec3, side: f64) -> (i64, i64) {
    ((p.x as f64 / side).floor() as i64, (p.y as f64 / side).floor() as i64)
}

/// Counts the false detections on bare ground of `plan` (survey frame) over `points`
/// (relative to `origin`) labelled `truth`; `correct` holds the ids of the correct blocks.
pub fn evaluate_bare_ground(plan: &Plan, correct: &HashSet<u32>, origin: DVec3, points: &[Vec3], truth: &[i32]) -> BareGroundReport {
    let mut cells: HashMap<(i64, i64), (usize, usize)> = HashMap::new();
    for (p, &t) in points.iter().zip(truth) {
        let c = cells.entry(cell(*p, BED_CELL_M)).or_default();
        c.0 += 1;
        c.1 += usize::from(t <= 0);
    }
    let bed_cells = cells.values().filter(|&&(n, g)| n >= MIN_POINTS && g as f64 >= GROUND_SHARE * n as f64).count();
    let exposed_bed_m2 = bed_cells as f64 * BED_CELL_M * BED_CELL_M;

    let mut index: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        index.entry(cell(*p, NEIGHBOURHOOD_M)).or_default().push(i);
    }
    let r2 = (NEIGHBOURHOOD_M * NEIGHBOURHOOD_M) as f32;
    let mut ids = Vec::new();
    for b in plan.blocks.iter().filter(|b| !correct.contains(&b.id)) {
        let centre = (DVec3::from_array(b.position) - origin).as_vec3();
        let (cx, cy) = cell(centre, NEIGHBOURHOOD_M);
        let (mut n, mut g) = (0usize, 0usize);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &i in index.get(&(cx + dx, cy + dy)).map(Vec::as_slice).unwrap_or(&[]) {
                    if points[i].distance_squared(centre) <= r2 {
                        n += 1;
                        g += usize::from(truth[i] <= 0);
                    }
                }
            }
        }
        if n >= MIN_POINTS && g as f64 >= GROUND_SHARE * n as f64 {
            ids.push(b.id);
        }
    }
    let per_100_m2 = (exposed_bed_m2 > 0.0).then(|| 100.0 * ids.len() as f64 / exposed_bed_m2);
    BareGroundReport { exposed_bed_m2, false_on_ground: ids.len(), per_100_m2, ids }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Block;
    use glam::DMat3;

    #[test]
    fn a_block_alone_on_ground_counts_and_one_on_blocks_does_not() {
        // 10 × 10 m of ground at 0.1 m spacing; a block's points over x, y in [6, 8].
        let mut points = Vec::new();
        let mut truth = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                let p = Vec3::new(i as f32 * 0.1 + 0.05, j as f32 * 0.1 + 0.05, 0.0);
                let on_block = (6.0..8.0).contains(&p.x) && (6.0..8.0).contains(&p.y);
                points.push(p);
                truth.push(if on_block { 1 } else { -1 });
            }
        }
        let origin = DVec3::new(100.0, 200.0, 0.0);
        let mut plan = Plan::new(origin, "c");
        plan.blocks.push(Block::new(5, "TP2", origin + DVec3::new(2.0, 2.0, 0.5), DMat3::IDENTITY));
        plan.blocks.push(Block::new(6, "TP2", origin + DVec3::new(7.0, 7.0, 0.5), DMat3::IDENTITY));
        let r = evaluate_bare_ground(&plan, &HashSet::new(), origin, &points, &truth);
        assert_eq!(r.ids, vec![5]);
        assert!((r.exposed_bed_m2 - 96.0).abs() < 1.0, "{}", r.exposed_bed_m2);
        assert!(r.per_100_m2.is_some_and(|v| (v - 100.0 / 96.0).abs() < 0.02));
    }
}
