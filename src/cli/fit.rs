//! `blockscan fit CLOUD... [--instances LABELS.ply] --catalog C --out plan.json`: the pose
//! and type of every given segment (see [`crate::pose`]).
//!
//! Segments come from a per-point instance field: of a separate labelled cloud (the same
//! points in the same order, e.g. from CloudCompare or a truth cloud) or, by default, of
//! the input clouds themselves. Instance ids < 0 are unlabelled. Each segment is fitted
//! against every candidate type, in parallel over segments; results are collected in id
//! order, so the same inputs and seed give the same plan.

use super::eval::instance_ids;
use super::{parse_inputs, sensor_arg};
use crate::catalog::Catalog;
use crate::cloud::{Scene, Sensor, read_cloud};
use crate::plan::{Block, Plan, write_plan};
use crate::pose::{FitParams, ModelParams, PoseModel, SegmentFit, StageTimes, fit_segment};
use anyhow::{Context, Result, bail};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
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
    /// Block catalog.
    #[arg(long, default_value = super::eval::DEFAULT_CATALOG)]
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

/// One segment to fit.
#[derive(Clone, Debug)]
pub struct Segment {
    /// Instance id (the plan block id).
    pub id: i32,
    /// Its points (relative to the scene origin).
    pub points: Vec<Vec3>,
    /// The sensor most of its points come from.
    pub sensor: Sensor,
    /// Normals of the points (oriented for this segment), when already known; else
    /// they are estimated from the segment.
    pub normals: Option<Vec<Vec3>>,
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

/// Settings of [`fit_all`].
#[derive(Clone, Copy, Debug)]
pub struct FitOptions {
    /// Seed of the random choices.
    pub seed: u64,
    /// Noise σ (m), overriding the sensor's default.
    pub noise: Option<f32>,
    /// Segments with fewer points are skipped.
    pub min_points: usize,
    /// Model parameters (must be those the models were built with).
    pub model: ModelParams,
    /// Voting references per segment and type (default: [`FitParams::default`]).
    pub references: Option<usize>,
}

/// The default model cache folder.
pub fn default_cache_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_CACHE_HOME").filter(|s| !s.is_empty()) {
        return PathBuf::from(x).join("blockscan/ppf");
    }
    match std::env::var_os("HOME").filter(|s| !s.is_empty()) {
        Some(h) => PathBuf::from(h).join(".cache/blockscan/ppf"),
        None => std::env::temp_dir().join("blockscan-ppf"),
    }
}

/// The models of the candidate types (all types when `types` is `None`), in catalog order.
pub fn load_models(catalog: &Catalog, types: Option<&[String]>, params: &ModelParams, cache: &Path) -> Result<Vec<PoseModel>> {
    let chosen: Vec<_> = match types {
        None => catalog.blocks.iter().collect(),
        Some(names) => {
            let mut out = Vec::new();
            for n in names {
                let n = n.trim();
                match catalog.get(n) {
                    Some(b) => out.push(b),
                    None => bail!(
                        "{}: no block type {n:?} (types: {})",
                        catalog.path.display(),
                        catalog.blocks.iter().map(|b| b.name.as_str()).collect::<Vec<_>>().join(", ")
                    ),
                }
            }
            out
        }
    };
    if chosen.is_empty() {
        bail!("no candidate block types");
    }
    chosen
        .par_iter()
        .map(|b| PoseModel::load_or_build(cache, b, params).with_context(|| format!("PPF model of {}", b.name)))
        .collect()
}

/// Runs `blockscan fit`.
pub fn run(args: FitArgs) -> Result<()> {
    let started = Instant::now();
    let inputs = parse_inputs(&args.files, args.sensor);
    let (scene, _) = Scene::read(&inputs)?;
    let labels = read_labels(&scene, &args)?;
    let catalog = Catalog::load(&args.catalog)?;
    let model_params = args.ppf.model_params();
    let models = load_models(&catalog, args.types.as_deref(), &model_params, &args.cache.clone().unwrap_or_else(default_cache_dir))?;
    let candidates: Vec<&PoseModel> = models.iter().collect();
    let segments = segments(&scene, &labels);
    let options = FitOptions { seed: args.seed, noise: args.noise, min_points: args.min_points, model: model_params, references: args.ppf.references };
    let (fits, times) = fit_all(&segments, &candidates, &options, true);

    let mut plan = Plan::new(scene.origin, args.catalog.display().to_string());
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

/// The plan block of a segment's fit (`origin`: the scene origin the points are relative to).
pub fn block_of(id: i32, fit: &SegmentFit, origin: glam::DVec3) -> Block {
    let w = fit.winner();
    let mut b = Block::new(id.max(0) as u32, w.type_name.clone(), origin + w.position, w.rotation);
    b.fitness = w.scores.fitness;
    b.rmse = w.scores.rmse;
    b.points = fit.points as u64;
    b.scores = fit.fits.iter().map(|f| (f.type_name.clone(), f.scores.score)).collect();
    b
}

/// Fits every segment in parallel (results in segment order), with a progress bar when
/// `progress` and stderr is a terminal. Also returns the stage times summed over segments.
pub fn fit_all(segments: &[Segment], candidates: &[&PoseModel], args: &FitOptions, progress: bool) -> (Vec<Result<SegmentFit, crate::pose::PoseError>>, StageTimes) {
    let bar = if progress {
        ProgressBar::with_draw_target(Some(segments.len() as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) = ProgressStyle::with_template("{spinner} fitting {bar:40} {pos}/{len} segments {elapsed} (eta {eta})") {
        bar.set_style(style);
    }
    let fits: Vec<_> = segments
        .par_iter()
        .map(|seg| {
            let mut params = FitParams::for_sensor(seg.sensor);
            params.min_points = args.min_points;
            params.model = args.model;
            if let Some(r) = args.references {
                params.max_references = r.max(1);
                params.min_references = params.min_references.min(params.max_references);
            }
            if let Some(n) = args.noise {
                params.noise_m = n;
            }
            // Each segment's seed depends on its id only: the plan does not depend on the
            // scheduling or on which other segments exist.
            let seed = args.seed ^ (seg.id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let r = fit_segment(&seg.points, seg.normals.as_deref(), candidates, &params, seed);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let mut times = StageTimes::default();
    for f in fits.iter().flatten() {
        times += f.times;
    }
    (fits, times)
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

/// The segments by instance id (ascending), each with its majority sensor.
fn segments(scene: &Scene, labels: &[i32]) -> Vec<Segment> {
    let mut by_id: BTreeMap<i32, (Vec<Vec3>, [usize; 3])> = BTreeMap::new();
    let mut i = 0usize;
    for c in &scene.clouds {
        // A per-point `sensor` field (as `blockscan synth` writes for merged surveys)
        // overrides the cloud's sensor.
        let per_point = c.field("sensor").map(|f| &f.values);
        for (k, p) in c.points.iter().enumerate() {
            if let Some(&id) = labels.get(i)
                && id >= 0
            {
                let s = per_point
                    .and_then(|v| v.get_f64(k))
                    .and_then(|code| Sensor::from_code(code as i32))
                    .unwrap_or(c.sensor)
                    .code() as usize;
                let e = by_id.entry(id).or_default();
                e.0.push(*p);
                if let Some(n) = e.1.get_mut(s) {
                    *n += 1;
                }
            }
            i += 1;
        }
    }
    by_id
        .into_iter()
        .map(|(id, (points, counts))| {
            let best = (0..3).max_by_key(|&k| (counts[k], std::cmp::Reverse(k))).unwrap_or(0);
            Segment { id, points, sensor: Sensor::from_code(best as i32).unwrap_or(Sensor::Other), normals: None }
        })
        .collect()
}
