//! `blockscan compare BEFORE AFTER --out CHANGE.json`: what changed between two surveys'
//! plans (see [`crate::change`]), and `blockscan bench compare`, its timing on large plans.

use crate::catalog::Catalog;
use crate::change::{self, Change, ChangeStatus, Thresholds};
use crate::plan::{Plan, read_plan, read_plan_csv, write_plan};
use anyhow::{Context, Result, bail};
use glam::{DMat3, DVec3};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How `blockscan compare --help` explains the statuses and files.
const COMPARE_HELP: &str = "\
Blocks are matched one-to-one by the position of their centres, whatever their ids: two
blocks can be the same block when their centres are closer than --match-radius-rel times
their diameter; among competing partners the least total distance wins. Rotation is the
smallest angle over the type's symmetries: a tetrapod turned onto itself has not rotated.

Status of each block, in this order:
  missing    in BEFORE only
  new        in AFTER only
  sunk       went down at least --sunk-m, and further than it moved horizontally
  moved      its centre moved at least --moved-m
  rotated    turned by at least --rotated-deg without moving
  unchanged  otherwise

A block matched to one of another type of the same catalog family (TP4 and TP8) keeps
its before type in `type` and names the after type in `type_after`; blocks of different
families are never matched (missing + new).

CHANGE.json (blockscan-change/1):
  {\"format\": \"blockscan-change/1\", \"thresholds\": {...}, \"summary\": {\"unchanged\": 25, ...},
   \"blocks\": [{\"before\": 12, \"after\": 40, \"type\": \"TP8\", \"status\": \"sunk\",
                \"displacement_m\": 0.31, \"settlement_m\": 0.29, \"rotation_deg\": 4.2}, ...]}
  ids are null and the figures null where a block is in one plan only.
CHANGE.csv: before,after,type,status,displacement_m,settlement_m,rotation_deg,type_after

Example:
  blockscan compare survey_2025.json survey_2026.json --out change.json --csv change.csv";

/// Arguments of `blockscan compare`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = COMPARE_HELP)]
pub struct CompareArgs {
    /// The earlier plan (blockscan-plan/1 JSON, or plan CSV by the extension `.csv`).
    pub before: PathBuf,
    /// The later plan (JSON or CSV).
    pub after: PathBuf,
    /// Block catalog, for each type's size, centre and symmetry (default: the before plan's
    /// `catalog`, relative to its folder; else the catalog built into blockscan).
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// The change file to write (blockscan-change/1 JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the change as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// A block whose centre moved at least this far (m) is `moved`.
    #[arg(long, default_value_t = Thresholds::default().moved_m)]
    pub moved_m: f64,
    /// A block whose centre went down at least this far (m), more than it moved
    /// horizontally, is `sunk`.
    #[arg(long, default_value_t = Thresholds::default().sunk_m)]
    pub sunk_m: f64,
    /// A block turned by at least this angle (degrees) without moving is `rotated`.
    #[arg(long, default_value_t = Thresholds::default().rotated_deg)]
    pub rotated_deg: f64,
    /// Blocks further apart than this share of their diameter are never the same block.
    #[arg(long, default_value_t = Thresholds::default().match_radius_rel)]
    pub match_radius_rel: f64,
}

impl CompareArgs {
    fn thresholds(&self) -> Thresholds {
        Thresholds {
            moved_m: self.moved_m,
            sunk_m: self.sunk_m,
            rotated_deg: self.rotated_deg,
            match_radius_rel: self.match_radius_rel,
        }
    }
}

/// Reads a plan, JSON or (by extension `.csv`) CSV; the error names the file.
fn load_plan(path: &Path, role: &str) -> Result<Plan> {
    let csv = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let plan = if csv { read_plan_csv(path) } else { read_plan(path) };
    plan.with_context(|| format!("reading the {role} plan"))
}

/// The catalog for a comparison: `--catalog`, else the one the before plan names, else the
/// default (the same rule as `blockscan eval`). The one place `compare` finds its catalog.
fn load_catalog(given: Option<&Path>, before_file: &Path, before: &Plan) -> Result<Catalog> {
    let path = super::eval::catalog_path(given, before_file, before);
    crate::shipped::load_catalog(Some(&path)).with_context(|| format!("loading the block catalog {}", path.display()))
}

/// Runs `blockscan compare`.
pub fn run(args: CompareArgs) -> Result<()> {
    let started = Instant::now();
    let thresholds = args.thresholds();
    thresholds.validate()?;
    let before = load_plan(&args.before, "before")?;
    let after = load_plan(&args.after, "after")?;
    let catalog = load_catalog(args.catalog.as_deref(), &args.before, &before)?;
    let change = change::compare(&before, &after, &catalog, &thresholds)
        .with_context(|| format!("comparing {} with {}", args.before.display(), args.after.display()))?;
    change::write_change_json(&args.out, &change)?;
    if let Some(csv) = &args.csv {
        change::write_change_csv(csv, &change)?;
    }
    print_counts(&change);
    let written = match &args.csv {
        Some(csv) => format!("{} and {}", args.out.display(), csv.display()),
        None => args.out.display().to_string(),
    };
    println!(
        "\n{} blocks before, {} after → {written} ({:.2} s)",
        before.blocks.len(),
        after.blocks.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The table of blocks per status.
fn print_counts(change: &Change) {
    println!("| status | blocks |");
    println!("|---|---:|");
    for s in ChangeStatus::ALL {
        println!("| {} | {} |", s.name(), change.summary.count(s));
    }
    if change.summary.type_changed > 0 {
        println!("| (of them, type changed) | {} |", change.summary.type_changed);
    }
}

/// Arguments of `blockscan bench compare`.
#[derive(clap::Args, Debug)]
pub struct CompareBench {
    /// A plan to build the pair from: copies of it are laid side by side along x until
    /// there are `--blocks` blocks (the bundled sample's 30-block truth by default).
    #[arg(long, default_value = "assets/samples/sample_truth.json")]
    pub plan: PathBuf,
    /// Blocks in the before plan.
    #[arg(long, default_value_t = 1000)]
    pub blocks: usize,
    /// Block catalog (default: the plan's, as for `compare`).
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// Runs of the matching; the best is reported.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
}

/// Copies of `plan` side by side along x (a gap of 10 m between copies) until there are
/// `blocks` blocks, numbered from 1.
fn tiled(plan: &Plan, blocks: usize) -> Plan {
    let xs = plan.blocks.iter().map(|b| b.position[0]);
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
    let step = hi - lo + 10.0;
    let mut out = Plan::new(DVec3::from_array(plan.origin), plan.catalog.clone());
    for k in 0..blocks {
        let mut b = plan.blocks[k % plan.blocks.len()].clone();
        b.position[0] += step * (k / plan.blocks.len()) as f64;
        b.id = k as u32 + 1;
        out.blocks.push(b);
    }
    out
}

/// The after plan of a known change of `before`: of every ten blocks one moved 0.2 m, one
/// sunk 0.25 m, one turned 8°, one turned by a symmetry of its type, one removed; a new
/// block 6 m above every twentieth; ids renumbered from 5001 in reverse order. Returns the
/// plan, the expected status of every before id, and the after ids of the new blocks.
fn known_change(before: &Plan, catalog: &Catalog) -> Result<(Plan, Vec<(u32, ChangeStatus)>, Vec<u32>)> {
    let mut after = Plan::new(DVec3::from_array(before.origin), before.catalog.clone());
    let mut expected = Vec::new();
    // Parallel to `after.blocks`: whether the block is one of the new ones.
    let mut is_new = Vec::new();
    for (k, b) in before.blocks.iter().enumerate() {
        let Some(t) = catalog.get(&b.type_name) else {
            bail!("block {}: type {:?} is not in the catalog {}", b.id, b.type_name, catalog.path.display());
        };
        let centre_in_block = t.mesh.centroid();
        let centre = b.world_from_block(centre_in_block);
        let turned = |b: &crate::plan::Block, world_from_block: DMat3| {
            let mut c = b.clone();
            c.set_rotation(world_from_block);
            c.position = (centre - world_from_block * centre_in_block).to_array();
            c
        };
        let (block, status) = match k % 10 {
            0 => {
                let mut c = b.clone();
                c.position[0] += 0.2;
                (Some(c), ChangeStatus::Moved)
            }
            1 => {
                let mut c = b.clone();
                c.position[2] -= 0.25;
                c.position[1] += 0.05;
                (Some(c), ChangeStatus::Sunk)
            }
            2 => (Some(turned(b, DMat3::from_axis_angle(DVec3::X, 8f64.to_radians()) * b.rotation_matrix())), ChangeStatus::Rotated),
            3 => {
                let g = t.symmetry.rotations.get(1).copied().unwrap_or(DMat3::IDENTITY);
                (Some(turned(b, b.rotation_matrix() * g)), ChangeStatus::Unchanged)
            }
            4 => (None, ChangeStatus::Missing),
            _ => (Some(b.clone()), ChangeStatus::Unchanged),
        };
        expected.push((b.id, status));
        if let Some(block) = block {
            after.blocks.push(block);
            is_new.push(false);
        }
        if k % 20 == 5 {
            let mut c = b.clone();
            c.position[2] += 6.0;
            after.blocks.push(c);
            is_new.push(true);
        }
    }
    after.blocks.reverse();
    is_new.reverse();
    let mut new_ids = Vec::new();
    for (k, (b, new)) in after.blocks.iter_mut().zip(&is_new).enumerate() {
        b.id = 5001 + k as u32;
        if *new {
            new_ids.push(b.id);
        }
    }
    Ok((after, expected, new_ids))
}

/// Runs `blockscan bench compare`: two plans of `--blocks` blocks with known changes,
/// written to a temporary folder and compared as `blockscan compare` does, per stage.
pub fn bench(args: CompareBench) -> Result<()> {
    let source = load_plan(&args.plan, "source")?;
    if source.blocks.is_empty() {
        bail!("{}: the plan has no blocks", args.plan.display());
    }
    let catalog = load_catalog(args.catalog.as_deref(), &args.plan, &source)?;
    let before = tiled(&source, args.blocks);
    let (after, expected, new_ids) = known_change(&before, &catalog)?;
    let dir = tempfile::tempdir()?;
    let (before_file, after_file) = (dir.path().join("before.json"), dir.path().join("after.json"));
    write_plan(&before_file, &before)?;
    write_plan(&after_file, &after)?;

    let t = Instant::now();
    let before_read = load_plan(&before_file, "before")?;
    let after_read = load_plan(&after_file, "after")?;
    let read_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let catalog_path = args.catalog.clone().unwrap_or_else(|| catalog.path.clone());
    let catalog = load_catalog(Some(&catalog_path), &before_file, &before_read)?;
    let catalog_s = t.elapsed().as_secs_f64();
    let thresholds = Thresholds::default();
    let mut compare_s = f64::INFINITY;
    let mut change = None;
    for _ in 0..args.repeat.max(1) {
        let t = Instant::now();
        let c = change::compare(&before_read, &after_read, &catalog, &thresholds)?;
        compare_s = compare_s.min(t.elapsed().as_secs_f64());
        change = Some(c);
    }
    let Some(change) = change else { bail!("no comparison ran") };
    let t = Instant::now();
    change::write_change_json(&dir.path().join("change.json"), &change)?;
    change::write_change_csv(&dir.path().join("change.csv"), &change)?;
    let write_s = t.elapsed().as_secs_f64();

    let got: std::collections::HashMap<u32, ChangeStatus> =
        change.blocks.iter().filter_map(|b| b.before.map(|id| (id, b.status))).collect();
    let new_found: std::collections::HashSet<u32> =
        change.blocks.iter().filter(|b| b.status == ChangeStatus::New).filter_map(|b| b.after).collect();
    let right = expected.iter().filter(|(id, s)| got.get(id) == Some(s)).count()
        + new_ids.iter().filter(|id| new_found.contains(id)).count();
    let total = expected.len() + new_ids.len();
    println!("| stage | s |");
    println!("|---|---:|");
    println!("| read both plans | {read_s:.4} |");
    println!("| load catalog | {catalog_s:.4} |");
    println!("| match + measure (best of {}) | {compare_s:.4} |", args.repeat.max(1));
    println!("| write JSON + CSV | {write_s:.4} |");
    println!("| total | {:.4} |", read_s + catalog_s + compare_s + write_s);
    println!();
    print_counts(&change);
    println!(
        "\n{} blocks before, {} after; status right for {right} of {total} ({:.1} %)",
        before.blocks.len(),
        after.blocks.len(),
        100.0 * right as f64 / total.max(1) as f64
    );
    Ok(())
}
