//! The classical baseline: region growing on normals with a smoothness constraint (as
//! PCL's `RegionGrowing`): seeds in order of flatness, a neighbour joins a region when
//! its normal turns by less than `max_angle_deg` and it lies within `max_distance_m`.
//! Blocks in contact meet at creases, so regions stop there — but so do the legs of one
//! block, which is why this baseline over-segments interlocked armour.

use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::collections::VecDeque;
use std::num::NonZero;

/// Region-growing parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionGrowing {
    /// Neighbours considered per point.
    pub k: usize,
    /// Largest normal change between neighbours (degrees).
    pub max_angle_deg: f32,
    /// Largest distance between neighbours (m).
    pub max_distance_m: f32,
    /// Smaller regions become unassigned (−1).
    pub min_points: usize,
}

impl Default for RegionGrowing {
    fn default() -> Self {
        RegionGrowing { k: 16, max_angle_deg: 10.0, max_distance_m: 0.15, min_points: 50 }
    }
}

/// Region label per point (1, 2, …; −1 unassigned) from points and unit normals.
pub fn region_growing(points: &[Vec3], normals: &[Vec3], p: &RegionGrowing) -> Vec<i32> {
    let n = points.len();
    let mut labels = vec![-1i32; n];
    if n == 0 || normals.len() != n {
        return labels;
    }
    let entries: Vec<[f32; 3]> = points.iter().map(|q| q.to_array()).collect();
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(&entries) else { return labels };
    let Some(k) = NonZero::new(p.k.clamp(1, 64).min(n)) else { return labels };
    let max_d2 = p.max_distance_m * p.max_distance_m;
    let neighbours: Vec<Vec<u32>> = points
        .iter()
        .map(|q| {
            tree.query(&q.to_array())
                .nearest_n::<SquaredEuclidean<f32>>(k)
                .execute()
                .iter()
                .filter(|r| r.distance <= max_d2)
                .map(|r| r.item)
                .collect()
        })
        .collect();
    // Flatness: how much the neighbours' normals agree with the point's own.
    let flatness: Vec<f32> = (0..n)
        .map(|i| {
            let nb = &neighbours[i];
            if nb.is_empty() {
                return 0.0;
            }
            nb.iter().map(|&j| normals[i].dot(normals[j as usize]).abs()).sum::<f32>() / nb.len() as f32
        })
        .collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| flatness[b].total_cmp(&flatness[a]).then(a.cmp(&b)));
    let cos = p.max_angle_deg.to_radians().cos();
    let mut region = vec![0i32; n];
    let mut next = 1;
    let mut queue = VecDeque::new();
    let mut sizes = vec![0usize];
    for &seed in &order {
        if region[seed] != 0 {
            continue;
        }
        region[seed] = next;
        let mut size = 1;
        queue.push_back(seed);
        while let Some(i) = queue.pop_front() {
            for &j in &neighbours[i] {
                let j = j as usize;
                if region[j] == 0 && normals[i].dot(normals[j]) >= cos {
                    region[j] = next;
                    size += 1;
                    queue.push_back(j);
                }
            }
        }
        sizes.push(size);
        next += 1;
    }
    // Keep regions of at least min_points, renumbered in order of appearance.
    let mut renumber = vec![-1i32; sizes.len()];
    let mut id = 1;
    for i in 0..n {
        let r = region[i] as usize;
        if sizes[r] >= p.min_points {
            if renumber[r] < 0 {
                renumber[r] = id;
                id += 1;
            }
            labels[i] = renumber[r];
        }
    }
    labels
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_planes_at_a_crease_are_two_regions() {
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                pts.push(Vec3::new(i as f32 * 0.05, j as f32 * 0.05, 0.0));
                nrm.push(Vec3::Z);
                pts.push(Vec3::new(1.5 + i as f32 * 0.05, j as f32 * 0.05, i as f32 * 0.05));
                nrm.push(Vec3::new(-1.0, 0.0, 1.0).normalize());
            }
        }
        let labels = region_growing(&pts, &nrm, &RegionGrowing::default());
        let mut ids: Vec<i32> = labels.clone();
        ids.sort();
        ids.dedup();
        assert_eq!(ids, vec![1, 2]);
        assert_ne!(labels[0], labels[1]);
    }
}
