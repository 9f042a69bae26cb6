//! `blockscan eval --truth T.json --plan P.json`: compare a plan with a truth plan —
//! segmentation, detection, pose errors, type accuracy and fit (see [`crate::eval`]).

use crate::cloud::{instance_ids, read_cloud};
use crate::eval::{self, EvalOptions, ErrorStats, LabelledPoints, Report};
use crate::plan::{Plan, read_plan, read_plan_csv};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// Points of the two label clouds may differ by this much (m) and still count as the same.
const SAME_POINT_M: f64 = 1e-3;

/// Arguments of `blockscan eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The truth plan (blockscan-plan/1 JSON, or plan CSV).
    #[arg(long)]
    pub truth: PathBuf,
    /// The plan to evaluate (JSON or CSV).
    #[arg(long)]
    pub plan: PathBuf,
    /// Block catalog (default: the truth plan's `catalog`, relative to the truth file's
    /// folder; else the catalog built into blockscan).
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// Labelled cloud of the evaluated plan (a per-point instance id = block id, -1 none).
    /// Its `truth_instance` field, when present, gives the truth labels.
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Labelled cloud of the truth plan: the same points in the same order, its instance
    /// field holding truth block ids.
    #[arg(long, requires = "labels")]
    pub truth_labels: Option<PathBuf>,
    /// Name of the instance field in the labelled clouds.
    #[arg(long, default_value = "instance")]
    pub field: String,
    /// Matching distance of the fit's matching rate (m).
    #[arg(long, default_value_t = eval::DEFAULT_FIT_TOLERANCE_M)]
    pub fit_tolerance: f64,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Reads a plan, JSON or (by extension `.csv`) CSV.
fn load_plan(path: &Path) -> Result<Plan> {
    let csv = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    Ok(if csv { read_plan_csv(path)? } else { read_plan(path)? })
}

/// The catalog to use: `--catalog`, else the truth plan's `catalog` (relative to the truth
/// file's folder; or to the working directory when only that exists), else the built-in one.
pub fn catalog_path(given: Option<&Path>, truth_file: &Path, truth: &Plan) -> PathBuf {
    if let Some(p) = given {
        return p.to_path_buf();
    }
    if !truth.catalog.trim().is_empty() {
        let p = PathBuf::from(truth.catalog.trim());
        if crate::shipped::is_builtin_catalog(&p) {
            return p;
        }
        if p.is_absolute() {
            return p;
        }
        let beside = truth_file.parent().unwrap_or(Path::new("")).join(&p);
        // A path written relative to the working directory of the tool that made the plan.
        return if !beside.is_file() && p.is_file() { p } else { beside };
    }
    PathBuf::from(crate::shipped::CATALOG_NAME)
}

/// What the labelled clouds hold.
struct LoadedLabels {
    origin: glam::DVec3,
    points: Vec<glam::Vec3>,
    predicted: Vec<i32>,
    truth: Option<Vec<i32>>,
}

/// Reads the labelled clouds: predicted ids from `labels`, truth ids from `--truth-labels`
/// or from the `truth_instance` field of `labels` when present.
fn load_labels(args: &EvalArgs, labels: &Path) -> Result<LoadedLabels> {
    let (cloud, origin) = read_cloud(labels, None)?;
    let predicted = instance_ids(&cloud, labels, &args.field)?;
    let truth = match &args.truth_labels {
        Some(tp) => {
            let (tc, _) = read_cloud(tp, Some(origin))?;
            if tc.len() != cloud.len() {
                bail!("{} has {} points but {} has {}: the labelled clouds must hold the same points in the same order", tp.display(), tc.len(), labels.display(), cloud.len());
            }
            if let Some(i) = (0..tc.len()).find(|&i| f64::from(tc.points[i].distance(cloud.points[i])) > SAME_POINT_M) {
                bail!("{}: point {i} differs from point {i} of {}: the labelled clouds must hold the same points in the same order", tp.display(), labels.display());
            }
            Some(instance_ids(&tc, tp, &args.field)?)
        }
        None if cloud.field("truth_instance").is_some() => Some(instance_ids(&cloud, labels, "truth_instance")?),
        None => None,
    };
    Ok(LoadedLabels { origin, points: cloud.points, predicted, truth })
}

/// Runs `blockscan eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    let truth = load_plan(&args.truth)?;
    let plan = load_plan(&args.plan)?;
    let catalog_file = catalog_path(args.catalog.as_deref(), &args.truth, &truth);
    let catalog = crate::shipped::load_catalog(Some(&catalog_file)).context("loading the block catalog")?;
    let loaded = match &args.labels {
        Some(l) => Some(load_labels(&args, l)?),
        None => None,
    };
    let labels = loaded.as_ref().map(|l| LabelledPoints {
        origin: l.origin,
        points: &l.points,
        predicted: &l.predicted,
        truth: l.truth.as_deref(),
    });
    let options = EvalOptions { fit_tolerance_m: args.fit_tolerance };
    let report = eval::evaluate(&truth, &plan, &catalog, labels.as_ref(), &options)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report, args.labels.is_some());
    }
    Ok(())
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{:.1} %", 100.0 * x))
}

fn stats_row(name: &str, unit: &str, s: &Option<ErrorStats>, digits: usize) {
    match s {
        Some(s) => println!("  {name:<12} median {:>9.digits$} {unit}   mean {:>9.digits$} {unit}   max {:>9.digits$} {unit}", s.median, s.mean, s.max),
        None => println!("  {name:<12} –"),
    }
}

/// Prints the report as a readable table, one section per metric family.
fn print_table(r: &Report, had_labels: bool) {
    println!("segmentation (IoU ≥ 0.5, truth instances ≥ {} points)", eval::MIN_TRUTH_POINTS);
    match &r.segmentation {
        Some(s) => {
            println!("  precision    {}  ({} of {} predicted instances; {} matched to small truth instances left out)", pct(s.precision), s.true_positives, s.predicted_instances, s.predicted_on_small);
            println!("  recall       {}  ({} of {} truth instances; {} small ones left out)", pct(s.recall), s.true_positives, s.truth_instances, s.small_truth_instances);
            println!("  mean IoU     {}", s.mean_iou.map_or("–".into(), |v| format!("{v:.3}")));
        }
        None if had_labels => println!("  not measured: the labelled cloud has no truth labels (use --truth-labels or a truth_instance field)"),
        None => println!("  not measured: no labelled cloud (--labels)"),
    }
    let p = &r.pose;
    println!("detection ({} truth blocks, {} predicted, {} matched by {})", p.truth_blocks, p.predicted_blocks, p.matched, match p.matching {
        eval::Matching::Labels => "segmentation",
        eval::Matching::Centres => "nearest centre",
    });
    for (name, d) in [("correct (ADD-S < 0.1 H)", &p.correct), ("strictly correct (< 0.05 H, < 5°)", &p.strictly_correct)] {
        println!("  {name:<34} precision {:>8}  recall {:>8}", pct(d.precision), pct(d.recall));
    }
    if let (Some(n), Some(c), Some(sc)) = (p.visible_truth_blocks, &p.correct_visible, &p.strictly_correct_visible) {
        println!("  over the {n} truth blocks with ≥ {} points:", eval::MIN_TRUTH_POINTS);
        for (name, d) in [("correct", c), ("strictly correct", sc)] {
            println!("  {name:<34} precision {:>8}  recall {:>8}", pct(d.precision), pct(d.recall));
        }
    }
    if !p.missed.is_empty() {
        println!("  missed truth blocks: {}", ids(&p.missed));
    }
    if !p.unmatched_predicted.is_empty() {
        println!("  unmatched predicted blocks: {}", ids(&p.unmatched_predicted));
    }
    println!("pose errors (matched pairs)");
    stats_row("translation", "mm", &p.translation_mm, 1);
    stats_row("rotation", "°", &p.rotation_deg, 2);
    stats_row("ADD-S", "mm", &p.add_s_mm, 1);
    println!("type");
    println!("  accuracy     {}", pct(p.type_accuracy));
    println!("fit");
    match &r.fit {
        Some(f) => {
            println!("  RMSE         {}", f.rmse_m.map_or("–".into(), |v| format!("{:.1} mm over {} points of {} blocks", v * 1e3, f.points, f.blocks_fitted)));
            println!("  matching     {}  (points within {:.0} mm)", pct(f.matching_rate), f.tolerance_m * 1e3);
            if f.blocks_without_points > 0 {
                println!("  {} blocks have no labelled points", f.blocks_without_points);
            }
        }
        None => println!("  not measured: no labelled cloud (--labels)"),
    }
    println!("bare ground");
    match &r.bare_ground {
        Some(g) => {
            let rate = g.per_100_m2.map_or("–".into(), |v| format!("{v:.2} per 100 m²"));
            println!("  false blocks {} on {:.1} m² of exposed bed: {rate}", g.false_on_ground, g.exposed_bed_m2);
            if !g.ids.is_empty() {
                println!("  ids          {}", ids(&g.ids));
            }
        }
        None => println!("  not measured: needs truth labels (--truth-labels)"),
    }
}

fn ids(v: &[u32]) -> String {
    const SHOWN: usize = 20;
    let mut s = v.iter().take(SHOWN).map(u32::to_string).collect::<Vec<_>>().join(", ");
    if v.len() > SHOWN {
        s.push_str(&format!(", … ({} in all)", v.len()));
    }
    s
}
