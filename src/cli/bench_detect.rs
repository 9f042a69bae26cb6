//! `blockscan bench detect`: time of segmentation alone and of the whole `detect` on a
//! survey, optionally enlarged by laying copies of it side by side (a 1M-point survey
//! from a 125k-point scene), printed as a table.

use crate::cloud::{FieldValues, Input, Scene};
use crate::pipeline::refine::RefineParams;
use crate::pipeline::tiles::{TileChoice, TiledRun, detect_tiled};
use crate::pipeline::{DetectOptions, Segmentation};
use crate::segment::classical::RegionGrowing;
use anyhow::{Result, bail};
use glam::Vec3;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Arguments of `blockscan bench detect`.
#[derive(clap::Args, Debug)]
pub struct DetectBench {
    /// Survey clouds (e.g. a `blockscan synth` scene).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Copies of the survey laid side by side along x (1 = as read).
    #[arg(long, default_value_t = 1)]
    pub copies: usize,
    /// Segmentation model folder (default: the network built into blockscan).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Segment with the classical baseline (region growing) instead of the network.
    #[arg(long, conflicts_with = "model")]
    pub classical: bool,
    /// Block catalog (TOML); `built-in`: the catalog built into blockscan.
    #[arg(long, default_value = crate::shipped::CATALOG_NAME)]
    pub catalog: PathBuf,
    /// Candidate types.
    #[arg(long, value_delimiter = ',', default_value = "TP4,TP8")]
    pub types: Vec<String>,
    /// Time segmentation only (no pose, no refinement).
    #[arg(long)]
    pub segment_only: bool,
    /// PPF model cache folder (default: the user cache).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Keep only this many points, a strip across the breakwater at the low-x end (at the
    /// survey's own density): a region of an exact size.
    #[arg(long)]
    pub region: Option<usize>,
    /// Seeded runs of pose and refinement (`detect --runs`).
    #[arg(long, default_value_t = 1)]
    pub runs: usize,
    /// Side of the tiles (m, overlap included; `0`: the whole survey as one tile, as
    /// `pipeline::detect` runs it). Default: `detect`'s.
    #[arg(long, value_name = "M")]
    pub tile_size: Option<f32>,
    /// Tiles detected at once (`0`: one per core). With 1, each stage's CPU time is its own.
    #[arg(long, default_value_t = 0)]
    pub parallel_tiles: usize,
}

/// The values where `keep` is set.
fn kept<T>(values: Vec<T>, keep: &[bool]) -> Vec<T> {
    values.into_iter().zip(keep).filter(|(_, k)| **k).map(|(v, _)| v).collect()
}

/// The `n` points of lowest x (every cloud, fields kept), the rest dropped.
fn region(scene: Scene, n: usize) -> Scene {
    let mut xs: Vec<f32> = scene.clouds.iter().flat_map(|c| c.points.iter().map(|p| p.x)).collect();
    if n == 0 || n >= xs.len() {
        return scene;
    }
    xs.sort_by(f32::total_cmp);
    // Ties at the cut are broken by reading order, so exactly n points stay.
    let cut = xs[n - 1];
    let mut below = xs.iter().filter(|&&x| x < cut).count();
    let mut out = scene.clone();
    for c in &mut out.clouds {
        let keep: Vec<bool> = c
            .points
            .iter()
            .map(|p| {
                if p.x < cut {
                    true
                } else if p.x == cut && below < n {
                    below += 1;
                    true
                } else {
                    false
                }
            })
            .collect();
        c.points = kept(std::mem::take(&mut c.points), &keep);
        c.normals = c.normals.take().map(|v| kept(v, &keep));
        c.colors = c.colors.take().map(|v| kept(v, &keep));
        for f in &mut c.fields {
            f.values = match std::mem::replace(&mut f.values, FieldValues::Int(Vec::new())) {
                FieldValues::Int(v) => FieldValues::Int(kept(v, &keep)),
                FieldValues::Float(v) => FieldValues::Float(kept(v, &keep)),
                FieldValues::Double(v) => FieldValues::Double(kept(v, &keep)),
            };
        }
    }
    out
}

/// The survey laid out `copies` times along x, a gap of 1 m between copies.
fn enlarged(scene: Scene, copies: usize) -> Scene {
    if copies <= 1 {
        return scene;
    }
    let (mut lo, mut hi) = (f32::MAX, f32::MIN);
    for c in &scene.clouds {
        for p in &c.points {
            lo = lo.min(p.x);
            hi = hi.max(p.x);
        }
    }
    let width = (hi - lo).max(0.0) + 1.0;
    let mut out = scene.clone();
    for c in &mut out.clouds {
        let original = c.points.clone();
        let fields = c.fields.clone();
        for k in 1..copies {
            let dx = Vec3::new(k as f32 * width, 0.0, 0.0);
            c.points.extend(original.iter().map(|p| *p + dx));
        }
        c.normals = None;
        c.colors = None;
        for (f, orig) in c.fields.iter_mut().zip(&fields) {
            for _ in 1..copies {
                match (&mut f.values, &orig.values) {
                    (FieldValues::Int(v), FieldValues::Int(o)) => v.extend_from_slice(o),
                    (FieldValues::Float(v), FieldValues::Float(o)) => v.extend_from_slice(o),
                    (FieldValues::Double(v), FieldValues::Double(o)) => v.extend_from_slice(o),
                    _ => {}
                }
            }
        }
    }
    out
}

/// The cells of a table row: wall seconds, CPU seconds, CPU / wall, points per second of
/// wall time (`n` points).
fn row(wall_s: f64, cpu_s: f64, n: usize) -> String {
    let ratio = if wall_s > 0.0 { format!("{:.2}", cpu_s / wall_s) } else { "–".into() };
    let rate = if wall_s > 0.0 { format!("{:.0}", n as f64 / wall_s) } else { "–".into() };
    format!("{wall_s:.2} | {cpu_s:.2} | {ratio} | {rate}")
}

/// Runs `blockscan bench detect`.
pub fn run(args: DetectBench) -> Result<()> {
    let inputs: Vec<Input> = args.files.iter().map(|p| Input { path: p.clone(), sensor: None }).collect();
    let (scene, _) = Scene::read(&inputs)?;
    let scene = enlarged(scene, args.copies);
    let scene = match args.region {
        Some(n) => region(scene, n),
        None => scene,
    };
    let points: Vec<Vec3> = scene.clouds.iter().flat_map(|c| c.points.iter().copied()).collect();
    if points.is_empty() {
        bail!("no points");
    }
    let cancel = AtomicBool::new(false);
    println!("| survey | points | stage | wall s | CPU s | CPU / wall | points / s |");
    println!("|---|---:|---|---:|---:|---:|---:|");
    let name = format!("{} × {}", args.files.first().and_then(|f| f.file_name()).map(|n| n.to_string_lossy().to_string()).unwrap_or_default(), args.copies);
    if args.segment_only {
        #[cfg(feature = "learn")]
        {
            let mut sensor = Vec::with_capacity(points.len());
            for c in &scene.clouds {
                let per_point = c.field("sensor");
                sensor.extend((0..c.points.len()).map(|i| per_point.and_then(|f| f.values.get_f64(i)).map(|v| v as i32).unwrap_or(c.sensor.code())));
            }
            let segmenter = crate::shipped::ModelSource::from_option(args.model.as_deref()).load()?;
            let t = Instant::now();
            let s = segmenter.segment(&points, &sensor, 1, &|_| {}, &cancel)?;
            println!("| {name} | {} | segmentation ({} tiles, {} instances) | {:.2} | | | |", points.len(), s.tiles, s.instances, t.elapsed().as_secs_f64());
            return Ok(());
        }
        #[cfg(not(feature = "learn"))]
        bail!("this build has no network (feature `learn`)");
    }
    let catalog = crate::shipped::load_catalog(Some(&args.catalog))?;
    let segmentation = if args.classical { Segmentation::Classical(RegionGrowing::default()) } else { Segmentation::Network(crate::shipped::ModelSource::from_option(args.model.as_deref())) };
    let options = DetectOptions {
        segmentation,
        types: Some(args.types.clone()),
        screen_types: false,
        model_cache: args.cache.clone().unwrap_or_else(crate::pose::batch::default_cache_dir),
        seed: 1,
        min_points: 50,
        refine: Some(RefineParams::default()),
        clustering: None,
        runs: args.runs,
    };
    let tiling = crate::pipeline::tiles::Tiling::for_types(&catalog, options.types.as_deref());
    let tiling = crate::pipeline::tiles::Tiling { size_m: args.tile_size.unwrap_or(tiling.size_m), ..tiling };
    let clocks = crate::clock::CpuReading::now();
    let t = Instant::now();
    // As `detect` does before its stages: MBES lines aligned, soundings smoothed.
    let mut scene = scene;
    let conditioned = crate::pipeline::condition_survey(&mut scene, crate::pipeline::Conditioning::default());
    let condition_s = t.elapsed().as_secs_f64();
    let condition_cpu = clocks.zip(crate::clock::CpuReading::now()).map(|(a, b)| b.since(&a).process_s);
    let run = TiledRun { tiling, choice: TileChoice::All, finished: Vec::new(), on_tile: &|_| Ok(()), progress: &|_| {}, labels: false, parallel_tiles: args.parallel_tiles };
    let d = detect_tiled(&scene, &catalog, &args.catalog.display().to_string(), &options, run, &cancel)?;
    let total = t.elapsed().as_secs_f64();
    let cpu = clocks.zip(crate::clock::CpuReading::now()).map(|(a, b)| b.since(&a));
    let n = points.len();
    let segments: usize = d.results.iter().map(|r| r.segments).sum();
    let at_once = if args.parallel_tiles == 0 { rayon::current_num_threads() } else { args.parallel_tiles }.min(d.tiles);
    // Tiles run at once overlap in time, and each stage's CPU reading then holds the
    // others' work too: only the totals are exact.
    let exact = at_once <= 1;
    let stage = |wall: f64, cpu_s: f64| if exact { row(wall, cpu_s, n) } else { format!("{wall:.2} | | | ") };
    if !conditioned.is_empty() {
        let steps: Vec<&str> = conditioned.iter().map(|(step, _)| match step {
            crate::pipeline::ConditioningStep::SwathAlignment => "swath alignment",
            crate::pipeline::ConditioningStep::Smoothing => "smoothing",
        }).collect();
        let cells = match condition_cpu {
            Some(c) => row(condition_s, c, n),
            None => format!("{condition_s:.2} | | | "),
        };
        println!("| {name} | {n} | survey conditioned ({}) | {cells} |", steps.join(", "));
    }
    println!("| {name} | {n} | segmentation | {} |", stage(d.times.segment.as_secs_f64(), d.times.cpu.segment));
    println!("| {name} | {n} | PPF models | {} |", stage(d.times.models.as_secs_f64(), d.times.cpu.models));
    println!("| {name} | {n} | pose + type ({segments} segments; survey normals) | {} |", stage(d.times.pose.as_secs_f64(), d.times.cpu.pose));
    println!("| {name} | {n} | refinement ({} blocks) | {} |", d.plan.blocks.len(), stage(d.times.refine.as_secs_f64(), d.times.cpu.refine));
    for s in &d.refine_steps {
        println!("| {name} | {n} | · {} (×{}) | {} |", s.step, s.calls, stage(s.wall.as_secs_f64(), s.cpu_s));
    }
    println!("| {name} | {n} | plan figures, loose blocks, labels | {} |", stage(d.times.plan.as_secs_f64(), d.times.cpu.plan));
    match cpu {
        Some(u) => println!("| {name} | {n} | **detect, total** | {} |", row(total, u.process_s, n)),
        None => println!("| {name} | {n} | **detect, total** | {total:.2} | | | {:.0} |", n as f64 / total.max(1e-9)),
    }
    println!("\n{} tile(s) of {:.1} m (overlap {:.1} m), {at_once} at once; {} threads{}", d.tiles, tiling.size_m, tiling.overlap_m, rayon::current_num_threads(), if exact { "" } else { "; stage times are summed over the tiles" });
    if let Some(u) = cpu {
        // Wall times of two runs compare only where both had the machine to themselves.
        println!("machine time the host took (steal) / other processes used: {:.1} % / {:.1} %", 100.0 * u.steal, 100.0 * u.others);
    }
    Ok(())
}
