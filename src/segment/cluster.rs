//! From network outputs to instances, two ways.
//!
//! - [`cluster_offsets`] (default): every block point is moved by its predicted offset to
//!   its block's centre; moved points pile up at the centres, so peaks of their density,
//!   thinned by non-maximum suppression, are the blocks, and every moved point joins the
//!   nearest peak.
//! - [`cluster_regions`]: neighbouring block points whose moved positions agree closely are
//!   linked into small pure regions, and neighbouring regions merge while the means of
//!   their moved points agree (the mean of many noisy votes is steady where single votes
//!   scatter too widely for density peaks).
//! - [`cluster`] (FPCC's inference): centres are points with a high centre score, thinned
//!   by greedy 3D non-maximum suppression; every block point joins the centre nearest in
//!   embedding space among the centres within a 3D radius.

use super::{Clustering, SegmentConfig};
use glam::Vec3;

/// Instances of a tile by the method and thresholds of `config`.
pub fn instances(o: &TileOutputs, config: &SegmentConfig) -> (Vec<i32>, Vec<Vec3>) {
    match config.clustering {
        Clustering::Offset => cluster_offsets(o, &VoteParams::of(config)),
        Clustering::Regions => cluster_regions(o, &RegionParams::of(config)),
        Clustering::Embedding => cluster(o, &ClusterParams::of(config)),
    }
}

impl RegionParams {
    /// The region-merging thresholds of a model config.
    pub fn of(c: &SegmentConfig) -> RegionParams {
        RegionParams {
            neighbours: c.region_neighbours,
            link: c.region_link_h as f32,
            agree: c.region_agree_h as f32,
            merge: c.region_merge_h as f32,
        }
    }
}

impl VoteParams {
    /// The offset-voting thresholds of a model config.
    pub fn of(c: &SegmentConfig) -> VoteParams {
        VoteParams { radius: c.vote_radius_h as f32, min_density: c.vote_min_density, nms: c.vote_nms_h as f32, join: c.vote_join_h as f32 }
    }
}

impl ClusterParams {
    /// FPCC's thresholds of a model config.
    pub fn of(c: &SegmentConfig) -> ClusterParams {
        ClusterParams {
            centre_threshold: c.centre_threshold,
            nms_radius: c.nms_radius_h as f32,
            join_radius: c.join_radius_h as f32,
            join_embedding: c.join_embedding,
        }
    }
}

/// Per-point network outputs of one tile.
pub struct TileOutputs<'a> {
    /// Tile-local coordinates (/ reference height).
    pub local: &'a [Vec3],
    /// Centre score in (0, 1).
    pub score: &'a [f32],
    /// Probability of being a block point (not ground).
    pub block: &'a [f32],
    /// Embeddings, `dim` per point.
    pub embedding: &'a [f32],
    /// Embedding dimension.
    pub dim: usize,
    /// Predicted offset to the block centre, 3 per point (may be empty for [`cluster`]).
    pub offset: &'a [f32],
}

/// The block points (indices; those with an offset) and each one moved by its predicted
/// offset to its block's centre.
fn moved_block_points(o: &TileOutputs) -> (Vec<usize>, Vec<Vec3>) {
    let members: Vec<usize> = (0..o.local.len()).filter(|&i| o.block[i] > 0.5 && o.offset.len() >= 3 * (i + 1)).collect();
    let moved = members.iter().map(|&i| o.local[i] + Vec3::from_slice(&o.offset[3 * i..3 * i + 3])).collect();
    (members, moved)
}

/// Offset-voting thresholds (radii in reference heights).
#[derive(Clone, Copy, Debug)]
pub struct VoteParams {
    /// Moved points within this radius count to a point's density.
    pub radius: f32,
    /// A peak needs at least this density.
    pub min_density: usize,
    /// Peaks closer than this are one block.
    pub nms: f32,
    /// A moved point joins the nearest peak within this distance.
    pub join: f32,
}

/// Instance of every point (index into the returned centres, −1 none) and the centres
/// (tile-local), by offset voting.
pub fn cluster_offsets(o: &TileOutputs, p: &VoteParams) -> (Vec<i32>, Vec<Vec3>) {
    let n = o.local.len();
    let (members, moved) = moved_block_points(o);
    // Density of moved points by a uniform grid of cell = radius (neighbour cells only).
    let r2 = p.radius * p.radius;
    let cell = |v: Vec3| ((v / p.radius.max(1e-3)).floor()).as_ivec3();
    let mut grid: std::collections::HashMap<glam::IVec3, Vec<u32>> = std::collections::HashMap::new();
    for (k, v) in moved.iter().enumerate() {
        grid.entry(cell(*v)).or_default().push(k as u32);
    }
    let density: Vec<usize> = moved
        .iter()
        .map(|v| {
            let c = cell(*v);
            let mut count = 0;
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        if let Some(list) = grid.get(&(c + glam::IVec3::new(dx, dy, dz))) {
                            count += list.iter().filter(|&&j| moved[j as usize].distance_squared(*v) <= r2).count();
                        }
                    }
                }
            }
            count
        })
        .collect();
    let mut order: Vec<usize> = (0..moved.len()).filter(|&k| density[k] >= p.min_density).collect();
    order.sort_by(|&a, &b| density[b].cmp(&density[a]).then(a.cmp(&b)));
    let nms2 = p.nms * p.nms;
    let mut peaks: Vec<Vec3> = Vec::new();
    for k in order {
        if peaks.iter().all(|c| c.distance_squared(moved[k]) > nms2) {
            peaks.push(moved[k]);
        }
    }
    // Each peak moves to the mean of the moved points around it (one mean-shift step).
    let peaks: Vec<Vec3> = peaks
        .iter()
        .map(|c| {
            let (sum, count) = moved.iter().filter(|v| v.distance_squared(*c) <= 4.0 * r2).fold((Vec3::ZERO, 0), |(s, n), v| (s + *v, n + 1));
            if count > 0 { sum / count as f32 } else { *c }
        })
        .collect();
    let join2 = p.join * p.join;
    let mut labels = vec![-1i32; n];
    for (k, &i) in members.iter().enumerate() {
        let mut best = (join2, -1i32);
        for (c, peak) in peaks.iter().enumerate() {
            let d = peak.distance_squared(moved[k]);
            if d <= best.0 {
                best = (d, c as i32);
            }
        }
        labels[i] = best.1;
    }
    (labels, peaks)
}

/// Region-merging thresholds (distances in reference heights).
#[derive(Clone, Copy, Debug)]
pub struct RegionParams {
    /// Nearest block points each point may link to.
    pub neighbours: usize,
    /// … within this distance.
    pub link: f32,
    /// Linked points whose moved positions lie closer than this start in one region.
    pub agree: f32,
    /// Neighbouring regions whose mean moved positions lie closer than this merge.
    pub merge: f32,
}

/// Instance of every point (index into the returned centres, −1 none) and the centres
/// (tile-local mean moved positions), by region merging: block points are linked to
/// their nearest block points within [`RegionParams::link`]; links whose two moved
/// points agree within [`RegionParams::agree`] join regions (connected components), and
/// then linked regions merge, closest mean moved positions first, while those means lie
/// within [`RegionParams::merge`]. Deterministic.
pub fn cluster_regions(o: &TileOutputs, p: &RegionParams) -> (Vec<i32>, Vec<Vec3>) {
    use kiddo::{ImmutableKdTree, SquaredEuclidean};
    use std::cmp::Reverse;
    use std::collections::{BTreeSet, BinaryHeap};
    let n = o.local.len();
    let (members, moved) = moved_block_points(o);
    let mut labels = vec![-1i32; n];
    let Some(k) = std::num::NonZero::new((p.neighbours + 1).min(members.len())) else { return (labels, Vec::new()) };
    let entries: Vec<[f32; 3]> = members.iter().map(|&i| o.local[i].to_array()).collect();
    // A tile whose block points cannot be indexed (degenerate) gives no instances: its
    // points are left to refinement's leftover fitting.
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(&entries) else { return (labels, Vec::new()) };
    let link2 = p.link * p.link;
    let links: Vec<(usize, usize)> = (0..members.len())
        .flat_map(|a| {
            tree.query(&entries[a])
                .nearest_n::<SquaredEuclidean<f32>>(k)
                .execute()
                .iter()
                .filter(|r| r.distance <= link2 && r.item as usize != a)
                .map(|r| (a, r.item as usize))
                .collect::<Vec<_>>()
        })
        .collect();
    let mut parent: Vec<usize> = (0..members.len()).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    let agree2 = p.agree * p.agree;
    for &(a, b) in &links {
        if moved[a].distance_squared(moved[b]) < agree2 {
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            if ra != rb {
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
    }
    // Regions: their moved sums and counts, and which regions are linked.
    let region: Vec<usize> = (0..members.len()).map(|a| root(&mut parent, a)).collect();
    let (mut sum, mut count) = (vec![Vec3::ZERO; members.len()], vec![0usize; members.len()]);
    for (a, &r) in region.iter().enumerate() {
        sum[r] += moved[a];
        count[r] += 1;
    }
    let mut linked: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); members.len()];
    for &(a, b) in &links {
        let (ra, rb) = (region[a], region[b]);
        if ra != rb {
            linked[ra].insert(rb);
            linked[rb].insert(ra);
        }
    }
    let mean = |sum: &[Vec3], count: &[usize], r: usize| sum[r] / count[r].max(1) as f32;
    let merge2 = p.merge * p.merge;
    // Candidate merges, closest first (squared distance as ordered bits: non-negative floats).
    let mut heap: BinaryHeap<Reverse<(u32, usize, usize)>> = BinaryHeap::new();
    for (ra, others) in linked.iter().enumerate() {
        for &rb in others.range(ra + 1..) {
            let d2 = mean(&sum, &count, ra).distance_squared(mean(&sum, &count, rb));
            if d2 < merge2 {
                heap.push(Reverse((d2.to_bits(), ra, rb)));
            }
        }
    }
    let mut alive = vec![true; members.len()];
    while let Some(Reverse((bits, ra, rb))) = heap.pop() {
        if !alive[ra] || !alive[rb] {
            continue;
        }
        let d2 = mean(&sum, &count, ra).distance_squared(mean(&sum, &count, rb));
        if d2.to_bits() != bits {
            continue;
        }
        // rb joins ra.
        alive[rb] = false;
        parent[rb] = ra;
        let (moved_sum, moved_count) = (sum[rb], count[rb]);
        sum[ra] += moved_sum;
        count[ra] += moved_count;
        let moved_links = std::mem::take(&mut linked[rb]);
        for rc in moved_links {
            linked[rc].remove(&rb);
            if rc != ra {
                linked[rc].insert(ra);
                linked[ra].insert(rc);
            }
        }
        linked[ra].remove(&rb);
        for &rc in &linked[ra] {
            let d2 = mean(&sum, &count, ra).distance_squared(mean(&sum, &count, rc));
            if d2 < merge2 {
                heap.push(Reverse((d2.to_bits(), ra.min(rc), ra.max(rc))));
            }
        }
    }
    // Every member's final region, numbered in order of first appearance.
    let mut number = vec![-1i32; members.len()];
    let mut centres = Vec::new();
    for (a, &i) in members.iter().enumerate() {
        let r = root(&mut parent, a);
        if number[r] < 0 {
            number[r] = centres.len() as i32;
            centres.push(mean(&sum, &count, r));
        }
        labels[i] = number[r];
    }
    (labels, centres)
}

/// Clustering thresholds (3D radii in reference heights).
#[derive(Clone, Copy, Debug)]
pub struct ClusterParams {
    /// Minimum centre score of a centre.
    pub centre_threshold: f32,
    /// NMS radius.
    pub nms_radius: f32,
    /// A point may join centres within this radius.
    pub join_radius: f32,
    /// … whose squared embedding distance is below this.
    pub join_embedding: f32,
}

/// Instance of every point (index into the returned centres, −1 none) and the centres
/// (tile-local), by FPCC's centre score and embedding.
pub fn cluster(o: &TileOutputs, p: &ClusterParams) -> (Vec<i32>, Vec<Vec3>) {
    let n = o.local.len();
    let mut order: Vec<usize> = (0..n).filter(|&i| o.block[i] > 0.5 && o.score[i] > p.centre_threshold).collect();
    order.sort_by(|&a, &b| o.score[b].total_cmp(&o.score[a]).then(a.cmp(&b)));
    let mut centres: Vec<usize> = Vec::new();
    let nms2 = p.nms_radius * p.nms_radius;
    for i in order {
        if centres.iter().all(|&c| o.local[c].distance_squared(o.local[i]) > nms2) {
            centres.push(i);
        }
    }
    let join2 = p.join_radius * p.join_radius;
    let emb = |i: usize| &o.embedding[i * o.dim..(i + 1) * o.dim];
    let labels = (0..n)
        .map(|i| {
            if o.block[i] <= 0.5 {
                return -1;
            }
            let mut best = (f32::INFINITY, -1i32);
            for (k, &c) in centres.iter().enumerate() {
                if o.local[c].distance_squared(o.local[i]) > join2 {
                    continue;
                }
                let d: f32 = emb(i).iter().zip(emb(c)).map(|(a, b)| (a - b) * (a - b)).sum();
                if d < best.0 {
                    best = (d, k as i32);
                }
            }
            if best.0 < p.join_embedding { best.1 } else { -1 }
        })
        .collect();
    (labels, centres.iter().map(|&c| o.local[c]).collect())
}

/// Greedy one-to-one matching of predicted and truth instances at IoU ≥ 0.5 over the
/// same points: (true positives, predicted instances, truth instances). Truth instances
/// with fewer than `min_points` points, and predicted ones of fewer than `min_points`,
/// are left out.
pub fn match_instances(pred: &[i32], truth: &[i32], min_points: usize) -> (usize, usize, usize) {
    use std::collections::HashMap;
    let mut pc: HashMap<i32, usize> = HashMap::new();
    let mut tc: HashMap<i32, usize> = HashMap::new();
    let mut inter: HashMap<(i32, i32), usize> = HashMap::new();
    for (&a, &b) in pred.iter().zip(truth) {
        if a >= 0 {
            *pc.entry(a).or_default() += 1;
        }
        if b > 0 {
            *tc.entry(b).or_default() += 1;
        }
        if a >= 0 && b > 0 {
            *inter.entry((a, b)).or_default() += 1;
        }
    }
    let mut pairs: Vec<(f64, i32, i32)> = inter
        .iter()
        .filter(|((a, b), _)| pc[a] >= min_points && tc[b] >= min_points)
        .map(|(&(a, b), &i)| (i as f64 / (pc[&a] + tc[&b] - i) as f64, a, b))
        .filter(|x| x.0 >= 0.5)
        .collect();
    pairs.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    let (mut used_p, mut used_t) = (std::collections::HashSet::new(), std::collections::HashSet::new());
    let mut tp = 0;
    for (_, a, b) in pairs {
        if used_p.insert(a) && used_t.insert(b) {
            tp += 1;
        } 
    }
    let n_pred = pc.values().filter(|&&c| c >= min_points).count();
    let n_truth = tc.values().filter(|&&c| c >= min_points).count();
    (tp, n_pred, n_truth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_blobs_make_two_instances() {
        let mut local = Vec::new();
        let mut score = Vec::new();
        let mut emb = Vec::new();
        for b in 0..2 {
            for i in 0..50 {
                let x = b as f32 * 2.0 + (i as f32 / 50.0 - 0.5) * 0.6;
                local.push(Vec3::new(x, 0.0, 0.0));
                score.push(1.0 - ((i as f32 / 50.0 - 0.5) * 2.0).abs());
                emb.extend_from_slice(&[b as f32 * 3.0, 0.0]);
            }
        }
        let block = vec![1.0; local.len()];
        let o = TileOutputs { local: &local, score: &score, block: &block, embedding: &emb, dim: 2, offset: &[] };
        let p = ClusterParams { centre_threshold: 0.6, nms_radius: 0.5, join_radius: 1.0, join_embedding: 1.0 };
        let (labels, centres) = cluster(&o, &p);
        assert_eq!(centres.len(), 2);
        let truth: Vec<i32> = (0..100).map(|i| 1 + i / 50).collect();
        assert_eq!(match_instances(&labels, &truth, 10), (2, 2, 2));
    }

    #[test]
    fn offsets_pointing_at_two_centres_make_two_instances() {
        let mut local = Vec::new();
        let mut offset = Vec::new();
        for b in 0..2 {
            let centre = Vec3::new(b as f32 * 0.8, 0.0, 0.0);
            for i in 0..60 {
                let a = i as f32 * 0.7;
                let p = centre + Vec3::new(a.cos(), a.sin(), (i % 5) as f32 * 0.1 - 0.2) * 0.4;
                local.push(p);
                let d = centre - p + Vec3::splat(((i % 3) as f32 - 1.0) * 0.01);
                offset.extend_from_slice(&[d.x, d.y, d.z]);
            }
        }
        let n = local.len();
        let (score, block) = (vec![0.0; n], vec![1.0; n]);
        let o = TileOutputs { local: &local, score: &score, block: &block, embedding: &[], dim: 0, offset: &offset };
        let p = VoteParams { radius: 0.1, min_density: 10, nms: 0.3, join: 0.35 };
        let (labels, centres) = cluster_offsets(&o, &p);
        assert_eq!(centres.len(), 2);
        assert!(centres.iter().any(|c| c.distance(Vec3::ZERO) < 0.05) && centres.iter().any(|c| c.distance(Vec3::X * 0.8) < 0.05));
        let truth: Vec<i32> = (0..120).map(|i| 1 + i / 60).collect();
        assert_eq!(match_instances(&labels, &truth, 10), (2, 2, 2));
    }

    #[test]
    fn regions_keep_touching_blocks_apart_though_their_votes_scatter() {
        // Two blocks whose surfaces touch; each point's vote misses its centre by a smooth
        // error of up to 0.2 (wider than the vote peaks' radius), the same for neighbours.
        let mut local = Vec::new();
        let mut offset = Vec::new();
        for b in 0..2 {
            let centre = Vec3::new(b as f32 * 0.8, 0.0, 0.0);
            for i in 0..20 {
                for j in 0..10 {
                    let (u, v) = (i as f32 / 20.0 * std::f32::consts::TAU, (j as f32 + 0.5) / 10.0 * std::f32::consts::PI);
                    let p = centre + Vec3::new(u.cos() * v.sin(), u.sin() * v.sin(), v.cos()) * 0.4;
                    local.push(p);
                    let d = centre - p + Vec3::new(0.2 * (1.5 * u).sin(), 0.2 * v.cos(), 0.0);
                    offset.extend_from_slice(&[d.x, d.y, d.z]);
                }
            }
        }
        let n = local.len();
        let (score, block) = (vec![0.0; n], vec![1.0; n]);
        let o = TileOutputs { local: &local, score: &score, block: &block, embedding: &[], dim: 0, offset: &offset };
        let truth: Vec<i32> = (0..n as i32).map(|i| 1 + i / 200).collect();
        let p = RegionParams { neighbours: 8, link: 0.3, agree: 0.08, merge: 0.5 };
        let (labels, centres) = cluster_regions(&o, &p);
        assert_eq!(match_instances(&labels, &truth, 10), (2, 2, 2), "{} regions", centres.len());
        assert_eq!(cluster_regions(&o, &p).0, labels, "deterministic");
    }
}
