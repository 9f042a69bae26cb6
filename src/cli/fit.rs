//! `blockscan fit CLOUD... [--instances LABELS.ply] --catalog C --out plan.json`: the pose
//! and type of every given segment (see [`crate::pose`]).
//!
//! Segments come from a per-point instance field: of a separate labelled cloud (the same
//! points in the same order, e.g. from CloudCompare or a truth cloud) or, by default, of
//! the input clouds themselves. Instance ids < 0 are unlabelled. Each segment is fitted
//! against every candidate type, in parallel over segments; results are collected in id
//! order, so the same inputs and seed give the same plan.

use super::sensor_arg;
use crate::cloud::{Scene, Sensor, instance_ids, parse_inputs, read_cloud};
use crate::pipeline::block_of;
use crate::plan::{Plan, write_plan};
use crate::pose::batch::{FitOptions, default_cache_dir, fit_all, load_models, segments_by_label};
use crate::pose::{ModelParams, PoseModel};
use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `blockscan fit`.
#[derive(clap::Args, Debug)]
pub struct FitArgs {
    /// Point-cloud files (PLY, LAS/LAZ, XYZ); `uav:PATH` / `mbes:PATH` set a file's sensor.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Sensor of all files (uav, mbes, other); else guessed from the file names.
    #[arg(long, value_parser = sensor_arg)]
    pub sensor: Option<Sensor>,
    /// Labelled cloud with the segments (same points, same order); default: the inputs.
    #[arg(long)]
    pub instances: Option<PathBuf>,
    /// Name of the instance field.
    #[arg(long, default_value = "instance")]
    pub field: String,
    /// Block catalog (TOML); `built-in`: the catalog built into blockscan.
    #[arg(long, default_value = crate::shipped::CATALOG_NAME)]
    pub catalog: PathBuf,
    /// Candidate types, comma-separated (default: every catalog type).
    #[arg(long, value_delimiter = ',')]
    pub types: Option<Vec<String>>,
    /// Output plan (blockscan-plan/1 JSON), written atomically.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the random choices.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Noise level σ of the cloud (m); default by sensor (UAV 0.015, MBES 0.025).
    #[arg(long)]
    pub noise: Option<f32>,
    /// Segments with fewer points are skipped.
    #[arg(long, default_value_t = 30)]
    pub min_points: usize,
    /// PPF model and voting settings.
    #[command(flatten)]
    pub ppf: PpfArgs,
    /// Folder of the PPF model cache (default: $XDG_CACHE_HOME/blockscan/ppf or
    /// ~/.cache/blockscan/ppf).
    #[arg(long)]
    pub cache: Option<PathBuf>,
}

/// PPF settings shared by `fit` and `bench fit`.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct PpfArgs {
    /// Distance step of the PPF model as a fraction of the block diameter.
    #[arg(long, default_value_t = ModelParams::default().distance_step_rel)]
    pub distance_step: f32,
    /// Angle bins over 360° of the PPF model.
    #[arg(long, default_value_t = ModelParams::default().angle_bins)]
    pub angle_bins: u32,
    /// Voting reference points per segment and type.
    #[arg(long)]
    pub references: Option<usize>,
}

impl PpfArgs {
    /// The model parameters these settings ask for.
    pub fn model_params(&self) -> ModelParams {
        ModelParams { distance_step_rel: self.distance_step, angle_bins: self.angle_bins, ..ModelParams::default() }
    }
}

/// Runs `blockscan fit`.
pub fn run(args: FitArgs) -> Result<()> {
    let started = Instant::now();
    let inputs = parse_inputs(&args.files, args.sensor);
    let (scene, _) = Scene::read(&inputs)?;
    let labels = read_labels(&scene, &args)?;
    let catalog = crate::shipped::load_catalog(Some(&args.catalog))?;
    let model_params = args.ppf.model_params();
    let models = load_models(&catalog, args.types.as_deref(), &model_params, &args.cache.clone().unwrap_or_else(default_cache_dir))?;
    let candidates: Vec<&PoseModel> = models.iter().collect();
    let segments = segments_by_label(&scene, &labels);
    let options = FitOptions { seed: args.seed, noise: args.noise, min_points: args.min_points, model: model_params, references: args.ppf.references };
    let (fits, times) = fit_all(&segments, &candidates, &options, true);

    let mut plan = Plan::new(scene.origin, catalog.path.display().to_string());
    let mut skipped = Vec::new();
    for (seg, fit) in segments.iter().zip(fits) {
        match fit {
            Ok(f) => match crate::pipeline::plausible(&f, &seg.points, &catalog) {
                Ok(()) => plan.blocks.push(block_of(seg.id, &f, scene.origin)),
                Err(why) => skipped.push(format!("segment {}: {why}", seg.id)),
            },
            Err(e) => skipped.push(format!("segment {}: {e}", seg.id)),
        }
    }
    write_plan(&args.out, &plan)?;
    for s in &skipped {
        eprintln!("skipped {s}");
    }
    eprintln!(
        "fitted {} of {} segments ({} points) against {} type(s) in {:.2} s (voting {:.2} s, ICP {:.2} s, scores {:.2} s, summed over threads) -> {}",
        plan.blocks.len(),
        segments.len(),
        segments.iter().map(|s| s.points.len()).sum::<usize>(),
        candidates.len(),
        started.elapsed().as_secs_f64(),
        times.vote.as_secs_f64(),
        times.icp.as_secs_f64(),
        times.score.as_secs_f64(),
        args.out.display()
    );
    Ok(())
}

/// Per-point instance ids over all the scene's points (clouds in order).
fn read_labels(scene: &Scene, args: &FitArgs) -> Result<Vec<i32>> {
    let total = scene.len();
    let labels = match &args.instances {
        Some(path) => {
            let (cloud, _) = read_cloud(path, Some(scene.origin))?;
            let ids = instance_ids(&cloud, path, &args.field)?;
            if ids.len() != total {
                bail!("{}: {} labelled points, but the input clouds hold {total}", path.display(), ids.len());
            }
            ids
        }
        None => {
            let mut ids = Vec::with_capacity(total);
            for c in &scene.clouds {
                ids.extend(instance_ids(c, &c.path, &args.field).context("no labels: give --instances LABELS.ply or a cloud with an instance field")?);
            }
            ids
        }
    };
    Ok(labels)
}
