//! `blockscan bench`: speed measurements that print a table (never asserted in tests).

use crate::cloud::{Sensor, read_cloud};
use crate::eval::{EvalOptions, LabelledPoints, evaluate};
use crate::plan::{Block, Plan};
use crate::pose::simulate::{SensorSim, grid_region, simulate};
use crate::pose::PoseModel;
use anyhow::{Context, Result, bail};
use glam::DVec3;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `blockscan bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Which benchmark.
    #[command(subcommand)]
    pub command: BenchCommand,
}

/// The benchmarks.
#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// Time reading cloud files (whole decode into the scene representation).
    Read {
        /// Files to read.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Runs per file; the best is reported.
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Time synthetic scenes (stacking, measurement, writing) and measure density and
    /// noise back from the written files.
    Synth {
        /// Blocks per scene.
        #[arg(long, default_value_t = 50)]
        blocks: usize,
        /// Scenes timed one after the other (then the same number in parallel).
        #[arg(long, default_value_t = 3)]
        scenes: usize,
        /// Seed of the set.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Block catalog (TOML); `built-in`: the catalog built into blockscan.
        #[arg(long, default_value = crate::shipped::CATALOG_NAME)]
        catalog: PathBuf,
        /// Block types.
        #[arg(long, default_value = "TP4,TP8")]
        types: String,
        /// Placement.
        #[arg(long, value_enum, default_value_t = crate::synth::Placement::Random)]
        placement: crate::synth::Placement,
        /// Sensor profile TOML (default: the built-in profiles).
        #[arg(long)]
        profile: Option<PathBuf>,
        /// Keep the scenes in this folder (else a temporary one).
        #[arg(long)]
        keep: Option<PathBuf>,
        /// Print JSON instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// Time and accuracy of `fit` on a synthetic region: separated blocks at random
    /// rotations on a grid, seen by a simulated sensor (visibility + Gaussian noise), the
    /// truth labels as segments.
    Fit(FitBench),
    /// Time of segmentation and of the whole `detect` on a survey (optionally enlarged by
    /// copies laid side by side), per stage.
    Detect(super::bench_detect::DetectBench),
    /// Time of `compare` on two large plans with known changes (copies of a plan side by side).
    Compare(super::compare::CompareBench),
    /// Time of `supplement` on a synthetic armour with a patch of its top layer taken out.
    Supplement(super::supplement::SupplementBench),
}

/// Arguments of `blockscan bench fit`.
#[derive(clap::Args, Debug)]
pub struct FitBench {
    /// Block catalog (TOML); `built-in`: the catalog built into blockscan.
    #[arg(long, default_value = crate::shipped::CATALOG_NAME)]
    pub catalog: PathBuf,
    /// Candidate types (comma-separated); the region's blocks take them in turn.
    #[arg(long, value_delimiter = ',', default_value = "TP4,TP8")]
    pub types: Vec<String>,
    /// Blocks in the region.
    #[arg(long, default_value_t = 50)]
    pub blocks: usize,
    /// Sensor simulated: uav (from above, 15 mm noise) or mbes (oblique, 25 mm noise).
    #[arg(long, default_value = "uav", value_parser = super::sensor_arg)]
    pub sensor: Sensor,
    /// Surface samples per m² before visibility.
    #[arg(long)]
    pub density: Option<f64>,
    /// Noise σ (m); default by sensor.
    #[arg(long)]
    pub noise: Option<f64>,
    /// Seed of the region and of the fit.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Runs of the fit; the best wall time is reported.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// PPF model and voting settings.
    #[command(flatten)]
    pub ppf: super::fit::PpfArgs,
    /// Instead of the grid region: scenes of `blockscan synth` (PLY with `instance` and
    /// `sensor` fields; the truth plan `STEM.truth.json` beside each). Accuracy is reported
    /// per sensor over the blocks with at least `--min-visible` of their surface covered.
    #[arg(long = "scene")]
    pub scenes: Vec<PathBuf>,
    /// Share of a block's surface that must be covered by its points for the accuracy table.
    #[arg(long, default_value_t = 0.3)]
    pub min_visible: f64,
    /// List the blocks that are not strictly correct (scene runs).
    #[arg(long)]
    pub verbose: bool,
    /// Write the region's cloud (PLY with `instance` and `type` fields) and truth plan here.
    #[arg(long)]
    pub write: Option<PathBuf>,
}

#[derive(Serialize)]
struct ReadResult {
    path: String,
    format: String,
    points: usize,
    best_seconds: f64,
}

/// Runs `blockscan bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    match args.command {
        BenchCommand::Detect(a) => super::bench_detect::run(a),
        BenchCommand::Compare(a) => super::compare::bench(a),
        BenchCommand::Supplement(a) => super::supplement::run_bench(a),
        BenchCommand::Synth { blocks, scenes, seed, catalog, types, placement, profile, keep, json } => {
            super::bench_synth::run(super::bench_synth::Options { blocks, scenes, seed, catalog, types, placement, profile, keep, json })
        }
        BenchCommand::Read { files, repeat, json } => {
            let mut results = Vec::new();
            for path in &files {
                let mut best = f64::INFINITY;
                let mut points = 0;
                let mut format = String::new();
                for _ in 0..repeat.max(1) {
                    let t = Instant::now();
                    let (cloud, _) = read_cloud(path, None)?;
                    best = best.min(t.elapsed().as_secs_f64());
                    points = cloud.len();
                    format = cloud.format.name().to_string();
                }
                results.push(ReadResult { path: path.display().to_string(), format, points, best_seconds: best });
            }
            if json {
                println!("{}", serde_json::to_string(&serde_json::json!({ "results": results }))?);
            } else {
                println!("| file | format | points | best s | Mpts/s |");
                println!("|---|---|---:|---:|---:|");
                for r in &results {
                    println!("| {} | {} | {} | {:.4} | {:.1} |", r.path, r.format, r.points, r.best_seconds, r.points as f64 / r.best_seconds / 1e6);
                }
            }
            Ok(())
        }
        BenchCommand::Fit(b) if !b.scenes.is_empty() => bench_fit_scenes(&b),
        BenchCommand::Fit(b) => bench_fit(&b),
    }
}

/// `blockscan bench fit`.
fn bench_fit(b: &FitBench) -> Result<()> {
    use crate::pipeline::block_of;
    use crate::pose::batch::{FitOptions, Segment, fit_all, load_models};
    let catalog = crate::shipped::load_catalog(Some(&b.catalog))?;
    let mut types = Vec::new();
    for n in &b.types {
        types.push(catalog.get(n.trim()).with_context(|| format!("no block type {n:?} in {}", b.catalog.display()))?);
    }
    if types.is_empty() {
        bail!("no types");
    }
    let (density, noise, view) = match b.sensor {
        Sensor::Mbes => (b.density.unwrap_or(300.0), b.noise.unwrap_or(0.025), DVec3::new(0.4, 0.0, 1.0).normalize()),
        _ => (b.density.unwrap_or(400.0), b.noise.unwrap_or(0.015), DVec3::Z),
    };
    let spacing = types.iter().map(|t| t.diameter).fold(0.0, f64::max) + 0.2;
    let region = grid_region(&types, b.blocks, spacing, 0.3, b.seed);
    let t = Instant::now();
    let (points, labels) = simulate(&region, &SensorSim { density_per_m2: density, noise_m: noise, view }, b.seed)?;
    let sim_s = t.elapsed().as_secs_f64();
    // Survey-like coordinates: the scene origin far away, points relative to it.
    let origin = DVec3::new(-45_000.0, 120_000.0, 0.0);
    let mut truth = Plan::new(origin, b.catalog.display().to_string());
    for (i, p) in region.iter().enumerate() {
        truth.blocks.push(Block::new(i as u32 + 1, p.block.name.clone(), origin + p.position, p.rotation));
    }
    let ids: Vec<i32> = labels.iter().map(|&l| l + 1).collect();
    if let Some(dir) = &b.write {
        write_region(dir, &points, &ids, &region, &truth)?;
    }

    let model_params = b.ppf.model_params();
    let cache = tempfile::tempdir()?;
    let t = Instant::now();
    let models = load_models(&catalog, Some(&b.types), &model_params, cache.path())?;
    let build_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let _cached = load_models(&catalog, Some(&b.types), &model_params, cache.path())?;
    let cached_s = t.elapsed().as_secs_f64();
    let candidates: Vec<&PoseModel> = models.iter().collect();

    let mut segments: Vec<Segment> = (1..=region.len() as i32).map(|id| Segment { id, points: Vec::new(), sensor: b.sensor, normals: None }).collect();
    for (p, &id) in points.iter().zip(&ids) {
        if let Some(s) = segments.get_mut(id as usize - 1) {
            s.points.push(*p);
        }
    }
    let options = FitOptions { seed: b.seed, noise: Some(noise as f32), min_points: 30, model: model_params, references: b.ppf.references };
    let mut best_wall = f64::INFINITY;
    let mut best_cpu = f64::INFINITY;
    let mut result = None;
    for _ in 0..b.repeat.max(1) {
        let cpu0 = process_cpu_seconds();
        let t = Instant::now();
        let r = fit_all(&segments, &candidates, &options, false);
        best_wall = best_wall.min(t.elapsed().as_secs_f64());
        if let (Some(a), Some(z)) = (cpu0, process_cpu_seconds()) {
            best_cpu = best_cpu.min(z - a);
        }
        result = Some(r);
    }
    let Some((fits, times)) = result else { bail!("no run") };
    let mut plan = Plan::new(origin, b.catalog.display().to_string());
    let mut failed = 0;
    for (seg, f) in segments.iter().zip(&fits) {
        match f {
            Ok(f) => plan.blocks.push(block_of(seg.id, f, origin)),
            Err(_) => failed += 1,
        }
    }
    let lp = LabelledPoints { origin, points: &points, predicted: &ids, truth: Some(&ids) };
    let report = evaluate(&truth, &plan, &catalog, Some(&lp), &EvalOptions::default())?;

    let n = segments.len().max(1) as f64;
    let ms = |d: std::time::Duration| d.as_secs_f64() * 1000.0;
    println!("region: {} blocks ({}), {} points, sensor {} (density {density}/m², noise {:.0} mm), simulated in {sim_s:.2} s; {} threads", region.len(), b.types.join("+"), points.len(), b.sensor.name(), noise * 1000.0, rayon::current_num_threads());
    println!();
    println!("| stage | total s (summed over threads) | ms per segment |");
    println!("|---|---:|---:|");
    println!("| model build ({} types, once) | {build_s:.3} | - |", models.len());
    println!("| model load from cache | {cached_s:.3} | - |");
    for (name, d) in [("normals + index", times.normals), ("subsample + vote", times.vote), ("cluster", times.cluster), ("ICP", times.icp), ("scores", times.score)] {
        println!("| {name} | {:.3} | {:.2} |", d.as_secs_f64(), ms(d) / n);
    }
    println!("| **fit wall time** (best of {}) | **{best_wall:.3}** | {:.2} |", b.repeat.max(1), best_wall * 1000.0 / n);
    if best_cpu.is_finite() {
        println!(
            "| fit CPU time (process user+sys; / {} threads = {:.3} s if not contended) | {best_cpu:.3} | {:.2} |",
            rayon::current_num_threads(),
            best_cpu / rayon::current_num_threads() as f64,
            best_cpu * 1000.0 / n
        );
    }
    println!();
    println!("PPF: distance step {} × diameter, {} angle bins, {} references per segment and type", b.ppf.distance_step, b.ppf.angle_bins, b.ppf.references.unwrap_or(crate::pose::FitParams::default().max_references));
    println!("votes cast: {:.1} M ({:.2} M per segment); scene pairs {} (duplicates skipped {})", times.votes as f64 / 1e6, times.votes as f64 / 1e6 / n, times.pairs, times.duplicate_pairs);
    let pose = &report.pose;
    let pct = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{:.1} %", 100.0 * x));
    let med = |v: &Option<crate::eval::ErrorStats>| v.as_ref().map_or("-".to_string(), |s| format!("{:.1} / {:.1}", s.median, s.max));
    println!();
    println!("| sensor | blocks | fitted | correct (ADD-S < 0.1 H) | strictly correct | type accuracy | translation mm (median / max) | rotation ° (median / max) |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    println!(
        "| {} | {} | {} | {} | {} | {} | {} | {} |",
        b.sensor.name(),
        truth.blocks.len(),
        plan.blocks.len(),
        pct(pose.correct.recall),
        pct(pose.strictly_correct.recall),
        pct(pose.type_accuracy),
        med(&pose.translation_mm),
        med(&pose.rotation_deg)
    );
    if failed > 0 {
        println!("{failed} segment(s) failed to fit");
    }
    Ok(())
}

/// Writes the region's cloud (with `instance` and `type` fields) and its truth plan.
fn write_region(dir: &std::path::Path, points: &[glam::Vec3], ids: &[i32], region: &[crate::pose::simulate::Placed<'_>], truth: &Plan) -> Result<()> {
    use crate::cloud::{Cloud, Field, FieldValues, write_ply};
    std::fs::create_dir_all(dir)?;
    let origin = DVec3::from_array(truth.origin);
    let mut cloud = Cloud::new(Sensor::Uav);
    cloud.points = points.to_vec();
    cloud.recompute_bounds(origin);
    let type_index = |id: i32| -> i32 {
        let name = region.get(id as usize - 1).map(|p| p.block.name.as_str()).unwrap_or("");
        truth.blocks.iter().position(|b| b.type_name == name).map_or(-1, |i| i as i32)
    };
    cloud.fields.push(Field { name: "instance".into(), values: FieldValues::Int(ids.to_vec()) });
    cloud.fields.push(Field { name: "type".into(), values: FieldValues::Int(ids.iter().map(|&i| type_index(i)).collect()) });
    write_ply(&dir.join("region.ply"), origin, &cloud)?;
    crate::plan::write_plan(&dir.join("truth.json"), truth)?;
    Ok(())
}


/// Accuracy counters of one sensor over scenes.
#[derive(Default)]
struct SensorTally {
    blocks: usize,
    fitted: usize,
    correct: usize,
    strict: usize,
    type_ok: usize,
    translation_mm: Vec<f64>,
    rotation_deg: Vec<f64>,
}

/// `blockscan bench fit --scene ...`: fit synth scenes with their truth labels as segments.
fn bench_fit_scenes(b: &FitBench) -> Result<()> {
    use crate::pipeline::block_of;
    use crate::pose::batch::{FitOptions, Segment, fit_all, load_models};
    use crate::cloud::FieldValues;
    use kiddo::{ImmutableKdTree, SquaredEuclidean};
    use std::collections::BTreeMap;
    let catalog = crate::shipped::load_catalog(Some(&b.catalog))?;
    let model_params = b.ppf.model_params();
    let cache = tempfile::tempdir()?;
    let models = load_models(&catalog, Some(&b.types), &model_params, cache.path())?;
    let candidates: Vec<&PoseModel> = models.iter().collect();
    let options = FitOptions { seed: b.seed, noise: b.noise.map(|n| n as f32), min_points: 30, model: model_params, references: b.ppf.references };
    let mut tallies: BTreeMap<&'static str, SensorTally> = BTreeMap::new();
    let mut all_times = crate::pose::StageTimes::default();
    for path in &b.scenes {
        let (cloud, origin) = read_cloud(path, None)?;
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("scene");
        let truth_path = path.with_file_name(format!("{stem}.truth.json"));
        let truth = crate::plan::read_plan(&truth_path)?;
        let ids = crate::cloud::instance_ids(&cloud, path, "instance")?;
        let sensors: Vec<i32> = match cloud.field("sensor").map(|f| &f.values) {
            Some(FieldValues::Int(v)) => v.clone(),
            _ => vec![cloud.sensor.code(); cloud.len()],
        };
        let mut by_id: BTreeMap<i32, (Vec<glam::Vec3>, [usize; 3])> = BTreeMap::new();
        for ((p, &id), &s) in cloud.points.iter().zip(&ids).zip(&sensors) {
            if id >= 0 {
                let e = by_id.entry(id).or_default();
                e.0.push(*p);
                if let Some(c) = e.1.get_mut(s.clamp(0, 2) as usize) {
                    *c += 1;
                }
            }
        }
        let segments: Vec<Segment> = by_id
            .into_iter()
            .map(|(id, (points, c))| {
                let k = (0..3).max_by_key(|&k| (c[k], std::cmp::Reverse(k))).unwrap_or(0);
                Segment { id, points, sensor: Sensor::from_code(k as i32).unwrap_or(Sensor::Other), normals: None }
            })
            .collect();
        let t = Instant::now();
        let (fits, times) = fit_all(&segments, &candidates, &options, false);
        let wall = t.elapsed().as_secs_f64();
        all_times += times;
        let mut plan = Plan::new(origin, b.catalog.display().to_string());
        for (seg, f) in segments.iter().zip(&fits) {
            if let Ok(f) = f {
                plan.blocks.push(block_of(seg.id, f, origin));
            }
        }
        let lp = LabelledPoints { origin, points: &cloud.points, predicted: &ids, truth: Some(&ids) };
        let report = evaluate(&truth, &plan, &catalog, Some(&lp), &EvalOptions::default())?;
        let pairs: BTreeMap<u32, &crate::eval::PairErrors> = report.pose.pairs.iter().map(|p| (p.truth_id, p)).collect();
        // Surface coverage of each truth block by its own points.
        for tb in &truth.blocks {
            let Some(seg) = segments.iter().find(|s| s.id == tb.id as i32) else { continue };
            let Some(bt) = catalog.get(&tb.type_name) else { continue };
            let entries: Vec<[f32; 3]> = seg.points.iter().map(|p| p.to_array()).collect();
            let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(&entries) else { continue };
            let r = tb.rotation_matrix();
            let x = tb.position_vec() - origin;
            let stride = bt.samples.len().div_ceil(1024).max(1);
            let (mut n, mut hit) = (0usize, 0usize);
            for (sp, _) in bt.samples.iter().step_by(stride) {
                let w = (r * sp.as_dvec3() + x).as_vec3();
                let nn = tree.query(&w.to_array()).nearest_one::<SquaredEuclidean<f32>>().execute();
                n += 1;
                hit += usize::from(nn.distance <= 0.06 * 0.06);
            }
            let coverage = hit as f64 / n.max(1) as f64;
            let all = match seg.sensor {
                Sensor::Uav => "uav, all blocks",
                Sensor::Mbes => "mbes, all blocks",
                Sensor::Other => "other, all blocks",
            };
            let rows: &[&'static str] = if coverage >= b.min_visible { &[seg.sensor.name(), all] } else { &[all] };
            if b.verbose && pairs.get(&tb.id).is_none_or(|p| !p.strictly_correct) {
                match pairs.get(&tb.id) {
                    Some(p) => println!(
                        "  block {} {} ({} pts, coverage {:.0} %): fitted {} translation {:.0} mm rotation {:.1}° correct {}",
                        tb.id, tb.type_name, seg.points.len(), coverage * 100.0, p.predicted_type, p.translation_m * 1000.0, p.rotation_deg, p.correct
                    ),
                    None => println!("  block {} {} ({} pts, coverage {:.0} %): not fitted", tb.id, tb.type_name, seg.points.len(), coverage * 100.0),
                }
            }
            for &row in rows {
                let tally = tallies.entry(row).or_default();
                tally.blocks += 1;
                if let Some(p) = pairs.get(&tb.id) {
                    tally.fitted += 1;
                    tally.correct += usize::from(p.correct);
                    tally.strict += usize::from(p.strictly_correct);
                    tally.type_ok += usize::from(p.type_correct);
                    tally.translation_mm.push(p.translation_m * 1000.0);
                    tally.rotation_deg.push(p.rotation_deg);
                }
            }
        }
        println!("{}: {} points, {} segments, fit in {wall:.2} s (wall, {} threads)", path.display(), cloud.len(), segments.len(), rayon::current_num_threads());
    }
    println!();
    println!("candidates {}; PPF distance step {} × diameter, {} angle bins; blocks with ≥ {:.0} % of the surface covered by their points", b.types.join(","), b.ppf.distance_step, b.ppf.angle_bins, b.min_visible * 100.0);
    println!();
    println!("| sensor | blocks | fitted | correct (ADD-S < 0.1 H) | strictly correct | type accuracy | translation mm median | rotation ° median |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    let median = |v: &mut Vec<f64>| -> String {
        if v.is_empty() {
            return "-".into();
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let m = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
        format!("{m:.1}")
    };
    for (name, t) in tallies.iter_mut() {
        let pct = |k: usize, n: usize| if n > 0 { format!("{:.1} %", 100.0 * k as f64 / n as f64) } else { "-".into() };
        let tm = median(&mut t.translation_mm);
        let rd = median(&mut t.rotation_deg);
        println!("| {name} | {} | {} | {} | {} | {} | {tm} | {rd} |", t.blocks, t.fitted, pct(t.correct, t.blocks), pct(t.strict, t.blocks), pct(t.type_ok, t.fitted), );
    }
    println!();
    let ms = |d: std::time::Duration| d.as_secs_f64();
    println!("stage totals (s, summed over threads): normals {:.2}, vote {:.2}, cluster {:.3}, ICP {:.2}, scores {:.2}; {:.1} M votes", ms(all_times.normals), ms(all_times.vote), ms(all_times.cluster), ms(all_times.icp), ms(all_times.score), all_times.votes as f64 / 1e6);
    Ok(())
}

/// CPU time (user + system) of this process so far, from /proc (Linux); `None` elsewhere.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which may contain spaces) start after the last ')'.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the line, i.e. 12 and 13 after the name.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    // Clock ticks are 100 per second on Linux.
    Some((utime + stime) / 100.0)
}
