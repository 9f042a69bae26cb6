//! `blockscan supplement --plan AS_BUILT.json --design DESIGN.toml --type T --out SUPPLEMENT.json`:
//! new blocks placed by physics where the as-built armour falls short of the design
//! section (see [`crate::supplement`]).

use crate::cloud::{Scene, parse_inputs};
use crate::design::Design;
use crate::plan::{Plan, read_plan, read_plan_csv};
use crate::supplement::{self, SupplementError, SupplementParams};
use anyhow::{Context, Result, anyhow};
use std::path::{Path, PathBuf};
use std::time::Instant;

const SUPPLEMENT_HELP: &str = "\
DESIGN.toml (blockscan-design/1), in survey coordinates:
  format = \"blockscan-design/1\"
  axis = [[x0, y0], [x1, y1]]   # breakwater axis in plan; chainage runs from the first point
  seaward = \"right\"             # side of the axis (looking from the first point) the offsets go
  profile = [[-4.0, 11.2], [0.0, 11.2], [10.0, 4.5], [12.0, 4.5]]  # outer armour surface [offset m, level m]
  chainage = [0.0, 12.0]        # the stretch to plan (m); default the whole axis

How it works: a grid of cells (--cell-rel x the new type's diameter) over the stretch and
the profile's offsets; a cell is short when the highest point of the as-built blocks and
the ground in it lies more than --tolerance-rel x the new type's height below the design
surface. The ground is the survey points no as-built block explains (--clouds), else the
design profile lowered by the layer thickness (--layer-thickness-m, default 2 x 1.04 x Dn
of the new type). New blocks are dropped by physics (rapier) one at a time with a seeded
random orientation, above the works cell whose window lacks most packing (--fill packing,
the default) or the deepest short cell (--fill level), and kept when they come to rest
inside the stretch, reach no deeper than --max-penetration-m into another block (mesh
check), rest on two blocks or the ground, and help: with --fill packing they are centred
within one cell of the works (cells short by level whose window of one diameter holds less
than 75 % of the design packing), where the as-built surface lies below the design, in a
section of --section-m (5 m; 0: each connected part of the works instead) of chainage that
as a whole still lacks half a block or more of the design packing (cells where points no
block explains stand within the tolerance of the design count as full); with --fill level
they put at least 30 % of their volume where blocks are missing. Until every section holds
the packing (by level: nothing is short), a cell has had --tries-per-cell drops, or
--max-failed drops in a row were not kept.

SUPPLEMENT.json is a blockscan-plan/1 plan of the new blocks only (status supplemental,
ids after the as-built's largest) with a `summary` object: count, total_mass_t, per_5m
(new blocks per 5 m of chainage, with --fill packing also the packing before and after and
the blocks still lacking there: what the physics could not place), deficit_before,
remaining_deficit (cells_short, volume_m3 beyond the tolerance, max_m), cells_still_short
and the placement figures.

Example:
  blockscan supplement --plan as_built.json --design design.toml --type TP8 \\
      --clouds uav:survey.laz mbes:swaths.xyz --out supplement.json";

/// Arguments of `blockscan supplement`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = SUPPLEMENT_HELP)]
pub struct SupplementArgs {
    /// The as-built plan (blockscan-plan/1 JSON, or plan CSV by the extension `.csv`).
    #[arg(long)]
    pub plan: PathBuf,
    /// The design section (blockscan-design/1 TOML).
    #[arg(long)]
    pub design: PathBuf,
    /// Catalog type of the new blocks.
    #[arg(long = "type")]
    pub type_name: String,
    /// Survey clouds the as-built plan was made from (`uav:` / `mbes:` prefixes as for
    /// detect): the points no block explains are the ground the new blocks rest on.
    #[arg(long, num_args = 1..)]
    pub clouds: Vec<PathBuf>,
    /// Block catalog (TOML; default: the catalog built into blockscan).
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// Seed of drop points and orientations: the same inputs and seed give the same plan.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The supplemental plan to write (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Grid cell size as a share of the new type's diameter.
    #[arg(long, default_value_t = 0.5)]
    pub cell_rel: f64,
    /// A cell is short when its top lies more than this share of the new type's height
    /// below the design surface.
    #[arg(long, default_value_t = 0.25)]
    pub tolerance_rel: f64,
    /// What the new blocks fill up to: `packing` (the design's `packing`, else the catalog's
    /// for the type, in every window of one diameter that holds less than 75 % of it) or
    /// `level` (the design surface in every cell lying below it by more than --tolerance-rel).
    #[arg(long, value_enum, default_value_t = supplement::Fill::Packing)]
    pub fill: supplement::Fill,
    /// A new block is rejected when it reaches deeper than this (m) into another block.
    #[arg(long, default_value_t = supplement::PlaceParams::default().max_penetration_m)]
    pub max_penetration_m: f64,
    /// Armour layer thickness (m) under the design surface, for the ground where the survey
    /// says nothing (default 2 x 1.04 x Dn of the new type).
    #[arg(long)]
    pub layer_thickness_m: Option<f64>,
    /// Survey points within this distance (m) of an as-built block are that block's.
    #[arg(long, default_value_t = 0.10)]
    pub explained_m: f64,
    /// Stop after this many drops in a row that were not kept.
    #[arg(long, default_value_t = supplement::PlaceParams::default().max_failed)]
    pub max_failed: usize,
    /// Give a cell up after this many drops aimed at it that were not kept.
    #[arg(long, default_value_t = supplement::PlaceParams::default().tries_per_cell)]
    pub tries_per_cell: usize,
    /// With --fill packing: fill each section of this many metres of chainage until it
    /// holds the design packing as a whole; 0: each connected part of the works on its own.
    #[arg(long, default_value_t = supplement::BIN_M)]
    pub section_m: f64,
}

/// Reads a plan, JSON or (by extension `.csv`) CSV.
fn load_plan(path: &Path) -> Result<Plan> {
    let csv = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let plan = if csv { read_plan_csv(path) } else { read_plan(path) };
    plan.context("reading the as-built plan")
}

/// Runs `blockscan supplement`.
pub fn run(args: SupplementArgs) -> Result<()> {
    let started = Instant::now();
    let as_built = load_plan(&args.plan)?;
    let design = Design::read(&args.design)?;
    let catalog = crate::shipped::load_catalog(args.catalog.as_deref()).context("loading the block catalog")?;
    let scene = if args.clouds.is_empty() {
        None
    } else {
        let (scene, _) = Scene::read(&parse_inputs(&args.clouds, None)).context("reading the survey clouds")?;
        Some(scene)
    };
    let mut params = SupplementParams::new(args.type_name.clone(), args.seed);
    params.cell_rel = args.cell_rel;
    params.tolerance_rel = args.tolerance_rel;
    params.fill = args.fill;
    params.section_m = (args.section_m != 0.0).then_some(args.section_m);
    params.place.max_penetration_m = args.max_penetration_m;
    params.layer_thickness_m = args.layer_thickness_m;
    params.explained_m = args.explained_m;
    params.place.max_failed = args.max_failed;
    params.place.tries_per_cell = args.tries_per_cell;
    let result = supplement::supplement(&as_built, &design, &catalog, scene.as_ref(), &params).map_err(|e| match e {
        SupplementError::UnknownType { .. } => anyhow!("--type {}: {e}", args.type_name),
        SupplementError::UnknownAsBuiltType { .. } | SupplementError::OutsideStretch { .. } => {
            anyhow!("{}: {e}", args.plan.display())
        }
        SupplementError::Params(_) | SupplementError::Mesh(_) => anyhow!(e),
    })?;
    supplement::write_supplement(&args.out, &result)?;
    print_summary(&result.summary, started.elapsed().as_secs_f64(), &args.out);
    Ok(())
}

/// The closing table.
fn print_summary(s: &supplement::Summary, seconds: f64, out: &Path) {
    let mass = s.total_mass_t.map_or("(no mass in the catalog)".to_string(), |m| format!("{m:.1} t"));
    println!("| supplement | |");
    println!("|---|---:|");
    println!("| new blocks ({}) | {} |", s.type_name, s.count);
    println!("| total mass | {mass} |");
    for b in &s.per_5m {
        match (b.packing_before, b.packing_after, b.still_lacking) {
            (Some(p0), Some(p1), Some(lacking)) => println!(
                "| chainage {:.1}–{:.1} m: new blocks (packing {p0:.2} → {p1:.2}{}) | {} |",
                b.from_m,
                b.to_m,
                if lacking >= 0.5 { format!(", still {lacking:.0} short") } else { String::new() },
                b.count
            ),
            _ => println!("| chainage {:.1}–{:.1} m | {} |", b.from_m, b.to_m, b.count),
        }
    }
    if let Some(p) = &s.packing_before {
        println!("| design packing | {:.2} |", p.target);
    }
    let (d0, d1) = (&s.deficit_before, &s.remaining_deficit);
    println!("| cells short (of {}), before → after | {} → {} |", d0.cells, d0.cells_short, d1.cells_short);
    println!("| deficit beyond tolerance, before → after | {:.2} → {:.2} m³ |", d0.volume_m3, d1.volume_m3);
    println!("| largest deficit, before → after | {:.2} → {:.2} m |", d0.max_m, d1.max_m);
    let p = &s.placement;
    println!(
        "| drops: kept / unsettled / lost / overlapping / unsupported / no help | {} / {} / {} / {} / {} / {} |",
        p.kept, p.unsettled, p.lost, p.overlapping, p.unsupported, p.no_help
    );
    println!("| stopped | {} |", p.stopped);
    println!("| ground | {} |", s.ground);
    println!("| time | {seconds:.1} s |");
    println!(
        "\ncells of {:.2} × {:.2} m, tolerance {:.2} m, seed {} → {}",
        s.cell_m.0,
        s.cell_m.1,
        s.tolerance_m,
        s.seed,
        out.display()
    );
}

/// Arguments of `blockscan bench supplement`.
#[derive(clap::Args, Debug)]
pub struct SupplementBench {
    /// Blocks of the synthetic two-layer armour.
    #[arg(long, default_value_t = 110)]
    pub blocks: usize,
    /// Top-layer blocks taken out (one patch in the middle of the slope).
    #[arg(long, default_value_t = 20)]
    pub remove: usize,
    /// Block type of the armour and of the new blocks.
    #[arg(long = "type", default_value = "TP2")]
    pub type_name: String,
    /// What the new blocks fill the armour up to (as `supplement --fill`); with `packing` the
    /// design's packing is the complete armour's.
    #[arg(long, value_enum, default_value_t = supplement::Fill::Packing)]
    pub fill: supplement::Fill,
    /// How the synthetic armour is put on the slope.
    #[arg(long, value_enum, default_value_t = crate::synth::Placement::Random)]
    pub placement: crate::synth::Placement,
    /// Seed of the first scene (and of its placement).
    #[arg(long, default_value_t = 21)]
    pub seed: u64,
    /// Scenes, of seeds `--seed`, `--seed` + 1, ...
    #[arg(long, default_value_t = 1)]
    pub scenes: u64,
    /// Added to each scene's seed to seed `supplement`'s drops, so that the spread that comes
    /// from the drops alone can be told from the spread between scenes.
    #[arg(long, default_value_t = 0)]
    pub drop_seed_offset: u64,
    /// Measure the holed scene with the UAV and take the ground from its points (else the
    /// design profile minus the layer thickness).
    #[arg(long)]
    pub clouds: bool,
    /// Share of the block height a cell may lie below the design (as `supplement --tolerance-rel`).
    #[arg(long, default_value_t = 0.25)]
    pub tolerance_rel: f64,
    /// Sections of chainage (m) each filled to the packing as a whole (as `supplement --section-m`).
    #[arg(long, default_value_t = supplement::BIN_M)]
    pub section_m: f64,
    /// Drops aimed at one cell before it is given up (as `supplement --tries-per-cell`).
    #[arg(long, default_value_t = supplement::PlaceParams::default().tries_per_cell)]
    pub tries_per_cell: usize,
    /// Drops in a row not kept before placement stops (as `supplement --max-failed`).
    #[arg(long, default_value_t = supplement::PlaceParams::default().max_failed)]
    pub max_failed: usize,
    /// Write the first scene's case here: `before.ply` (UAV cloud of the holed scene),
    /// `as_built.json`, `design.toml`, `supplement.json`, `after.json` (as-built +
    /// supplemental blocks), and the untouched scene's `untouched.json` (its truth plan) and
    /// `untouched_supplement.json`.
    #[arg(long)]
    pub keep: Option<PathBuf>,
}

/// Runs `blockscan bench supplement`: synthetic armours, a patch of each one's top layer
/// taken out, and `supplement` timed on the holed and on the untouched scene.
pub fn run_bench(args: SupplementBench) -> Result<()> {
    let catalog = crate::shipped::load_catalog(None).context("loading the built-in catalog")?;
    println!(
        "| supplement bench: {} {}, {} taken out | design above the section (m) | new, untouched | new, holed | net | net / taken out | time, holed (s) |",
        args.blocks, args.type_name, args.remove
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let mut errors = Vec::new();
    for k in 0..args.scenes.max(1) {
        let seed = args.seed + k;
        let keep = if k == 0 { args.keep.as_deref() } else { None };
        let r = bench_scene(&args, &catalog, seed, keep)?;
        let net = r.holed as f64 - r.untouched as f64;
        let ratio = if r.removed > 0 { net / r.removed as f64 } else { f64::NAN };
        errors.push((ratio - 1.0).abs());
        println!(
            "| seed {seed} ({} blocks, {} taken out{}) | {:.2} | {} | {} | {net:+.0} | {ratio:.2} | {:.1} |",
            r.blocks,
            r.removed,
            if args.clouds { ", ground from the points" } else { "" },
            r.armour_m,
            r.untouched,
            r.holed,
            r.seconds
        );
        eprintln!("  seed {seed}: {}", r.placement);
    }
    let within = errors.iter().filter(|e| **e <= 0.25).count();
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    println!("\n{within} of {} scenes within 25 % of the number taken out; mean |net / taken out − 1| = {mean:.2}", errors.len());
    Ok(())
}

/// Blocks the supplement's bins still lack by packing, summed.
fn still_lacking(s: &supplement::Summary) -> f64 {
    s.per_5m.iter().filter_map(|b| b.still_lacking).sum()
}

/// One bench scene's figures.
struct BenchScene {
    blocks: usize,
    removed: usize,
    armour_m: f64,
    untouched: usize,
    holed: usize,
    seconds: f64,
    placement: String,
}

fn bench_scene(args: &SupplementBench, catalog: &crate::catalog::Catalog, seed: u64, keep_dir: Option<&Path>) -> Result<BenchScene> {
    use crate::supplement::synth_case;
    use crate::synth::{Sensors, SynthConfig, make_scene};
    let Some(block_type) = catalog.get(&args.type_name) else {
        anyhow::bail!("--type {}: not in the built-in catalog", args.type_name);
    };
    let origin = glam::DVec3::new(52_000.0, 118_000.0, 0.0);
    let mut config = SynthConfig {
        types: vec![(args.type_name.clone(), 1.0)],
        blocks: args.blocks,
        placement: args.placement,
        sensors: Sensors::Uav,
        ..SynthConfig::default()
    };
    // No water: the UAV sees the whole slope.
    config.profile.water_level_m = -20.0;
    let scene = make_scene(catalog, &config, seed)?;
    let truth = scene.truth_plan(catalog, crate::shipped::CATALOG_NAME, origin);
    let (design, armour_m) = synth_case::design_at_armour_top(&scene.section, &truth, catalog, &args.type_name, origin).map_err(|e| anyhow!(e))?;
    let packing = synth_case::armour_packing(&design, &truth, catalog, &args.type_name).map_err(|e| anyhow!(e))?;
    let design = design.with_packing(packing)?;
    let removed = synth_case::top_layer_patch(&scene, &design, origin, args.remove);
    let mut as_built = truth.clone();
    as_built.blocks.retain(|b| !removed.contains(&(b.id as usize - 1)));
    let keep: Vec<usize> = (0..scene.blocks.len()).filter(|i| !removed.contains(i)).collect();
    let holed = if args.clouds || keep_dir.is_some() {
        Some(synth_case::measured_without(&scene, &config, &[&block_type.mesh], &keep, seed).map_err(|e| anyhow!(e))?)
    } else {
        None
    };
    let survey = if args.clouds { holed.as_ref().map(|h| synth_case::survey_of(h, origin)) } else { None };
    let mut params = SupplementParams::new(args.type_name.clone(), seed.wrapping_add(args.drop_seed_offset));
    params.tolerance_rel = args.tolerance_rel;
    params.fill = args.fill;
    params.section_m = (args.section_m != 0.0).then_some(args.section_m);
    params.place.tries_per_cell = args.tries_per_cell;
    params.place.max_failed = args.max_failed;
    // The untouched scene is measured by the same sensors when the holed one is.
    let survey_untouched = if args.clouds { Some(synth_case::survey_of(&scene, origin)) } else { None };
    let untouched = supplement::supplement(&truth, &design, catalog, survey_untouched.as_ref(), &params)?;
    let started = Instant::now();
    let filled = supplement::supplement(&as_built, &design, catalog, survey.as_ref(), &params)?;
    let seconds = started.elapsed().as_secs_f64();
    // New blocks over the hole (within one block diameter, in plan, of a block taken out),
    // on the holed and on the untouched scene: how much of the count is the hole's.
    let hole: Vec<[f64; 2]> = truth
        .blocks
        .iter()
        .filter(|b| removed.contains(&(b.id as usize - 1)))
        .map(|b| [b.position[0], b.position[1]])
        .collect();
    let over_hole = |plan: &crate::plan::Plan| {
        plan.blocks
            .iter()
            .filter(|b| {
                hole.iter().any(|h| {
                    (h[0] - b.position[0]).hypot(h[1] - b.position[1]) <= block_type.diameter
                })
            })
            .count()
    };
    let (hole_untouched, hole_holed) = (over_hole(&untouched.plan), over_hole(&filled.plan));
    let p = &filled.summary.placement;
    let ceiling = filled
        .summary
        .centre_ceiling_m
        .map(|c| (c * 100.0).round() / 100.0);
    let placement = format!(
        "design offsets {:.2}–{:.2} m, packing {packing:.3}, centre ceiling {:?} m; over the hole {hole_untouched} → {hole_holed}; drops {} (kept {}, unsettled {}, lost {}, overlapping {}, unsupported {}, no help {}), {} steps; stopped: {}; cells short {} → {}; still lacking by packing: holed {:.1}, untouched {:.1} blocks",
        design.offset_range().0,
        design.offset_range().1,
        ceiling,
        p.drops,
        p.kept,
        p.unsettled,
        p.lost,
        p.overlapping,
        p.unsupported,
        p.no_help,
        p.steps,
        p.stopped,
        filled.summary.deficit_before.cells_short,
        filled.summary.remaining_deficit.cells_short,
        still_lacking(&filled.summary),
        still_lacking(&untouched.summary),
    );
    if let (Some(dir), Some(holed)) = (keep_dir, &holed) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        crate::synth::write::write_scene(holed, catalog, crate::shipped::CATALOG_NAME, dir, "before", origin, Default::default())?;
        crate::plan::write_plan(&dir.join("as_built.json"), &as_built)?;
        crate::fs::write_bytes_atomic(&dir.join("design.toml"), design.to_toml().as_bytes())
            .with_context(|| format!("writing {}", dir.join("design.toml").display()))?;
        supplement::write_supplement(&dir.join("supplement.json"), &filled)?;
        let mut after = as_built.clone();
        after.blocks.extend(filled.plan.blocks.iter().cloned());
        crate::plan::write_plan(&dir.join("after.json"), &after)?;
        crate::plan::write_plan(&dir.join("untouched.json"), &truth)?;
        supplement::write_supplement(&dir.join("untouched_supplement.json"), &untouched)?;
    }
    Ok(BenchScene {
        blocks: scene.blocks.len(),
        removed: removed.len(),
        armour_m,
        untouched: untouched.summary.count,
        holed: filled.summary.count,
        seconds,
        placement,
    })
}
