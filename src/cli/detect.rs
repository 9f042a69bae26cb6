//! `blockscan detect FILES... --out plan.json`: the whole job — segmentation, pose and
//! type per block — with a progress bar per stage and a closing table.

use crate::pose::batch::default_cache_dir;
use super::sensor_arg;
use crate::cloud::parse_inputs;
use crate::cloud::{Cloud, Field, FieldValues, Scene, Sensor, write_ply};
use crate::pipeline::refine::RefineParams;
use crate::pipeline::{DetectOptions, Segmentation, Stage, detect};
use crate::plan::write_plan;
use crate::shipped::{ModelSource, Provenance, load_catalog};
use crate::segment::classical::RegionGrowing;
use anyhow::Result;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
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

/// Runs `blockscan detect`.
pub fn run(args: DetectArgs) -> Result<()> {
    let started = Instant::now();
    let inputs = parse_inputs(&args.files, args.sensor);
    let (scene, _) = Scene::read(&inputs)?;
    let read_s = started.elapsed().as_secs_f64();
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
        refine: if args.no_refine { None } else { Some(RefineParams::default()) },
        clustering: args.clustering,
        runs: usize::from(args.runs),
    };
    let bars = MultiProgress::new();
    let style = ProgressStyle::with_template("{prefix:>8} {bar:40} {percent:>3}%  {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar());
    let seg_bar = bars.add(ProgressBar::new(1000).with_style(style.clone()).with_prefix("segment"));
    let pose_bar = bars.add(ProgressBar::new(1000).with_style(style.clone()).with_prefix("pose"));
    let refine_bar = bars.add(ProgressBar::new(1000).with_style(style).with_prefix("refine"));
    let progress = |stage: Stage, f: f32| {
        let bar = match stage {
            Stage::Segment => &seg_bar,
            Stage::Pose => &pose_bar,
            Stage::Refine => &refine_bar,
        };
        bar.set_position((f.clamp(0.0, 1.0) * 1000.0) as u64);
    };
    let cancel = AtomicBool::new(false);
    let found = detect(&scene, &catalog, &catalog.path.display().to_string(), &options, &progress, &cancel)?;
    seg_bar.finish_and_clear();
    pose_bar.finish_and_clear();
    refine_bar.finish_and_clear();
    let csv = args.out.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if csv { crate::plan::write_plan_csv(&args.out, &found.plan)? } else { write_plan(&args.out, &found.plan)? }
    if let Some(path) = &args.labels {
        let mut cloud = Cloud::new(Sensor::Other);
        for c in &scene.clouds {
            cloud.points.extend_from_slice(&c.points);
        }
        cloud.fields.push(Field { name: "instance".into(), values: FieldValues::Int(found.labels.clone()) });
        write_ply(path, scene.origin, &cloud)?;
    }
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
        found.skipped.len(),
        args.out.display()
    );
    println!("{}", provenance.line());
    if let Some(screen) = &found.screen {
        println!("{}", screen.summary("--types or --all-types to choose"));
    }
    println!(
        "time: read {read_s:.2} s, segment {:.2} s, PPF models {:.2} s, pose + type {:.2} s, refine {:.2} s, total {:.2} s",
        found.times.segment.as_secs_f64(),
        found.times.models.as_secs_f64(),
        found.times.pose.as_secs_f64(),
        found.times.refine.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
