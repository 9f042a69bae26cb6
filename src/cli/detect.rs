//! `blockscan detect FILES... --out plan.json`: the whole job — segmentation, pose and
//! type per block — with a progress bar per stage and a closing table.

use crate::pose::batch::default_cache_dir;
use super::sensor_arg;
use crate::cloud::parse_inputs;
use crate::cloud::{Cloud, Field, FieldValues, Scene, Sensor, write_ply};
use crate::pipeline::refine::RefineParams;
use crate::pipeline::journal::{SurveyRun, detect_survey, journal_path, write_share};
use crate::pipeline::tiles::{TileChoice, TileProgress};
use crate::pipeline::{DetectOptions, DetectTimes, Segmentation};
use crate::plan::write_plan;
use crate::shipped::{ModelSource, Provenance, load_catalog};
use crate::segment::classical::RegionGrowing;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `blockscan detect`.
#[derive(clap::Args, Debug)]
pub struct DetectArgs {
    /// Survey clouds (PLY, LAS/LAZ, XYZ); `uav:PATH` / `mbes:PATH` set a file's sensor.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Sensor of every file (else from the prefix, the `sensor` field or the file name).
    #[arg(long, value_parser = sensor_arg)]
    pub sensor: Option<Sensor>,
    /// Block catalog (TOML); default: the catalog built into blockscan.
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// Candidate types, comma-separated (default: the catalog's types found on the largest
    /// segments, see `--all-types`).
    #[arg(long, value_delimiter = ',')]
    pub types: Option<Vec<String>>,
    /// Without `--types`: every catalog type a candidate for every block, no screening
    /// (slower, and partly seen blocks are more often given a wrong type).
    #[arg(long, conflicts_with = "types")]
    pub all_types: bool,
    /// The plan to write (JSON; `.csv` writes the CSV form).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the labelled cloud: input points with `instance` = plan block id (−1 none).
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Segmentation model folder (`train`'s output); default: the network built into
    /// blockscan. A model that cannot be loaded is an error.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Use the classical baseline (region growing on normals) instead of the network.
    #[arg(long, conflicts_with = "model")]
    pub classical: bool,
    /// Take the segments from the inputs' own per-point instance field of this name
    /// instead (ids below 0: not block points): a segmentation made by hand, or a `synth`
    /// scene's truth labels (`instance`), for the ceiling of pose and refinement.
    #[arg(long, value_name = "FIELD", conflicts_with_all = ["model", "classical"])]
    pub segments_from: Option<String>,
    /// Form the network's instances this way instead of the model's own (its
    /// `config.json`): `offset` voting, `regions` merged by their votes, or FPCC's
    /// `embedding` clustering. For comparisons.
    #[arg(long, value_enum, conflicts_with_all = ["classical", "segments_from"])]
    pub clustering: Option<crate::segment::Clustering>,
    /// Keep the segmentation's labels: skip the fit-driven refinement (re-assigning points
    /// by the fitted blocks, dropping duplicates, fitting leftovers). For comparisons.
    #[arg(long)]
    pub no_refine: bool,
    /// Keep the MBES survey lines where they were measured: skip moving each line (found from
    /// the soundings' beams) onto its neighbours and the UAV cloud before detection.
    #[arg(long)]
    pub no_swath_alignment: bool,
    /// Keep the MBES soundings where they were measured: skip moving each onto the surface
    /// its neighbours show (which takes out most of the range noise) before detection.
    #[arg(long)]
    pub no_smoothing: bool,
    /// Judge fitted blocks by the hand rules (free space, points inside, flatness, the
    /// network's block call) instead of the learned verifier.
    #[arg(long)]
    pub hand_rules: bool,
    /// How many of its type's best poses each segment's fit offers beside its own (the
    /// first is usually its own again); refinement picks the one the survey around supports
    /// best (0: the fit's own only).
    #[arg(long, default_value_t = crate::pipeline::refine::SEGMENT_ALTERNATIVES)]
    pub segment_alternatives: usize,
    /// PPF model cache folder (default: the user cache).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run pose and refinement this many times with different seeds and keep the blocks
    /// most runs agree on (or that one run gives many points): fewer wrong and more found
    /// blocks on partial (MBES) views. The later runs take over the first run's well-seen
    /// blocks and work on the rest, so each costs about half a run.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=9))]
    pub runs: u16,
    /// Side of the square tiles the survey is detected in, overlap included (m; `0`: the
    /// whole survey as one tile). Default: 20 diameters of the largest candidate type. Each
    /// tile keeps the blocks whose centre lies in its core; tiles run in parallel.
    #[arg(long, value_name = "M")]
    pub tile_size: Option<f32>,
    /// Overlap of neighbouring tiles (m). Default: 3 diameters of the largest candidate type.
    #[arg(long, value_name = "M")]
    pub tile_overlap: Option<f32>,
    /// Deal the tiles into N shares and detect only share `--tile K`: writes a share plan
    /// (a plan with its tiles) that `blockscan merge` joins with the other shares.
    #[arg(long, value_name = "N", requires = "tile", value_parser = clap::value_parser!(u32).range(1..))]
    pub tiles_of: Option<u32>,
    /// The share to detect (0 to N−1) of `--tiles-of N`.
    #[arg(long, value_name = "K", requires = "tiles_of")]
    pub tile: Option<u32>,
    /// Go on from the tile journal beside `--out` (`OUT.tiles.jsonl`, written as each tile
    /// finishes): tiles it holds are not detected again. Same inputs and options required.
    #[arg(long)]
    pub resume: bool,
    /// Tiles detected at once (`0`: one per core). Fewer hold less working memory.
    #[arg(long, default_value_t = 0)]
    pub parallel_tiles: usize,
}

/// The segmentation asked for: `--segments-from FIELD`, `--classical`, `--model DIR`, or
/// the built-in network.
fn segmentation(args: &DetectArgs) -> Segmentation {
    if let Some(field) = &args.segments_from {
        return Segmentation::Field(field.clone());
    }
    if args.classical {
        return Segmentation::Classical(RegionGrowing::default());
    }
    Segmentation::Network(ModelSource::from_option(args.model.as_deref()))
}

/// What the closing table reports.
struct Found<'a> {
    plan: &'a crate::plan::Plan,
    segments: usize,
    skipped: usize,
    screen: Option<&'a crate::pipeline::screen::TypeScreen>,
    times: DetectTimes,
}

/// A duration for people: seconds, minutes or hours.
fn human(s: f64) -> String {
    if s < 90.0 {
        format!("{s:.0} s")
    } else if s < 5400.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// Runs `blockscan detect`.
pub fn run(args: DetectArgs) -> Result<()> {
    let started = Instant::now();
    let inputs = parse_inputs(&args.files, args.sensor);
    let (mut scene, _) = Scene::read(&inputs)?;
    // The labelled cloud holds the points as they were read, whatever alignment moves.
    let as_read: Vec<Vec<glam::Vec3>> = if args.labels.is_some() { scene.clouds.iter().map(|c| c.points.clone()).collect() } else { Vec::new() };
    let read_s = started.elapsed().as_secs_f64();
    let conditioning = crate::pipeline::Conditioning { align_swaths: !args.no_swath_alignment, smooth_soundings: !args.no_smoothing };
    for (step, line) in crate::pipeline::condition_survey(&mut scene, conditioning) {
        let off = match step {
            crate::pipeline::ConditioningStep::SwathAlignment => "--no-swath-alignment to keep the lines as measured",
            crate::pipeline::ConditioningStep::Smoothing => "--no-smoothing to keep the soundings as measured",
        };
        eprintln!("{line} ({off})");
    }
    let condition_s = started.elapsed().as_secs_f64() - read_s;
    let catalog = load_catalog(args.catalog.as_deref())?;
    let segmentation = segmentation(&args);
    let provenance = Provenance::of(&catalog, match &segmentation {
        Segmentation::Network(m) => Some(m),
        _ => None,
    })?;
    let options = DetectOptions {
        segmentation,
        types: args.types.clone(),
        screen_types: !args.all_types,
        model_cache: args.cache.clone().unwrap_or_else(default_cache_dir),
        seed: args.seed,
        min_points: 50,
        refine: if args.no_refine { None } else { Some(RefineParams { verify: !args.hand_rules, segment_alternatives: args.segment_alternatives, ..RefineParams::default() }) },
        clustering: args.clustering,
        runs: usize::from(args.runs),
    };
    let tiling = crate::pipeline::tiles::Tiling::for_types(&catalog, options.types.as_deref());
    let tiling = crate::pipeline::tiles::Tiling { size_m: args.tile_size.unwrap_or(tiling.size_m), overlap_m: args.tile_overlap.unwrap_or(tiling.overlap_m) };
    let choice = match (args.tiles_of, args.tile) {
        (Some(n), Some(k)) if k < n => TileChoice::Share { shares: n as usize, share: k as usize },
        (Some(n), Some(k)) => anyhow::bail!("--tile {k} is not a share of --tiles-of {n} (0 to {})", n - 1),
        _ => TileChoice::All,
    };
    let share = choice != TileChoice::All;
    let csv = args.out.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if share && csv {
        anyhow::bail!("{}: a share is written as a JSON plan (with its tiles, for `blockscan merge`)", args.out.display());
    }
    if share && args.labels.is_some() {
        anyhow::bail!("--labels needs every tile: run without --tiles-of to write them");
    }
    let bar = ProgressBar::new(1).with_style(ProgressStyle::with_template("{prefix:>8} {bar:40} {pos}/{len} tiles  {msg}  {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar())).with_prefix("detect");
    // Where stderr is no terminal (a batch job's log), a line per tile instead of the bar.
    let lines = !std::io::stderr().is_terminal();
    let progress = |p: TileProgress| {
        let left = p.left.map_or(String::new(), |l| format!(", about {} left", human(l.as_secs_f64())));
        if lines {
            eprintln!("detect: {}/{} tiles, {} blocks, {} elapsed{left}", p.done, p.total, p.blocks, human(p.elapsed.as_secs_f64()));
        }
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
        bar.set_message(format!("{} blocks{left}", p.blocks));
    };
    let cancel = crate::interrupt::install();
    let run = SurveyRun { tiling, choice: choice.clone(), journal: Some(journal_path(&args.out)), resume: args.resume, labels: args.labels.is_some(), parallel_tiles: args.parallel_tiles, progress: &progress };
    let done = detect_survey(&scene, &catalog, &catalog.path.display().to_string(), &options, run, cancel);
    bar.finish_and_clear();
    let done = done?;
    let tiled = &done.detection;
    if share {
        write_share(&args.out, &tiled.plan, &done.header, &tiled.results)?;
    } else if csv {
        crate::plan::write_plan_csv(&args.out, &tiled.plan)?
    } else {
        write_plan(&args.out, &tiled.plan)?
    }
    if let (Some(path), Some(labels)) = (&args.labels, &tiled.labels) {
        let mut cloud = Cloud::new(Sensor::Other);
        for points in &as_read {
            cloud.points.extend_from_slice(points);
        }
        cloud.fields.push(Field { name: "instance".into(), values: FieldValues::Int(labels.clone()) });
        write_ply(path, scene.origin, &cloud)?;
    }
    let found = Found { plan: &tiled.plan, segments: tiled.results.iter().map(|r| r.segments).sum(), skipped: tiled.results.iter().map(|r| r.skipped.len()).sum(), screen: tiled.screen.as_ref(), times: tiled.times };
    // Closing table: blocks per type with their median fitness, and time per stage.
    let mut by_type: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for b in &found.plan.blocks {
        by_type.entry(b.type_name.as_str()).or_default().push(b.fitness);
    }
    println!("| type | blocks | median fitness |");
    println!("|---|---:|---:|");
    for (t, mut f) in by_type {
        f.sort_by(f64::total_cmp);
        println!("| {t} | {} | {:.3} |", f.len(), f[f.len() / 2]);
    }
    println!(
        "\n{} points → {} segments → {} blocks ({} skipped) → {}",
        scene.len(),
        found.segments,
        found.plan.blocks.len(),
        found.skipped,
        args.out.display()
    );
    let ran = tiled.results.len() - done.resumed;
    match (&done.journal, share) {
        (Some(j), true) => println!("share {} of {}: {} of {} tiles ({ran} detected, {} from the journal {}); join the shares with `blockscan merge`", args.tile.unwrap_or(0), args.tiles_of.unwrap_or(1), tiled.results.len(), tiled.tiles, done.resumed, j.display()),
        (Some(j), false) => println!("{} tiles ({ran} detected, {} from the journal); journal {}", tiled.tiles, done.resumed, j.display()),
        (None, _) => {}
    }
    println!("{}", provenance.line());
    if let Some(screen) = found.screen {
        println!("{}", screen.summary("--types or --all-types to choose"));
    }
    println!(
        "time: read {read_s:.2} s, survey conditioned {condition_s:.2} s, segment {:.2} s, PPF models {:.2} s, pose + type {:.2} s, refine {:.2} s{}, total {:.2} s",
        found.times.segment.as_secs_f64(),
        found.times.models.as_secs_f64(),
        found.times.pose.as_secs_f64(),
        found.times.refine.as_secs_f64(),
        if ran > 1 { format!(" (stages summed over the {ran} tiles detected)") } else { String::new() },
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

