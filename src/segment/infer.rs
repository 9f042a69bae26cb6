//! Segmentation of whole surveys: overlapping tiles, each sampled and run through the
//! network, instances found per tile (offset voting, or FPCC's centre NMS and embedding join), labels carried to the
//! tile's unsampled points by their nearest sampled neighbour, and instances merged across
//! overlaps. A tile keeps only the instances whose centre lies in its core (the tile less
//! half the overlap on each side), so every block is owned by one tile; points claimed by
//! two owners go to the larger. Unassigned points are −1. Memory grows with the points and
//! one tile at a time, so 10M+ point surveys fit.

use super::SegmentConfig;
use super::cluster::{TileOutputs, instances};
use super::model::{Graphs, SegmentNet};
use super::tiles::{sample_tile, tiles as make_tiles};
use super::train::{CONFIG_FILE, WEIGHTS_FILE};
use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// A trained model ready for inference.
pub struct Segmenter {
    /// Its configuration.
    pub config: SegmentConfig,
    model: SegmentNet,
    device: Device,
}

/// Points with instance labels.
#[derive(Clone, Debug, PartialEq)]
pub struct Segmentation {
    /// Instance per point (1, 2, …; −1 none).
    pub labels: Vec<i32>,
    /// Whether the network called the point a block point (not ground), by its nearest
    /// sampled point in any tile.
    pub foreground: Vec<bool>,
    /// Number of instances.
    pub instances: usize,
    /// Tiles run.
    pub tiles: usize,
    /// Highest centre score seen (diagnostic: centres need more than the threshold).
    pub max_score: f32,
    /// Share of sampled points the network called block points.
    pub block_share: f32,
    /// Centre candidates found over all tiles (before merging).
    pub centres: usize,
}

/// What one tile gave.
struct TileRun {
    /// Instances owned by the tile (global point indices).
    members: Vec<Vec<u32>>,
    /// Points the network called block points.
    foreground: Vec<u32>,
    /// Highest centre score.
    max_score: f32,
    /// Sampled points called block points.
    block_points: usize,
    /// Points sampled.
    sampled: usize,
    /// Centres found.
    centres: usize,
}

/// Minimum points of a kept instance.
pub const MIN_INSTANCE_POINTS: usize = 30;

/// The config and weights saved in a model folder (`train`'s output), on `device`.
pub fn load_model_dir(dir: &Path, device: &Device) -> Result<(SegmentConfig, SegmentNet)> {
    let cfg_path = dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&cfg_path).with_context(|| format!("reading {}", cfg_path.display()))?;
    let weights = dir.join(WEIGHTS_FILE);
    if !weights.exists() {
        bail!("{}: no weights (train a model with `blockscan train`)", weights.display());
    }
    let bytes = std::fs::read(&weights).with_context(|| format!("reading {}", weights.display()))?;
    load_model_bytes(&text, &cfg_path, bytes, &weights, device)
}

/// A model from its config text and weight bytes (`config_name`, `weights_name`: where they
/// came from, for messages), on `device`.
pub fn load_model_bytes(config: &str, config_name: &Path, weights: Vec<u8>, weights_name: &Path, device: &Device) -> Result<(SegmentConfig, SegmentNet)> {
    let config: SegmentConfig = serde_json::from_str(config).with_context(|| format!("{}: not a model config", config_name.display()))?;
    let record = burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(weights))
        .map_err(|e| anyhow::anyhow!("{}: {e:?}", weights_name.display()))?;
    let model = SegmentNet::new(&config, device)
        .try_load_record(record)
        .map_err(|e| anyhow::anyhow!("{}: weights do not fit the config: {e:?}", weights_name.display()))?;
    Ok((config, model))
}

impl Segmenter {
    /// Loads `config.json` and `model.bpk` from a model folder.
    pub fn load(dir: &Path) -> Result<Segmenter> {
        let device = Device::flex();
        let (config, model) = load_model_dir(dir, &device)?;
        Ok(Segmenter { config, model, device })
    }

    /// Loads a model from its config text and weight bytes (names for messages).
    pub fn from_bytes(config: &str, config_name: &Path, weights: Vec<u8>, weights_name: &Path) -> Result<Segmenter> {
        let device = Device::flex();
        let (config, model) = load_model_bytes(config, config_name, weights, weights_name, &device)?;
        Ok(Segmenter { config, model, device })
    }

    /// Segments points (scene-local metres) with their sensor codes (0 UAV, 1 MBES).
    /// `progress` gets the share of tiles done; `cancel` stops between tiles (an error).
    /// Tiles run in parallel (rayon); the result does not depend on the scheduling.
    pub fn segment(&self, points: &[Vec3], sensor: &[i32], seed: u64, progress: &(dyn Fn(f32) + Sync), cancel: &AtomicBool) -> Result<Segmentation> {
        self.segment_with_normals(points, None, sensor, seed, progress, cancel)
    }

    /// [`Self::segment`] with the points' normals where they are already estimated (from
    /// [`super::config::NORMAL_K`] neighbours, either sign); a model with normal inputs
    /// estimates them itself when `normals` is `None` or of the wrong length.
    pub fn segment_with_normals(
        &self,
        points: &[Vec3],
        normals: Option<&[Vec3]>,
        sensor: &[i32],
        seed: u64,
        progress: &(dyn Fn(f32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Segmentation> {
        use rayon::prelude::*;
        let c = &self.config;
        let h = c.ref_height_m as f32;
        let (size, overlap) = (c.tile_size_h as f32 * h, c.tile_overlap_h as f32 * h);
        let tiles = make_tiles(points, size, overlap);
        let normals = match normals {
            _ if !c.normals => Vec::new(),
            Some(given) if given.len() == points.len() => given.iter().map(|&v| super::config::upwards(v)).collect(),
            _ => super::config::input_normals(points),
        };
        let done = std::sync::atomic::AtomicUsize::new(0);
        let runs: Vec<Result<Option<TileRun>>> = tiles
            .par_iter()
            .enumerate()
            .map(|(t, square)| {
                if cancel.load(Ordering::Relaxed) {
                    bail!("cancelled");
                }
                let r = self.run_tile(points, &normals, sensor, seed, t, square, overlap);
                progress(done.fetch_add(1, Ordering::Relaxed) as f32 / tiles.len().max(1) as f32);
                r
            })
            .collect();
        // Candidate instances (global point indices), in tile order.
        let mut candidates: Vec<Vec<u32>> = Vec::new();
        let mut foreground = vec![false; points.len()];
        let (mut max_score, mut block_points, mut sampled, mut centre_count) = (0.0f32, 0usize, 0usize, 0usize);
        for run in runs {
            let Some(run) = run? else { continue };
            for i in run.foreground {
                foreground[i as usize] = true;
            }
            max_score = max_score.max(run.max_score);
            block_points += run.block_points;
            sampled += run.sampled;
            centre_count += run.centres;
            candidates.extend(run.members);
        }
        progress(1.0);
        // Larger instances first claim their points; a candidate mostly claimed is dropped.
        candidates.sort_by(|a, b| b.len().cmp(&a.len()).then(a.first().cmp(&b.first())));
        let mut labels = vec![-1i32; points.len()];
        let mut next = 1;
        for m in candidates {
            let free: Vec<u32> = m.iter().copied().filter(|&i| labels[i as usize] < 0).collect();
            if free.len() < MIN_INSTANCE_POINTS || free.len() * 2 < m.len() {
                continue;
            }
            for i in free {
                labels[i as usize] = next;
            }
            next += 1;
        }
        Ok(Segmentation {
            labels,
            foreground,
            instances: (next - 1) as usize,
            tiles: tiles.len(),
            max_score,
            block_share: block_points as f32 / sampled.max(1) as f32,
            centres: centre_count,
        })
    }

    /// One tile: sample, network, instances, labels carried to every point of the tile by
    /// its nearest sampled point (kd-tree); `None` for tiles too small to hold a block.
    #[allow(clippy::too_many_arguments)]
    fn run_tile(&self, points: &[Vec3], normals: &[Vec3], sensor: &[i32], seed: u64, t: usize, square: &super::tiles::Tile, overlap: f32) -> Result<Option<TileRun>> {
        use kiddo::{ImmutableKdTree, SquaredEuclidean};
        let c = &self.config;
        let h = c.ref_height_m as f32;
        let tile = &square.points;
        if tile.len() < MIN_INSTANCE_POINTS {
            return Ok(None);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (t as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let sample = sample_tile(points, normals, &|i| sensor.get(i).copied().unwrap_or(2), tile, c.points_per_tile, c.k * c.dilation.max(1), h, &mut rng);
        let n = c.points_per_tile;
        if sample.inputs.len() != n * c.inputs() {
            bail!("the model takes {} inputs per point, the tile gives {} (no normals could be estimated)", c.inputs(), sample.inputs.len() / n.max(1));
        }
        let x = Tensor::<2>::from_data(TensorData::new(sample.inputs.clone(), [n, c.inputs()]), &self.device);
        let (near, wide) = sample.graphs(c.k, c.dilation, 0);
        let out = self.model.forward(x, &Graphs::new(near, wide, &self.device), 1, c.k);
        let score: Vec<f32> = out.score.into_data().try_to_vec::<f32>().unwrap_or_default();
        let block: Vec<f32> = burn::tensor::activation::sigmoid(out.block_logit).into_data().try_to_vec::<f32>().unwrap_or_default();
        let emb: Vec<f32> = out.embedding.into_data().try_to_vec::<f32>().unwrap_or_default();
        let off: Vec<f32> = out.offset.into_data().try_to_vec::<f32>().unwrap_or_default();
        if score.len() != n || block.len() != n || emb.len() != n * c.embed_dim || off.len() != 3 * n {
            bail!("the network returned outputs of the wrong size");
        }
        let o = TileOutputs { local: &sample.local, score: &score, block: &block, embedding: &emb, dim: c.embed_dim, offset: &off };
        let (labels, centres) = instances(&o, c);
        let owned: Vec<bool> = centres.iter().map(|&lc| square.core_contains(sample.centre + lc * h, 0.5 * overlap)).collect();
        let entries: Vec<[f32; 3]> = sample.local.iter().map(|p| p.to_array()).collect();
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&entries).map_err(|e| anyhow::anyhow!("tile index: {e:?}"))?;
        let mut members: Vec<Vec<u32>> = vec![Vec::new(); centres.len()];
        let mut foreground = Vec::new();
        for &gi in tile.iter() {
            let p = (points[gi as usize] - sample.centre) / h;
            let nearest = tree.query(&p.to_array()).nearest_one::<SquaredEuclidean<f32>>().execute().item as usize;
            if block.get(nearest).is_some_and(|&b| b > 0.5) {
                foreground.push(gi);
            }
            let l = labels.get(nearest).copied().unwrap_or(-1);
            if l >= 0 && owned[l as usize] {
                members[l as usize].push(gi);
            }
        }
        Ok(Some(TileRun {
            members: members.into_iter().filter(|m| m.len() >= MIN_INSTANCE_POINTS).collect(),
            foreground,
            max_score: score.iter().copied().fold(0.0, f32::max),
            block_points: block.iter().filter(|&&b| b > 0.5).count(),
            sampled: n,
            centres: centres.len(),
        }))
    }

    /// The model's parameters, for reporting.
    pub fn parameters(&self) -> usize {
        self.model.num_params()
    }
}

