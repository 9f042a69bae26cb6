//! `blockscan train --data DIR --out MODEL_DIR`: trains the segmentation network on
//! `blockscan synth` scenes (CPU; resumable; config and history saved beside the weights).

use crate::segment::train::{TrainOptions, train};
use crate::segment::{Backbone, Clustering, SegmentConfig};
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `blockscan train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// `blockscan synth` output folders (or their manifest.json); repeat for several sets.
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Model folder: config.json, model.bpk, training.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Epochs in total.
    #[arg(long, default_value_t = 20)]
    pub epochs: usize,
    /// Tiles per batch.
    #[arg(long, default_value_t = 4)]
    pub batch: usize,
    /// Adam learning rate at the start (it decays along a cosine to 5 % by the last epoch).
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Seed of shuffling, augmentation and pair sampling.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Backbone.
    #[arg(long, value_enum, default_value_t = Backbone::EdgeConv)]
    pub backbone: Backbone,
    /// How instances are formed from the outputs (both heads are trained either way).
    #[arg(long, value_enum, default_value_t = Clustering::Offset)]
    pub clustering: Clustering,
    /// Width of the backbone layers.
    #[arg(long, default_value_t = 64)]
    pub width: usize,
    /// Points per tile.
    #[arg(long, default_value_t = 2048)]
    pub points: usize,
    /// Reference block height (m); default: the mean height of the types in the set.
    #[arg(long)]
    pub ref_height: Option<f64>,
    /// Share of scenes held out for validation.
    #[arg(long, default_value_t = 0.1)]
    pub val_fraction: f64,
    /// Train on at most this many tiles per epoch (0 = all).
    #[arg(long, default_value_t = 0)]
    pub max_tiles: usize,
    /// Continue the run saved in --out (its config wins over these options).
    #[arg(long)]
    pub resume: bool,
    /// Start from the weights of this model folder (fine-tuning; its config wins over the
    /// architecture options).
    #[arg(long, conflicts_with = "resume")]
    pub init: Option<PathBuf>,
    /// Weight each block point's offset loss by 1/√(points of its block in the tile), so
    /// that blocks seen by few points count about as much as well-seen ones (also on top of
    /// an `--init` model's config; saved in config.json).
    #[arg(long)]
    pub offset_balance: bool,
    /// Feed each point's surface normal to the network besides its position and sensor
    /// (an architecture option: saved in config.json).
    #[arg(long)]
    pub normals: bool,
}

/// Runs `blockscan train`.
pub fn run(args: TrainArgs) -> Result<()> {
    let first = &args.data[0];
    let manifest = if first.is_dir() { first.join("manifest.json") } else { first.clone() };
    let ref_height = match args.ref_height {
        Some(h) => h,
        None => mean_height(&manifest)?,
    };
    let config = SegmentConfig {
        backbone: args.backbone,
        clustering: args.clustering,
        width: args.width,
        points_per_tile: args.points,
        ref_height_m: ref_height,
        normals: args.normals,
        ..SegmentConfig::default()
    };
    let options = TrainOptions {
        data: args.data.clone(),
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        val_fraction: args.val_fraction,
        max_tiles: args.max_tiles,
        init: args.init.clone(),
        offset_balance: args.offset_balance,
    };
    let state = train(&config, &options, &args.out, args.resume, &mut |line| println!("{line}"))?;
    if let Some(last) = state.history.last() {
        println!(
            "trained {} epochs → {} (validation P {:.1} % R {:.1} %)",
            state.history.len(),
            args.out.display(),
            100.0 * last.val_precision,
            100.0 * last.val_recall
        );
    }
    Ok(())
}

/// Mean height of the block types the set's truth plans use, from its catalog.
fn mean_height(manifest: &std::path::Path) -> Result<f64> {
    let (m, base) = crate::synth::write::read_manifest(manifest)?;
    let named = std::path::Path::new(&m.catalog);
    let catalog_path = if named.is_absolute() || crate::shipped::is_builtin_catalog(named) { PathBuf::from(&m.catalog) } else { base.join(&m.catalog) };
    let catalog = crate::shipped::load_catalog(Some(&catalog_path))?;
    let (mut sum, mut w) = (0.0, 0.0);
    for (name, weight) in &m.config.types {
        if let Some(t) = catalog.get(name) {
            sum += t.height * weight;
            w += weight;
        }
    }
    Ok(if w > 0.0 { sum / w } else { 2.0 })
}
