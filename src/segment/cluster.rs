//! From network outputs to instances (FPCC's inference): centres are points with a high
//! centre score, thinned by greedy 3D non-maximum suppression; every block point joins
//! the centre nearest in embedding space among the centres within a 3D radius.

use glam::Vec3;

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

/// Instance of every point: the index of its centre in the returned centre list, or −1.
pub fn cluster(o: &TileOutputs, p: &ClusterParams) -> (Vec<i32>, Vec<usize>) {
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
    (labels, centres)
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
        let o = TileOutputs { local: &local, score: &score, block: &block, embedding: &emb, dim: 2 };
        let p = ClusterParams { centre_threshold: 0.6, nms_radius: 0.5, join_radius: 1.0, join_embedding: 1.0 };
        let (labels, centres) = cluster(&o, &p);
        assert_eq!(centres.len(), 2);
        let truth: Vec<i32> = (0..100).map(|i| 1 + i / 50).collect();
        assert_eq!(match_instances(&labels, &truth, 10), (2, 2, 2));
    }
}
