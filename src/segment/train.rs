//! Training on synthetic scenes: Adam with a cosine learning-rate decay, random rotations about the vertical, a checkpoint
//! after every epoch (resumable), the config saved beside the weights, and validation
//! precision / recall (IoU ≥ 0.5 per tile) per epoch.

use super::SegmentConfig;
use super::cluster::{TileOutputs, instances, match_instances};
use super::Clustering;
use super::dataset::{TrainTile, load_set};
use super::infer::load_model_dir;
use super::loss::{batch_targets, losses};
use super::model::{Graphs, SegmentNet};
use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// File names inside a model directory.
pub const CONFIG_FILE: &str = "config.json";
/// The weights.
pub const WEIGHTS_FILE: &str = "model.bpk";
/// Training state and history.
pub const STATE_FILE: &str = "training.json";

/// How to train.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Synth sets: manifests, or folders holding `manifest.json`.
    pub data: Vec<PathBuf>,
    /// Epochs in total (a resumed run continues up to this).
    pub epochs: usize,
    /// Tiles per batch.
    pub batch: usize,
    /// Learning rate.
    pub lr: f64,
    /// Seed of initialisation, shuffling, augmentation and pair sampling.
    pub seed: u64,
    /// Share of scenes held out for validation.
    pub val_fraction: f64,
    /// Use at most this many training tiles per epoch (0 = all).
    pub max_tiles: usize,
    /// Start from this model folder's weights and config (fine-tuning) instead of a fresh
    /// initialisation.
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// Turn on [`SegmentConfig::offset_balance`], also over an `init` model's config.
    #[serde(default)]
    pub offset_balance: bool,
}

/// One epoch's figures.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch number, from 1.
    pub epoch: usize,
    /// Mean training loss.
    pub loss: f64,
    /// Mean pair embedding loss.
    pub sim: f64,
    /// Mean centre loss.
    pub centre: f64,
    /// Mean ground loss.
    pub ground: f64,
    /// Mean offset loss.
    #[serde(default)]
    pub offset: f64,
    /// Validation precision at IoU 0.5 (per tile).
    pub val_precision: f64,
    /// Validation recall at IoU 0.5 (per tile).
    pub val_recall: f64,
    /// Seconds the epoch took.
    pub seconds: f64,
}

/// What is saved beside the weights.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainState {
    /// The command line that trained the model.
    pub command: String,
    /// Training options.
    pub options: TrainOptions,
    /// Training tiles and validation tiles.
    pub tiles: (usize, usize),
    /// Epoch records so far.
    pub history: Vec<EpochRecord>,
}

fn manifest_path(data: &Path) -> PathBuf {
    if data.is_dir() { data.join("manifest.json") } else { data.to_path_buf() }
}

/// Flattened inputs of a batch, rotated about the vertical by a random angle per tile
/// (returned as (sin, cos) per tile).
fn batch_inputs(tiles: &[&TrainTile], config: &SegmentConfig, rng: Option<&mut ChaCha8Rng>, device: &Device) -> (Tensor<2>, Graphs, Vec<(f32, f32)>) {
    let n = config.points_per_tile;
    let c = config.inputs();
    let mut x = Vec::with_capacity(tiles.len() * n * c);
    let (mut near, mut wide) = (Vec::with_capacity(tiles.len() * n * config.k), Vec::with_capacity(tiles.len() * n * config.k));
    let mut rng = rng;
    let mut rotations = Vec::with_capacity(tiles.len());
    for (t, tile) in tiles.iter().enumerate() {
        let (s, co) = match rng.as_deref_mut() {
            Some(r) => r.random_range(0.0..std::f32::consts::TAU).sin_cos(),
            None => (0.0, 1.0),
        };
        rotations.push((s, co));
        for row in tile.sample.inputs.chunks(c) {
            let (px, py) = (row[0], row[1]);
            x.extend_from_slice(&[co * px - s * py, s * px + co * py]);
            x.extend_from_slice(&row[2..SegmentConfig::INPUTS]);
            if let [nx, ny, nz] = row[SegmentConfig::INPUTS..] {
                x.extend_from_slice(&[co * nx - s * ny, s * nx + co * ny, nz]);
            }
        }
        let (a, b) = tile.sample.graphs(config.k, config.dilation, (t * n) as i64);
        near.extend(a);
        wide.extend(b);
    }
    let rows = tiles.len() * n;
    (Tensor::<2>::from_data(TensorData::new(x, [rows, c]), device), Graphs::new(near, wide, device), rotations)
}

/// Thresholds tried by [`validate`]: FPCC's centre score × NMS radius (× height), and
/// offset voting's minimum density × NMS radius × join radius (× height).
const CENTRE_THRESHOLDS: [f32; 6] = [0.15, 0.2, 0.3, 0.4, 0.5, 0.6];
const NMS_RADII: [f64; 3] = [0.4, 0.6, 0.8];
const VOTE_MIN_DENSITIES: [usize; 4] = [5, 10, 20, 40];
const VOTE_NMS: [f64; 3] = [0.2, 0.3, 0.45];
const VOTE_JOIN: [f64; 2] = [0.35, 0.5];
const REGION_AGREE: [f64; 3] = [0.06, 0.08, 0.1];
const REGION_MERGE: [f64; 3] = [0.4, 0.5, 0.6];

/// Validation figures with the clustering thresholds that gave them.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Validation {
    /// Precision at IoU 0.5 over tiles (instances of ≥ 20 sampled points).
    pub precision: f64,
    /// Recall likewise.
    pub recall: f64,
    /// The config with the thresholds chosen.
    pub config: SegmentConfig,
}

/// Network outputs of one tile: centre score, block probability, embedding, offsets.
type TileRun = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);

/// Runs the model on validation tiles and picks the clustering thresholds with the best
/// F1 (precision / recall at IoU ≥ 0.5 per tile, instances of ≥ 20 points).
pub fn validate(model: &SegmentNet, tiles: &[TrainTile], config: &SegmentConfig, device: &Device) -> Validation {
    let n = config.points_per_tile;
    let e = config.embed_dim;
    let mut outputs: Vec<TileRun> = Vec::new();
    for chunk in tiles.chunks(4) {
        let refs: Vec<&TrainTile> = chunk.iter().collect();
        let (x, graphs, _) = batch_inputs(&refs, config, None, device);
        let out = model.forward(x, &graphs, refs.len(), config.k);
        let score: Vec<f32> = out.score.into_data().try_to_vec::<f32>().unwrap_or_default();
        let block: Vec<f32> = burn::tensor::activation::sigmoid(out.block_logit).into_data().try_to_vec::<f32>().unwrap_or_default();
        let emb: Vec<f32> = out.embedding.into_data().try_to_vec::<f32>().unwrap_or_default();
        let off: Vec<f32> = out.offset.into_data().try_to_vec::<f32>().unwrap_or_default();
        for t in 0..chunk.len() {
            if score.len() < (t + 1) * n || emb.len() < (t + 1) * n * e || off.len() < (t + 1) * n * 3 {
                outputs.push((vec![0.0; n], vec![0.0; n], vec![0.0; n * e], vec![0.0; n * 3]));
                continue;
            }
            outputs.push((
                score[t * n..(t + 1) * n].to_vec(),
                block[t * n..(t + 1) * n].to_vec(),
                emb[t * n * e..(t + 1) * n * e].to_vec(),
                off[t * n * 3..(t + 1) * n * 3].to_vec(),
            ));
        }
    }
    let mut candidates = Vec::new();
    match config.clustering {
        Clustering::Embedding => {
            for &th in &CENTRE_THRESHOLDS {
                for &nms in &NMS_RADII {
                    candidates.push(SegmentConfig { centre_threshold: th, nms_radius_h: nms, ..config.clone() });
                }
            }
        }
        Clustering::Regions => {
            for &agree in &REGION_AGREE {
                for &merge in &REGION_MERGE {
                    candidates.push(SegmentConfig { region_agree_h: agree, region_merge_h: merge, ..config.clone() });
                }
            }
        }
        Clustering::Offset => {
            for &d in &VOTE_MIN_DENSITIES {
                for &nms in &VOTE_NMS {
                    for &join in &VOTE_JOIN {
                        candidates.push(SegmentConfig { vote_min_density: d, vote_nms_h: nms, vote_join_h: join, ..config.clone() });
                    }
                }
            }
        }
    }
    let mut best = Validation { config: config.clone(), ..Validation::default() };
    let mut best_f1 = -1.0;
    for candidate in candidates {
        let (mut tp, mut np, mut nt) = (0, 0, 0);
        for (tile, (score, block, emb, off)) in tiles.iter().zip(&outputs) {
            let o = TileOutputs { local: &tile.sample.local, score, block, embedding: emb, dim: e, offset: off };
            let (labels, _) = instances(&o, &candidate);
            let (a, b, c) = match_instances(&labels, &tile.instance, 20);
            tp += a;
            np += b;
            nt += c;
        }
        let (p, r) = (tp as f64 / np.max(1) as f64, tp as f64 / nt.max(1) as f64);
        let f1 = if p + r > 0.0 { 2.0 * p * r / (p + r) } else { 0.0 };
        if f1 > best_f1 {
            best_f1 = f1;
            best = Validation { precision: p, recall: r, config: candidate };
        }
    }
    best
}

/// The clustering thresholds of a config, for reports.
pub fn thresholds(c: &SegmentConfig) -> String {
    match c.clustering {
        Clustering::Offset => format!("offset voting: density ≥ {}, NMS {} H, join {} H", c.vote_min_density, c.vote_nms_h, c.vote_join_h),
        Clustering::Regions => format!("regions: link {} H, agree {} H, merge {} H", c.region_link_h, c.region_agree_h, c.region_merge_h),
        Clustering::Embedding => format!("centre score > {}, NMS {} H", c.centre_threshold, c.nms_radius_h),
    }
}

/// Trains (or resumes) a model in `out`; `report` gets a line per epoch.
pub fn train(config: &SegmentConfig, options: &TrainOptions, out: &Path, resume: bool, report: &mut dyn FnMut(&str)) -> Result<TrainState> {
    if options.batch == 0 || options.epochs == 0 {
        bail!("--batch and --epochs must be at least 1");
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let device = Device::flex().autodiff();
    let plain = Device::flex();
    let (mut config, mut state, mut model) = if resume && out.join(STATE_FILE).exists() {
        let state: TrainState = serde_json::from_str(&std::fs::read_to_string(out.join(STATE_FILE))?)
            .with_context(|| format!("{}: bad training state", out.join(STATE_FILE).display()))?;
        let (config, model) = load_model_dir(out, &device)?;
        report(&format!("resuming after epoch {}", state.history.len()));
        (config, state, model)
    } else {
        let (config, model) = match &options.init {
            Some(dir) => {
                let (config, model) = load_model_dir(dir, &device)?;
                report(&format!("starting from the weights of {}", dir.display()));
                (config, model)
            }
            None => (config.clone(), SegmentNet::new(config, &device)),
        };
        let config = SegmentConfig { offset_balance: config.offset_balance || options.offset_balance, ..config };
        let state = TrainState {
            command: std::env::args().collect::<Vec<_>>().join(" "),
            options: options.clone(),
            tiles: (0, 0),
            history: Vec::new(),
        };
        crate::fs::write_bytes_atomic(&out.join(CONFIG_FILE), serde_json::to_string_pretty(&config)?.as_bytes())?;
        (config, state, model)
    };
    let t = Instant::now();
    let (mut train_tiles, mut val_tiles, mut scenes) = (Vec::new(), Vec::new(), 0);
    for set in &options.data {
        let (t, v, s) = load_set(&manifest_path(set), &config, options.val_fraction, options.seed)?;
        train_tiles.extend(t);
        val_tiles.extend(v);
        scenes += s;
    }
    if train_tiles.is_empty() {
        bail!("no training tiles in {:?} (scenes too small for {} points per tile?)", options.data, config.points_per_tile);
    }
    state.tiles = (train_tiles.len(), val_tiles.len());
    report(&format!(
        "{scenes} scenes → {} training tiles, {} validation tiles ({:.1} s)",
        train_tiles.len(),
        val_tiles.len(),
        t.elapsed().as_secs_f64()
    ));
    // Deterministic initialisation: the seeded RNG of burn's device.
    let mut optim = AdamConfig::new().init();
    for epoch in state.history.len() + 1..=options.epochs {
        let t = Instant::now();
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ (epoch as u64).wrapping_mul(0xA24B_AED4_963E_E407));
        let mut order: Vec<usize> = (0..train_tiles.len()).collect();
        order.shuffle(&mut rng);
        if options.max_tiles > 0 {
            order.truncate(options.max_tiles);
        }
        // Cosine decay from lr to 5 % of it over the run.
        let progress = (epoch - 1) as f64 / options.epochs.max(2).saturating_sub(1) as f64;
        let lr = options.lr * (0.05 + 0.95 * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos()));
        let (mut sum, mut sim, mut centre, mut ground, mut offset, mut batches) = (0.0, 0.0, 0.0, 0.0, 0.0, 0usize);
        for chunk in order.chunks(options.batch) {
            let tiles: Vec<&TrainTile> = chunk.iter().map(|&i| &train_tiles[i]).collect();
            let (x, graphs, rotations) = batch_inputs(&tiles, &config, Some(&mut rng), &device);
            let targets = batch_targets(&tiles, &rotations, &config, &mut rng, &device);
            let outputs = model.forward(x, &graphs, tiles.len(), config.k);
            let l = losses(&outputs, &targets);
            let scalar = |t: &Tensor<1>| t.clone().into_data().try_to_vec::<f32>().ok().and_then(|v| v.first().copied()).unwrap_or(f32::NAN) as f64;
            sum += scalar(&l.total);
            sim += scalar(&l.sim);
            centre += scalar(&l.centre);
            ground += scalar(&l.ground);
            offset += scalar(&l.offset);
            batches += 1;
            let grads = GradientsParams::from_grads(l.total.backward(), &model);
            model = optim.step(lr, model, grads);
        }
        let b = batches.max(1) as f64;
        let (p, r) = if val_tiles.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            // The thresholds that serve the validation scenes best go into the saved config.
            let v = validate(&model.valid(), &val_tiles, &config, &plain);
            config = v.config;
            (v.precision, v.recall)
        };
        let rec = EpochRecord {
            epoch,
            loss: sum / b,
            sim: sim / b,
            centre: centre / b,
            ground: ground / b,
            offset: offset / b,
            val_precision: p,
            val_recall: r,
            seconds: t.elapsed().as_secs_f64(),
        };
        report(&format!(
            "epoch {epoch}/{}: loss {:.4} (sim {:.4}, centre {:.4}, ground {:.4}, offset {:.4}); validation P {:.1} % R {:.1} % ({}); {:.0} s",
            options.epochs,
            rec.loss,
            rec.sim,
            rec.centre,
            rec.ground,
            rec.offset,
            100.0 * p,
            100.0 * r,
            thresholds(&config),
            rec.seconds
        ));
        state.history.push(rec);
        // Checkpoint: weights first (to a temporary name, then renamed), then the state.
        let tmp = out.join(format!(".{WEIGHTS_FILE}.tmp"));
        model.clone().save_file(&tmp).map_err(|e| anyhow::anyhow!("saving {}: {e:?}", tmp.display()))?;
        std::fs::rename(&tmp, out.join(WEIGHTS_FILE)).with_context(|| format!("writing {}", out.join(WEIGHTS_FILE).display()))?;
        crate::fs::write_bytes_atomic(&out.join(CONFIG_FILE), serde_json::to_string_pretty(&config)?.as_bytes())?;
        crate::fs::write_bytes_atomic(&out.join(STATE_FILE), serde_json::to_string_pretty(&state)?.as_bytes())?;
    }
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn augmentation_turns_normals_with_positions() {
        let config = SegmentConfig { points_per_tile: 4, k: 2, dilation: 1, normals: true, ..SegmentConfig::default() };
        let pts: Vec<Vec3> = (0..4).map(|i| Vec3::new(i as f32, 1.0, 0.5 * i as f32)).collect();
        let normals: Vec<Vec3> = (0..4).map(|i| Vec3::new(1.0, 0.0, 0.1 * i as f32).normalize()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let sample = super::super::tiles::sample_tile(&pts, &normals, &|_| 1, &[0, 1, 2, 3], 4, 2, 1.0, &mut rng);
        let tile = TrainTile { sample, instance: vec![1; 4], score: vec![0.0; 4], offset: vec![0.0; 12] };
        let (x, _, rotations) = batch_inputs(&[&tile], &config, Some(&mut rng), &Device::flex());
        let x: Vec<f32> = x.into_data().try_to_vec::<f32>().expect("data");
        let (s, c) = rotations[0];
        let w = config.inputs();
        for (got, given) in x.chunks(w).zip(tile.sample.inputs.chunks(w)) {
            let turn = |a: f32, b: f32| [c * a - s * b, s * a + c * b];
            assert_eq!(&got[..2], &turn(given[0], given[1]));
            assert_eq!(&got[2..5], &given[2..5]);
            assert_eq!(&got[5..7], &turn(given[5], given[6]));
            assert_eq!(got[7], given[7]);
        }
    }
}
