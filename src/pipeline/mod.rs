//! The whole job, one function for the CLI (`blockscan detect`) and the app: survey points
//! → instance segmentation (the trained network, the classical baseline, or labels the
//! clouds carry) → per segment,
//! pose and type by PPF + ICP → fit-driven refinement ([`refine`]: the posed models
//! re-assign the points, duplicates go, leftovers are fitted again) → a plan and per-point
//! labels. Stages report progress and stop at the next check when `cancel` is set.

pub mod journal;
pub mod loose;
pub mod refine;
pub mod screen;
pub mod snap;
pub mod tiles;

use crate::catalog::Catalog;
use crate::pose::batch::{FitOptions, Segment, fit_all, load_models};
use crate::cloud::{Scene, Sensor};
use crate::plan::Plan;
use crate::pose::ModelParams;
use crate::segment::classical::{RegionGrowing, region_growing};
use anyhow::{Result, bail};
use glam::Vec3;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How segments are found.
#[derive(Clone, Debug, PartialEq)]
pub enum Segmentation {
    /// A trained network: the built-in one or a model folder.
    Network(crate::shipped::ModelSource),
    /// Region growing on normals (the classical baseline).
    Classical(RegionGrowing),
    /// The clouds' own per-point instance ids in this field: a segmentation made elsewhere
    /// (by hand, say), or a synthetic scene's truth labels, which gives the ceiling of the
    /// stages after segmentation. Points with ids below 0 are not block points.
    Field(String),
}

/// Fits with a smaller share of their segment's points on the model are rejected.
pub const MIN_FITNESS: f64 = 0.2;

/// Checks that a fit is a block: fitness at least [`MIN_FITNESS`] and the model origin
/// within one diameter of the segment's points (ICP can run off on tiny segments).
pub fn plausible(fit: &crate::pose::SegmentFit, points: &[Vec3], catalog: &Catalog) -> Result<(), String> {
    let centroid = points.iter().fold(glam::DVec3::ZERO, |a, p| a + p.as_dvec3()) / points.len().max(1) as f64;
    let w = fit.winner();
    let reach = catalog.get(&w.type_name).map(|t| t.diameter).unwrap_or(0.0);
    let off = w.position.distance(centroid);
    if w.scores.fitness < MIN_FITNESS || off > reach {
        return Err(format!("best fit {} has fitness {:.2} at {:.2} m from the points", w.type_name, w.scores.fitness, off));
    }
    Ok(())
}

/// The plan block of a segment's fit (`origin`: the scene origin the points are relative to).
pub fn block_of(id: i32, fit: &crate::pose::SegmentFit, origin: glam::DVec3) -> crate::plan::Block {
    let w = fit.winner();
    let mut b = crate::plan::Block::new(id.max(0) as u32, w.type_name.clone(), origin + w.position, w.rotation);
    b.fitness = w.scores.fitness;
    b.rmse = w.scores.rmse;
    b.points = fit.points as u64;
    b.scores = fit.fits.iter().map(|f| (f.type_name.clone(), f.scores.score)).collect();
    b
}

/// Options of [`detect`].
#[derive(Clone, Debug)]
pub struct DetectOptions {
    /// Segmentation method.
    pub segmentation: Segmentation,
    /// Candidate types (all catalog types when `None`).
    pub types: Option<Vec<String>>,
    /// With `types` `None`: screen the catalog's types on the largest segments first and
    /// fit only those found ([`screen`]); else every type is a candidate for every block.
    pub screen_types: bool,
    /// Where PPF models are cached.
    pub model_cache: PathBuf,
    /// Seed of every random choice.
    pub seed: u64,
    /// Segments with fewer points are not fitted.
    pub min_points: usize,
    /// Fit-driven refinement of the segmentation (`None`: the segments' labels are kept).
    pub refine: Option<refine::RefineParams>,
    /// How the network's outputs become instances, instead of the model's own
    /// (`config.json`); for comparisons.
    pub clustering: Option<crate::segment::Clustering>,
    /// Pose and refinement run this many times with different seeds, and the blocks
    /// most runs agree on are kept ([`refine::merge_runs`]); 1 runs them once. The runs
    /// after the first take over its blocks of [`SETTLED_POINTS`] or more as they are.
    pub runs: usize,
}

/// The seed of run `run` of [`DetectOptions::runs`] (run 0 keeps the given seed).
pub fn run_seed(seed: u64, run: usize) -> u64 {
    seed ^ (run as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)
}

/// Where [`DetectOptions::runs`] is more than 1, the first run's blocks that keep at least
/// this many points are settled: the later runs take them over as they are and spend
/// their pose and refinement work on the rest of the survey (the other segments, the
/// leftovers, the balls around the less well seen blocks) (points).
pub const SETTLED_POINTS: usize = 400;

/// The blocks of a run's result that keep at least `min_points` points, and their ids.
fn settled_blocks((blocks, labels): &(Vec<refine::Fitted>, Vec<i32>), min_points: usize) -> (Vec<refine::Fitted>, std::collections::HashSet<i32>) {
    let mut counts: std::collections::HashMap<i32, usize> = std::collections::HashMap::new();
    for &l in labels.iter().filter(|&&l| l >= 0) {
        *counts.entry(l).or_default() += 1;
    }
    let kept: Vec<refine::Fitted> = blocks.iter().filter(|f| counts.get(&f.id).copied().unwrap_or(0) >= min_points).cloned().collect();
    let ids = kept.iter().map(|f| f.id).collect();
    (kept, ids)
}

/// The pipeline's stages, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Finding the blocks' points.
    Segment,
    /// Fitting pose and type per segment.
    Pose,
    /// Re-assigning points by the fitted blocks.
    Refine,
}

/// CPU time of the whole process (all threads) per stage of [`detect`] (s); 0 where the
/// process's CPU time cannot be read. CPU time over wall time says how many cores a stage kept busy.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageCpu {
    /// Segmentation.
    pub segment: f64,
    /// Building or loading the PPF models.
    pub models: f64,
    /// Pose and type (with the survey's normals).
    pub pose: f64,
    /// Fit-driven refinement.
    pub refine: f64,
    /// The plan's figures, loose blocks and labels.
    pub plan: f64,
}

/// CPU seconds of the process so far, 0 where they cannot be read.
fn cpu_now() -> f64 {
    crate::clock::process_cpu_s().unwrap_or(0.0)
}

/// Time per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DetectTimes {
    /// Segmentation.
    pub segment: Duration,
    /// Building or loading the PPF models.
    pub models: Duration,
    /// Pose and type.
    pub pose: Duration,
    /// Fit-driven refinement.
    pub refine: Duration,
    /// The plan's figures against the survey, loose blocks dropped, labels.
    pub plan: Duration,
    /// CPU time of each stage.
    pub cpu: StageCpu,
}

/// What [`detect`] found.
pub struct Detection {
    /// The plan (blocks numbered 1, 2, …).
    pub plan: Plan,
    /// Plan block id of every input point (clouds in order), −1 none.
    pub labels: Vec<i32>,
    /// Segments found.
    pub segments: usize,
    /// Segments that gave no block, and why.
    pub skipped: Vec<String>,
    /// Time per stage.
    pub times: DetectTimes,
    /// The type screening, when it ran.
    pub screen: Option<screen::TypeScreen>,
    /// Time per step of refinement, summed over runs and rounds.
    pub refine_steps: Vec<refine::StepTime>,
}

/// Every point of a scene (clouds in order, scene-local) with its sensor code (0 UAV,
/// 1 MBES, 2 other): the per-point `sensor` field where there is one, else the cloud's.
pub fn survey_points(scene: &Scene) -> (Vec<Vec3>, Vec<i32>) {
    let mut points = Vec::with_capacity(scene.len());
    let mut sensor = Vec::with_capacity(scene.len());
    for c in &scene.clouds {
        let per_point = c.field("sensor");
        for (i, p) in c.points.iter().enumerate() {
            points.push(*p);
            sensor.push(per_point.and_then(|f| f.values.get_f64(i)).map(|v| v as i32).unwrap_or(c.sensor.code()));
        }
    }
    (points, sensor)
}

/// Every point's beam vector ([`crate::cloud::Cloud::beam`]; zero where unknown), in the
/// order of [`survey_points`]; empty when no cloud carries beams.
pub fn survey_beams(scene: &Scene) -> Vec<Vec3> {
    if !crate::cloud::swath::has_beams(scene) {
        return Vec::new();
    }
    scene.clouds.iter().flat_map(|c| (0..c.len()).map(move |i| c.beam(i).unwrap_or(Vec3::ZERO))).collect()
}

/// What is done to a survey before detection (both by default).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conditioning {
    /// Move each MBES survey line onto its neighbours and the UAV cloud ([`crate::cloud::swath`]).
    pub align_swaths: bool,
    /// Move each sounding onto its local surface ([`crate::cloud::smooth`]).
    pub smooth_soundings: bool,
}

impl Default for Conditioning {
    fn default() -> Self {
        Conditioning { align_swaths: true, smooth_soundings: true }
    }
}

/// Whether [`condition_survey`] has anything to do on `scene`.
pub fn needs_conditioning(scene: &Scene) -> bool {
    crate::cloud::swath::has_beams(scene) || crate::cloud::smooth::has_soundings(scene)
}

/// A step of [`condition_survey`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConditioningStep {
    /// [`Conditioning::align_swaths`].
    SwathAlignment,
    /// [`Conditioning::smooth_soundings`].
    Smoothing,
}

/// Makes `scene` ready for detection ([`Conditioning`]), in place; each step that ran, with
/// what it did in one line for people.
pub fn condition_survey(scene: &mut Scene, conditioning: Conditioning) -> Vec<(ConditioningStep, String)> {
    let mut said = Vec::new();
    if conditioning.align_swaths {
        if let Some(r) = crate::cloud::swath::align_swaths(scene, &crate::cloud::swath::SwathParams::default()) {
            said.push((ConditioningStep::SwathAlignment, r.summary()));
        }
    }
    if conditioning.smooth_soundings {
        if let Some(r) = crate::cloud::smooth::smooth_soundings(scene, &crate::cloud::smooth::SmoothParams::default()) {
            said.push((ConditioningStep::Smoothing, r.summary()));
        }
    }
    said
}

/// The fitted blocks (and their figures) less the loose ones ([`loose::loose`], at
/// [`refine::RefineParams::max_loose_rel`]), judged by their figures against the survey
/// and the sensors of the points `labels` gives them.
fn drop_loose(
    fitted: Vec<refine::Fitted>,
    figures: Vec<Option<(f64, f64, usize)>>,
    labels: &[i32],
    sensor: &[i32],
    counts: &std::collections::HashMap<i32, u64>,
    p: &refine::RefineParams,
) -> (Vec<refine::Fitted>, Vec<Option<(f64, f64, usize)>>) {
    let mut mbes: std::collections::HashMap<i32, u64> = std::collections::HashMap::new();
    for (&l, &s) in labels.iter().zip(sensor) {
        if l >= 0 && s == 1 {
            *mbes.entry(l).or_default() += 1;
        }
    }
    let figs: Vec<loose::FitFigures> = fitted
        .iter()
        .zip(&figures)
        .map(|(f, fig)| {
            let points = counts.get(&f.id).copied().unwrap_or(0);
            let mbes_share = mbes.get(&f.id).copied().unwrap_or(0) as f64 / points.max(1) as f64;
            loose::FitFigures { rmse: fig.map_or(f64::NAN, |x| x.1), mbes_share, points }
        })
        .collect();
    let ratio = f64::from(p.mbes_tolerance_m) / f64::from(p.uav_tolerance_m.max(1e-6));
    let flags = loose::loose(&figs, f64::from(p.max_loose_rel), ratio);
    let debug = std::env::var_os("BLOCKSCAN_DEBUG_REFINE").is_some();
    fitted
        .into_iter()
        .zip(figures)
        .zip(flags.iter().zip(&figs))
        .filter_map(|((f, fig), (&is_loose, x))| {
            if is_loose && debug {
                eprintln!("refine: block {} at {:.2?} dropped as loose: rmse {:.3} m, mbes {:.2}, points {}", f.id, f.fit.winner().position, x.rmse, x.mbes_share, x.points);
            }
            (!is_loose).then_some((f, fig))
        })
        .unzip()
}

/// The sensor of most of the points `idx` (ties: UAV before MBES before other).
fn majority_sensor(idx: &[u32], sensor: &[i32]) -> Sensor {
    let mut counts = [0usize; 3];
    for &i in idx {
        counts[sensor.get(i as usize).copied().unwrap_or(2).clamp(0, 2) as usize] += 1;
    }
    if counts[1] > counts[0] && counts[1] >= counts[2] {
        Sensor::Mbes
    } else if counts[0] >= counts[2] {
        Sensor::Uav
    } else {
        Sensor::Other
    }
}

/// Poses per type a refinement ball's fit offers ([`crate::pose::fit_segment_alternatives`]).
pub const BALL_ALTERNATIVES: usize = 4;

/// … where the soundings carry their beams: the beams refute more of the wrong poses, so
/// more can be offered (four MBES-mostly sets, detection: 4 poses 95.5 / 84.1 %, 6 poses
/// 96.6 / 85.2, 8 poses 95.5 / 85.3 at about 1.2 s more per 100 k points than 6; without
/// beams 8 lost precision, 94.1 / 84.8 → 92.2 / 84.3).
pub const BALL_ALTERNATIVES_WITH_BEAMS: usize = 6;

/// Each fitted segment's block, posed as the survey picks among the fit's own pose and
/// its type's [`refine::RefineParams::segment_alternatives`] best poses (the first is
/// usually the fit's own again; implausible ones are not offered)
/// ([`refine::choose_segment_pose`]); blocks in `settled` and blocks without their segment
/// in `segments` stay as they are. Seeded as [`fit_all`] is.
#[allow(clippy::too_many_arguments)]
fn offer_segment_poses(
    survey: &refine::Survey,
    candidates: &[&crate::pose::PoseModel],
    fitted: Vec<refine::Fitted>,
    segments: &[Segment],
    settled: &std::collections::HashSet<i32>,
    foreground: &[bool],
    params: &refine::RefineParams,
    fit_options: &FitOptions,
    catalog: &Catalog,
) -> Vec<refine::Fitted> {
    use rayon::prelude::*;
    let calibrated = refine::calibrate(survey, candidates, &fitted, params);
    let by_id: std::collections::HashMap<i32, &Segment> = segments.iter().map(|s| (s.id, s)).collect();
    fitted
        .into_par_iter()
        .map(|f| {
            let (Some(seg), Some(model)) = (by_id.get(&f.id).filter(|_| !settled.contains(&f.id)), candidates.get(f.model)) else { return f };
            let fp = fit_options.params_for(seg.sensor);
            let seed = fit_options.seed ^ (seg.id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let Ok(poses) = crate::pose::fit_segment_alternatives(&seg.points, seg.normals.as_deref(), &[*model], &fp, seed, params.segment_alternatives) else { return f };
            let mut offered = vec![f.clone()];
            for pose in poses.iter().filter(|pose| plausible(pose, &seg.points, catalog).is_ok()) {
                let mut g = f.clone();
                let winner = g.fit.best;
                let Some(slot) = g.fit.fits.get_mut(winner) else { continue };
                *slot = pose.winner().clone();
                offered.push(g);
            }
            refine::choose_segment_pose(survey, candidates, offered, foreground, &calibrated).unwrap_or(f)
        })
        .collect()
}

/// Mixed into the seed of refinement's second segmentation.
#[cfg(feature = "learn")]
const RESEGMENT_SEED: u64 = 0x5EED;

/// The network on the survey points where `mask` is set, alone (refinement's
/// [`refine::Resegment`]): its instances as lists of survey point indices; none when it fails.
#[cfg(feature = "learn")]
#[allow(clippy::too_many_arguments)]
fn instances_of_subset(segmenter: &crate::segment::infer::Segmenter, points: &[Vec3], normals: &[Vec3], sensor: &[i32], mask: &[bool], seed: u64, cancel: &AtomicBool) -> Vec<Vec<u32>> {
    let idx: Vec<u32> = (0..points.len() as u32).filter(|&i| mask.get(i as usize).copied().unwrap_or(false)).collect();
    let pts: Vec<Vec3> = idx.iter().map(|&i| points[i as usize]).collect();
    let nrm: Vec<Vec3> = idx.iter().filter_map(|&i| normals.get(i as usize).copied()).collect();
    let sen: Vec<i32> = idx.iter().map(|&i| sensor.get(i as usize).copied().unwrap_or(2)).collect();
    let Ok(r) = segmenter.segment_with_normals(&pts, Some(&nrm), &sen, seed, &|_| {}, cancel) else { return Vec::new() };
    let mut groups: BTreeMap<i32, Vec<u32>> = BTreeMap::new();
    for (k, &l) in r.labels.iter().enumerate() {
        if l >= 0 {
            groups.entry(l).or_default().push(idx[k]);
        }
    }
    groups.into_values().collect()
}

/// Runs segmentation and pose on a scene. `progress(stage, share)` is called as work
/// goes; `cancel` makes it return an error at the next stage boundary or tile.
pub fn detect(
    scene: &Scene,
    catalog: &Catalog,
    catalog_ref: &str,
    options: &DetectOptions,
    progress: &(dyn Fn(Stage, f32) + Sync),
    cancel: &AtomicBool,
) -> Result<Detection> {
    let (points, sensor) = survey_points(scene);
    if points.is_empty() {
        bail!("the scene has no points");
    }
    let mut cpu = StageCpu::default();
    let cpu_started = cpu_now();
    let normals_started = Instant::now();
    // Normals once for the whole survey (the pose stage and refinement re-orient them per
    // point set, as estimating them on the set would; a network with normal inputs takes
    // them too).
    let survey_normals = crate::pose::normals::estimate_normals(&points, crate::pose::FitParams::default().normal_k)?;
    let normals_time = normals_started.elapsed();
    let normals_cpu = cpu_now() - cpu_started;
    let t = Instant::now();
    let c = cpu_now();
    progress(Stage::Segment, 0.0);
    #[cfg(feature = "learn")]
    let mut segmenter = None;
    let (labels, foreground) = match &options.segmentation {
        Segmentation::Network(dir) => {
            #[cfg(feature = "learn")]
            {
                let mut loaded = dir.load()?;
                if let Some(c) = options.clustering {
                    loaded.config.clustering = c;
                }
                let s = loaded.segment_with_normals(&points, Some(&survey_normals), &sensor, options.seed, &|f| progress(Stage::Segment, f), cancel)?;
                segmenter = Some(loaded);
                (s.labels, Some(s.foreground))
            }
            #[cfg(not(feature = "learn"))]
            {
                bail!("{}: this build has no network segmentation (feature `learn`); use the classical baseline (--classical)", dir.name())
            }
        }
        Segmentation::Classical(params) => {
            let normals = crate::pose::normals::estimate_normals(&points, 16)?;
            (region_growing(&points, &normals, params), None)
        }
        Segmentation::Field(name) => {
            let mut labels = Vec::with_capacity(points.len());
            for c in &scene.clouds {
                labels.extend(crate::cloud::instance_ids(c, &c.path, name)?);
            }
            let foreground: Vec<bool> = labels.iter().map(|&l| l >= 0).collect();
            (labels, Some(foreground))
        }
    };
    progress(Stage::Segment, 1.0);
    let segment_time = t.elapsed();
    cpu.segment = cpu_now() - c;
    if cancel.load(Ordering::Relaxed) {
        bail!("cancelled");
    }

    let normals_of = |idx: &[u32]| -> (Vec<Vec3>, Vec<Vec3>) {
        let pts: Vec<Vec3> = idx.iter().map(|&i| points[i as usize]).collect();
        let raw: Vec<Vec3> = idx.iter().map(|&i| survey_normals[i as usize]).collect();
        let n = crate::pose::normals::orient_all(&pts, &raw);
        (pts, n)
    };
    // Segments by id, each with its majority sensor.
    let mut by_id: BTreeMap<i32, Vec<u32>> = BTreeMap::new();
    for (i, &l) in labels.iter().enumerate() {
        if l >= 0 {
            by_id.entry(l).or_default().push(i as u32);
        }
    }
    let segment_points: Vec<Vec<u32>> = by_id.values().cloned().collect();
    let segments: Vec<Segment> = by_id
        .into_iter()
        .map(|(id, idx)| {
            let s = majority_sensor(&idx, &sensor);
            let (pts, normals) = normals_of(&idx);
            Segment { id, points: pts, sensor: s, normals: Some(normals) }
        })
        .collect();

    let t = Instant::now();
    let c = cpu_now();
    let model_params = ModelParams::default();
    let models = load_models(catalog, options.types.as_deref(), &model_params, &options.model_cache)?;
    let models_time = t.elapsed();
    cpu.models = cpu_now() - c;
    let all: Vec<&crate::pose::PoseModel> = models.iter().collect();
    let t = Instant::now();
    let c = cpu_now();
    progress(Stage::Pose, 0.0);
    let screen_options = FitOptions { seed: options.seed, noise: None, min_points: options.min_points, model: model_params, references: None };
    let screen = (options.types.is_none() && options.screen_types && all.len() > 2).then(|| screen::screen_types(&segments, &all, &screen_options, &|t| catalog.get(t).map(|b| (b.family.clone(), b.diameter))));
    let candidates: Vec<&crate::pose::PoseModel> = match &screen {
        Some(s) if !s.kept.is_empty() => all.iter().copied().filter(|m| s.kept.contains(&m.type_name)).collect(),
        _ => all.clone(),
    };
    let mut pose_time = t.elapsed() + normals_time;
    cpu.pose = cpu_now() - c + normals_cpu;
    let mut refine_time = Duration::ZERO;
    let steps = refine::StepTimes::new();
    let model_index = |f: &crate::pose::SegmentFit| candidates.iter().position(|m| m.type_name == f.winner().type_name);
    let beams = survey_beams(scene);
    let survey = refine::Survey::new(&points, &sensor).map(|s| s.with_beams(&beams));
    let ball_alternatives = if beams.is_empty() { BALL_ALTERNATIVES } else { BALL_ALTERNATIVES_WITH_BEAMS };
    // Several runs only make sense where refinement can judge their blocks together.
    // Where refinement looks for blocks: the network's block/ground call, else every
    // segmented point.
    let block_points: Vec<bool> = foreground.clone().unwrap_or_else(|| labels.iter().map(|&l| l >= 0).collect());
    let runs = if options.refine.is_some() && survey.is_some() { options.runs.max(1) } else { 1 };
    // Without the network there is no ground call to drop blocks by (region growing leaves
    // many block points unsegmented).
    let refine_params = options.refine.map(|p| if foreground.is_none() { p.without_ground_call() } else { p }).map(|p| p.for_runs(runs));
    let mut skipped = Vec::new();
    let mut results: Vec<(Vec<refine::Fitted>, Vec<i32>)> = Vec::with_capacity(runs);
    // The first run's well-seen blocks, which the later runs take over ([`SETTLED_POINTS`]).
    let mut settled: Vec<refine::Fitted> = Vec::new();
    let mut settled_ids: std::collections::HashSet<i32> = std::collections::HashSet::new();
    for run in 0..runs {
        let seed = run_seed(options.seed, run);
        let share = |f: f32| (run as f32 + f) / runs as f32;
        let t = Instant::now();
        let c = cpu_now();
        progress(Stage::Pose, share(0.0));
        let fit_options = FitOptions { seed, ..screen_options };
        // Later runs fit only the segments the settled blocks do not mostly explain.
        let unsettled: Vec<Segment>;
        let to_fit: &[Segment] = if settled_ids.is_empty() {
            &segments
        } else {
            let first_labels = results.first().map(|(_, l)| l.as_slice()).unwrap_or_default();
            let taken = |i: u32| first_labels.get(i as usize).is_some_and(|l| settled_ids.contains(l));
            unsettled = segments
                .iter()
                .zip(&segment_points)
                .filter(|(s, idx)| !settled_ids.contains(&s.id) && idx.iter().filter(|&&i| taken(i)).count() * 2 < idx.len())
                .map(|(s, _)| s.clone())
                .collect();
            &unsettled
        };
        let (fits, _) = fit_all(to_fit, &candidates, &fit_options, false);
        progress(Stage::Pose, share(1.0));
        pose_time += t.elapsed();
        cpu.pose += cpu_now() - c;

        let mut fitted: Vec<refine::Fitted> = settled.clone();
        for (seg, fit) in to_fit.iter().zip(fits) {
            // The first run's reasons stand for all.
            let mut skip = |why: String| {
                if run == 0 {
                    skipped.push(format!("segment {} ({} points): {why}", seg.id, seg.points.len()));
                }
            };
            match fit {
                Ok(f) => {
                    if let Err(why) = plausible(&f, &seg.points, catalog) {
                        skip(why);
                        continue;
                    }
                    if let Some(model) = model_index(&f) {
                        fitted.push(refine::Fitted { id: seg.id, model, fit: f });
                    }
                }
                Err(e) => skip(e.to_string()),
            }
        }
        if cancel.load(Ordering::Relaxed) {
            bail!("cancelled");
        }
        if let (Some(params), Some(survey)) = (&refine_params, &survey)
            && params.segment_alternatives > 0
        {
            let t = Instant::now();
            let c = cpu_now();
            fitted = offer_segment_poses(survey, &candidates, fitted, to_fit, &settled_ids, &block_points, params, &fit_options, catalog);
            pose_time += t.elapsed();
            cpu.pose += cpu_now() - c;
        }

        let t = Instant::now();
        let c = cpu_now();
        let result = match (&refine_params, &survey) {
            (Some(params), Some(survey)) => {
                progress(Stage::Refine, share(0.0));
                let refit = |idx: &[u32], id: i32, types: Option<&[usize]>| -> Vec<refine::Fitted> {
                    // UAV parameters even for MBES balls: the MBES noise level (a wider trimming and
                    // inlier distance) lost blocks on the held-out scenes (armour 100: recall
                    // 87.5 → 85.1 % at IoU 0.5).
                    let mut fp = crate::pose::FitParams::for_sensor(Sensor::Uav);
                    fp.min_points = options.min_points;
                    fp.model = model_params;
                    let seed = seed ^ (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                    let (pts, normals) = normals_of(idx);
                    let chosen: Vec<&crate::pose::PoseModel> = match types {
                        Some(k) => k.iter().filter_map(|&k| candidates.get(k).copied()).collect(),
                        None => candidates.clone(),
                    };
                    let Ok(mut alternatives) = crate::pose::fit_segment_alternatives(&pts, Some(&normals), &chosen, &fp, seed, ball_alternatives) else { return Vec::new() };
                    // The fit's own choice (the type that scores best, its best pose) first.
                    if let Some(own) = alternatives.first().and_then(|a| crate::pose::classify::best_type(&a.fits))
                        && let Some(k) = alternatives.iter().position(|a| a.best == own)
                    {
                        let first = alternatives.remove(k);
                        alternatives.insert(0, first);
                    }
                    alternatives
                        .into_iter()
                        .filter(|f| plausible(f, &pts, catalog).is_ok())
                        .filter_map(|f| Some(refine::Fitted { id, model: model_index(&f)?, fit: f }))
                        .collect()
                };
                // The network once more on the points the first blocks leave unexplained.
                #[cfg(feature = "learn")]
                let (all_points, all_normals, all_sensors) = (&points, &survey_normals, &sensor);
                #[cfg(feature = "learn")]
                let resegment = segmenter.as_ref().map(|s| move |mask: &[bool]| instances_of_subset(s, all_points, all_normals, all_sensors, mask, seed ^ RESEGMENT_SEED, cancel));
                #[cfg(feature = "learn")]
                let resegment = resegment.as_ref().map(|f| f as &refine::Resegment);
                #[cfg(not(feature = "learn"))]
                let resegment = None;
                let result = refine::refine_timed(survey, &candidates, fitted, &labels, &block_points, params, &refit, resegment, &settled_ids, &steps);
                progress(Stage::Refine, share(1.0));
                result
            }
            _ => (fitted, labels.clone()),
        };
        refine_time += t.elapsed();
        cpu.refine += cpu_now() - c;
        if run == 0 && runs > 1 {
            (settled, settled_ids) = settled_blocks(&result, SETTLED_POINTS);
        }
        results.push(result);
        if cancel.load(Ordering::Relaxed) {
            bail!("cancelled");
        }
    }
    let t = Instant::now();
    let c = cpu_now();
    let (fitted, labels) = match (&refine_params, &survey) {
        (Some(params), Some(survey)) if results.len() > 1 => {
            steps.time("merge runs", || refine::merge_runs(survey, &candidates, results, &block_points, params, &refine::MergeRule::majority(runs), &settled_ids))
        }
        _ => results.pop().unwrap_or_default(),
    };
    refine_time += t.elapsed();
    cpu.refine += cpu_now() - c;
    let t = Instant::now();
    let c = cpu_now();
    let mut labels = labels;

    let mut plan = Plan::new(scene.origin, catalog_ref);
    let mut counts: std::collections::HashMap<i32, u64> = std::collections::HashMap::new();
    for &l in &labels {
        if l >= 0 {
            *counts.entry(l).or_default() += 1;
        }
    }
    // With refinement the figures are the final pose's against the whole survey (the
    // segment's or ball's fit scores describe the points it was fitted on).
    let figures: Vec<Option<(f64, f64, usize)>> = {
        use rayon::prelude::*;
        fitted
            .par_iter()
            .map(|f| match (&refine_params, &survey) {
                (Some(p), Some(s)) => {
                    let w = f.fit.winner();
                    snap::figures(s, candidates[f.model], w.rotation, w.position, p)
                }
                _ => None,
            })
            .collect()
    };
    // Loose fits go ([`loose`]); their points are left unassigned.
    let (fitted, figures) = match &refine_params {
        Some(p) if p.max_loose_rel.is_finite() => drop_loose(fitted, figures, &labels, &sensor, &counts, p),
        _ => (fitted, figures),
    };
    let ids: std::collections::HashSet<i32> = fitted.iter().map(|f| f.id).collect();
    for (f, fig) in fitted.iter().zip(figures) {
        let mut b = block_of(f.id, &f.fit, scene.origin);
        b.points = counts.get(&f.id).copied().unwrap_or(0);
        if let Some((fitness, rmse, _)) = fig {
            b.fitness = fitness;
            b.rmse = rmse;
        }
        plan.blocks.push(b);
    }
    plan.blocks.sort_by_key(|b| b.id);
    // Blocks are numbered 1, 2, … in the plan; the labels follow.
    let renumber: std::collections::HashMap<i32, i32> = plan.blocks.iter().enumerate().map(|(k, b)| (b.id as i32, k as i32 + 1)).collect();
    for (k, b) in plan.blocks.iter_mut().enumerate() {
        b.id = k as u32 + 1;
    }
    for l in labels.iter_mut() {
        *l = if ids.contains(l) { renumber.get(l).copied().unwrap_or(-1) } else { -1 };
    }
    cpu.plan = cpu_now() - c;
    Ok(Detection {
        plan,
        labels,
        segments: segments.len(),
        skipped,
        times: DetectTimes { segment: segment_time, models: models_time, pose: pose_time, refine: refine_time, plan: t.elapsed(), cpu },
        screen,
        refine_steps: steps.snapshot(),
    })
}
