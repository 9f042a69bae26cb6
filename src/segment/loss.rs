//! FPCC's losses: the pair embedding loss L_sim (pull points of one block together,
//! push nearby blocks apart, weighted by the centre-score targets), smooth-L1 on the
//! centre score, plus a block-vs-ground cross-entropy (our addition: FPCC has no ground).
//! and a smooth-L1 offset loss on block points (PointGroup-style voting; not in FPCC).
//! L = L_sim + 3 · L_centre + L_ground + w · L_offset.

use super::SegmentConfig;
use super::dataset::TrainTile;
use super::model::Outputs;
use burn::tensor::activation::{log_sigmoid, relu};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::Rng;

/// Targets and sampled pairs of a flattened batch.
pub struct BatchTargets {
    /// Centre-score target per point.
    pub score: Tensor<1>,
    /// 1 for block points, 0 for ground.
    pub block: Tensor<1>,
    /// Partner of each pair (row index); pair p belongs to point p / pairs_per_point.
    pub partner: Tensor<1, Int>,
    /// 1 when both points are of the same block.
    pub same: Tensor<1>,
    /// 1 when they are different blocks closer than the push radius.
    pub push: Tensor<1>,
    /// A = clip(s*_i + s*_j, 0, 1).
    pub weight: Tensor<1>,
    /// Offset target per point, `[B·N, 3]` (rotated like the inputs).
    pub offset: Tensor<2>,
    /// Weight of the offset loss.
    pub offset_weight: f64,
    /// Per-point weight of the offset loss: 0 for ground, else 1 or the balance weight
    /// ([`SegmentConfig::offset_balance`]).
    pub offset_point_weight: Tensor<1>,
    /// Pairs per point.
    pub pairs_per_point: usize,
}

/// Samples pairs for a batch of tiles (half from the kNN graph, half random partners
/// within the push radius where possible) and builds the target tensors. `rotations`
/// holds the (sin, cos) each tile's inputs were turned by about the vertical.
pub fn batch_targets(tiles: &[&TrainTile], rotations: &[(f32, f32)], config: &SegmentConfig, rng: &mut impl Rng, device: &Device) -> BatchTargets {
    let n = config.points_per_tile;
    let p = config.pairs_per_point.max(2);
    let push_r2 = (config.push_radius_h * config.push_radius_h) as f32;
    let (mut score, mut block) = (Vec::new(), Vec::new());
    let (mut partner, mut same, mut push, mut weight) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut offset = Vec::with_capacity(3 * n * tiles.len());
    let mut offset_point_weight = Vec::with_capacity(n * tiles.len());
    for (t, tile) in tiles.iter().enumerate() {
        let base = (t * n) as i64;
        let (s, c) = rotations.get(t).copied().unwrap_or((0.0, 1.0));
        for d in tile.offset.chunks(3) {
            offset.extend_from_slice(&[c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]]);
        }
        for i in 0..n {
            score.push(tile.score[i]);
            block.push((tile.instance[i] > 0) as i32 as f32);
        }
        offset_point_weight.extend(offset_weights(&tile.instance[..n.min(tile.instance.len())], config.offset_balance));
        for i in 0..n {
            let k = config.k;
            for q in 0..p {
                let j = if q < p / 2 && k > 0 {
                    tile.sample.knn[i * tile.sample.knn_per_point + rng.random_range(0..k.min(tile.sample.knn_per_point))] as usize
                } else {
                    let mut j = rng.random_range(0..n);
                    for _ in 0..4 {
                        if tile.sample.local[i].distance_squared(tile.sample.local[j]) <= push_r2 {
                            break;
                        }
                        j = rng.random_range(0..n);
                    }
                    j
                };
                let (a, b) = (tile.instance[i], tile.instance[j]);
                let both_blocks = a > 0 && b > 0;
                partner.push(base + j as i64);
                same.push((both_blocks && a == b) as i32 as f32);
                let near = tile.sample.local[i].distance_squared(tile.sample.local[j]) <= push_r2;
                push.push((both_blocks && a != b && near) as i32 as f32);
                weight.push(if both_blocks { (tile.score[i] + tile.score[j]).clamp(0.0, 1.0) } else { 0.0 });
            }
        }
    }
    let f1 = |v: Vec<f32>| {
        let len = v.len();
        Tensor::<1>::from_data(TensorData::new(v, [len]), device)
    };
    let len = partner.len();
    let rows = offset.len() / 3;
    BatchTargets {
        offset: Tensor::<2>::from_data(TensorData::new(offset, [rows, 3]), device),
        offset_weight: config.offset_weight,
        offset_point_weight: f1(offset_point_weight),
        score: f1(score),
        block: f1(block),
        partner: Tensor::<1, Int>::from_data(TensorData::new(partner, [len]), device),
        same: f1(same),
        push: f1(push),
        weight: f1(weight),
        pairs_per_point: p,
    }
}

/// Per-point weights of the offset loss of one tile: 0 for ground; 1 for block points, or
/// with `balance` 1/√(points of the block in the tile), scaled to a mean of 1 over the
/// block points.
pub fn offset_weights(instance: &[i32], balance: bool) -> Vec<f32> {
    if !balance {
        return instance.iter().map(|&id| (id > 0) as i32 as f32).collect();
    }
    let mut count: std::collections::HashMap<i32, usize> = std::collections::HashMap::new();
    for &id in instance.iter().filter(|&&id| id > 0) {
        *count.entry(id).or_default() += 1;
    }
    let raw: Vec<f32> = instance.iter().map(|id| count.get(id).map_or(0.0, |&c| 1.0 / (c as f32).sqrt())).collect();
    let (sum, blocks) = raw.iter().filter(|&&w| w > 0.0).fold((0.0f32, 0usize), |(s, k), &w| (s + w, k + 1));
    if blocks == 0 {
        return raw;
    }
    let scale = blocks as f32 / sum;
    raw.into_iter().map(|w| w * scale).collect()
}

/// The three loss terms and their sum.
pub struct Losses {
    /// Total.
    pub total: Tensor<1>,
    /// Pair embedding loss.
    pub sim: Tensor<1>,
    /// Centre-score loss.
    pub centre: Tensor<1>,
    /// Block-vs-ground loss.
    pub ground: Tensor<1>,
    /// Offset loss (block points).
    pub offset: Tensor<1>,
}

/// Computes the losses of a batch.
pub fn losses(out: &Outputs, t: &BatchTargets) -> Losses {
    let [m, e] = out.embedding.dims();
    let p = t.pairs_per_point;
    let ei = out.embedding.clone().unsqueeze_dim::<3>(1).expand([m, p, e]).reshape([m * p, e]);
    let ej = out.embedding.clone().select(0, t.partner.clone());
    let d = (ei - ej).powi_scalar(2).sum_dim(1).reshape([m * p]);
    let pull = relu(d.clone().sub_scalar(0.5)).mul(t.same.clone()).mul_scalar(2.0);
    let push = relu(d.neg().add_scalar(1.0)).mul(t.push.clone());
    let sim = (pull + push).mul(t.weight.clone()).mean();
    // |Δ| ≤ 1 for scores in (0, 1), where smooth-L1 is 0.5·Δ².
    let centre = (out.score.clone() - t.score.clone()).powi_scalar(2).mul_scalar(0.5).mean();
    let y = t.block.clone();
    let l = out.block_logit.clone();
    let ground = (y.clone().mul(log_sigmoid(l.clone())) + y.neg().add_scalar(1.0).mul(log_sigmoid(l.neg()))).neg().mean();
    // Smooth-L1 (Huber, δ = 1) summed over x, y, z, averaged over block points.
    let a = (out.offset.clone() - t.offset.clone()).abs();
    let q = a.clone().clamp_max(1.0);
    let huber = (q.clone().powi_scalar(2).mul_scalar(0.5) + a - q).sum_dim(1).reshape([m]);
    let offset = huber.mul(t.offset_point_weight.clone()).sum().div(t.block.clone().sum().add_scalar(1.0));
    let total = sim.clone() + centre.clone().mul_scalar(3.0) + ground.clone() + offset.clone().mul_scalar(t.offset_weight);
    Losses { total, sim, centre, ground, offset }
}

#[cfg(test)]
mod tests {
    use super::offset_weights;

    #[test]
    fn balanced_offset_weights_favour_small_blocks_and_keep_the_mean() {
        // Block 1 seen by 16 points, block 2 by 4, two ground points.
        let mut instance = vec![1; 16];
        instance.extend([2; 4]);
        instance.extend([-1, -1]);
        let plain = offset_weights(&instance, false);
        assert_eq!(plain.iter().sum::<f32>(), 20.0);
        assert_eq!(&plain[20..], &[0.0, 0.0]);
        let w = offset_weights(&instance, true);
        let mean = w[..20].iter().sum::<f32>() / 20.0;
        assert!((mean - 1.0).abs() < 1e-5, "mean {mean}");
        assert!((w[16] / w[0] - 2.0).abs() < 1e-5, "a block of a quarter the points weighs twice per point");
        assert_eq!(&w[20..], &[0.0, 0.0]);
        assert!(offset_weights(&[-1, -1], true).iter().all(|&x| x == 0.0));
    }
}
