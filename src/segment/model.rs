//! The network: a point-feature backbone (EdgeConv as in DGCNN/FPCC, or PointNet-style
//! shared MLPs), a global max-pooled context, and three heads per point — centre score
//! (sigmoid), block-vs-ground logit, embedding and the offset to the block centre.
//!
//! Tensors are flattened over the batch: a batch of B tiles of N points is `[B·N, C]`,
//! and each kNN graph is a list of `B·N·k` row indices into it.

use super::{Backbone, SegmentConfig};
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::{Device, Int, Tensor};

/// EdgeConv: for each point i and neighbour j, h(x_i, x_j − x_i) = relu(W·[x_i, x_j − x_i] + b),
/// max over neighbours. Computed as relu(A·x_i + B·x_j + b) with A = W₁ − W₂, B = W₂ (the
/// same function), so the matrix products run once per point instead of once per edge.
#[derive(Module, Debug)]
pub struct EdgeConv {
    centre: Linear,
    neighbour: Linear,
}

impl EdgeConv {
    fn new(c_in: usize, c_out: usize, device: &Device) -> EdgeConv {
        EdgeConv {
            centre: LinearConfig::new(c_in, c_out).init(device),
            neighbour: LinearConfig::new(c_in, c_out).with_bias(false).init(device),
        }
    }

    fn forward(&self, x: Tensor<2>, neighbours: Tensor<1, Int>, k: usize) -> Tensor<2> {
        let m = x.dims()[0];
        let a = self.centre.forward(x.clone());
        let out = a.dims()[1];
        let b = self.neighbour.forward(x).select(0, neighbours).reshape([m, k, out]);
        let y = relu(b + a.unsqueeze_dim::<3>(1));
        max_over_dim1(y)
    }
}

/// The maximum of `[a, b, c]` over its middle dimension, `[a, c]`. Outside training
/// (no autodiff) it walks the rows in memory order instead of the backend's strided walk
/// per output element, with the backend's comparison in the same order (a NaN, once
/// met, stays): the same values, bit for bit, several times
/// faster for the global pooling over a tile's points.
fn max_over_dim1(y: Tensor<3>) -> Tensor<2> {
    use rayon::prelude::*;
    let [a, b, c] = y.dims();
    if y.is_autodiff() || b == 0 || c == 0 {
        return y.max_dim(1).reshape([a, c]);
    }
    let device = y.device();
    let data = y.into_data();
    let Ok(v) = data.as_slice::<f32>() else {
        return Tensor::<3>::from_data(data, &device).max_dim(1).reshape([a, c]);
    };
    if v.len() != a * b * c {
        return Tensor::<3>::from_data(data, &device).max_dim(1).reshape([a, c]);
    }
    let mut out = vec![0.0f32; a * c];
    out.par_chunks_mut(c).zip(v.par_chunks(b * c)).for_each(|(best, rows)| {
        best.copy_from_slice(&rows[..c]);
        for row in rows.chunks_exact(c).skip(1) {
            for (o, &x) in best.iter_mut().zip(row) {
                if !o.is_nan() && (x.is_nan() || x > *o) {
                    *o = x;
                }
            }
        }
    });
    Tensor::<2>::from_data(burn::tensor::TensorData::new(out, [a, c]), &device)
}

/// The two neighbourhood graphs of a flattened batch: the nearest `k` points (first
/// EdgeConv layer) and a dilated graph (later layers).
pub struct Graphs {
    /// `B·N·k` row indices of the nearest neighbours.
    pub near: Tensor<1, Int>,
    /// `B·N·k` row indices of the dilated neighbours.
    pub wide: Tensor<1, Int>,
}

impl Graphs {
    /// Graphs from flattened row indices.
    pub fn new(near: Vec<i64>, wide: Vec<i64>, device: &Device) -> Graphs {
        let (a, b) = (near.len(), wide.len());
        Graphs {
            near: Tensor::<1, Int>::from_data(burn::tensor::TensorData::new(near, [a]), device),
            wide: Tensor::<1, Int>::from_data(burn::tensor::TensorData::new(wide, [b]), device),
        }
    }
}

/// Outputs for a flattened batch.
pub struct Outputs {
    /// Centre score in (0, 1), `[B·N]`.
    pub score: Tensor<1>,
    /// Block-vs-ground logit, `[B·N]`.
    pub block_logit: Tensor<1>,
    /// Embedding, `[B·N, E]`.
    pub embedding: Tensor<2>,
    /// Offset from the point to its block's centre, tile-local units (/ height), `[B·N, 3]`.
    pub offset: Tensor<2>,
}

/// The segmentation network.
#[derive(Module, Debug)]
pub struct SegmentNet {
    edge: Vec<EdgeConv>,
    point: Vec<Linear>,
    global: Linear,
    fuse: Linear,
    head: Linear,
    score: Linear,
    block: Linear,
    embed: Linear,
    offset: Linear,
}

impl SegmentNet {
    /// A freshly initialised network for `config`.
    pub fn new(config: &SegmentConfig, device: &Device) -> SegmentNet {
        let w = config.width;
        let c = config.inputs();
        let (edge, point) = match config.backbone {
            Backbone::EdgeConv => (vec![EdgeConv::new(c, w, device), EdgeConv::new(w, w, device), EdgeConv::new(w, w, device)], vec![]),
            Backbone::PointNet => (
                vec![],
                vec![LinearConfig::new(c, w).init(device), LinearConfig::new(w, w).init(device), LinearConfig::new(w, w).init(device)],
            ),
        };
        SegmentNet {
            edge,
            point,
            global: LinearConfig::new(3 * w, 4 * w).init(device),
            fuse: LinearConfig::new(3 * w + 4 * w, 4 * w).init(device),
            head: LinearConfig::new(4 * w, 2 * w).init(device),
            score: LinearConfig::new(2 * w, 1).init(device),
            block: LinearConfig::new(2 * w, 1).init(device),
            embed: LinearConfig::new(2 * w, config.embed_dim).init(device),
            offset: LinearConfig::new(2 * w, 3).init(device),
        }
    }

    /// Runs a batch of `tiles` tiles: `x` is `[tiles·N, INPUTS]`, `graphs` the flattened
    /// kNN rows (`k` per point; unused by the PointNet backbone).
    pub fn forward(&self, x: Tensor<2>, graphs: &Graphs, tiles: usize, k: usize) -> Outputs {
        let m = x.dims()[0];
        let n = m / tiles.max(1);
        let mut features = Vec::new();
        let mut h = x;
        if self.edge.is_empty() {
            for layer in &self.point {
                h = relu(layer.forward(h));
                features.push(h.clone());
            }
        } else {
            for (i, layer) in self.edge.iter().enumerate() {
                let g = if i == 0 { &graphs.near } else { &graphs.wide };
                h = layer.forward(h, g.clone(), k);
                features.push(h.clone());
            }
        }
        let local = Tensor::cat(features, 1);
        let g = relu(self.global.forward(local.clone()));
        let gw = g.dims()[1];
        let pooled = max_over_dim1(g.reshape([tiles, n, gw])).unsqueeze_dim::<3>(1).expand([tiles, n, gw]).reshape([m, gw]);
        let f = relu(self.fuse.forward(Tensor::cat(vec![local, pooled], 1)));
        let f = relu(self.head.forward(f));
        Outputs {
            score: sigmoid(self.score.forward(f.clone())).reshape([m]),
            block_logit: self.block.forward(f.clone()).reshape([m]),
            embedding: self.embed.forward(f.clone()),
            offset: self.offset.forward(f),
        }
    }
}
