//! The `blockscan` command line.

use blockscan::cli;
use clap::{Parser, Subcommand};

/// Wave-dissipating blocks from breakwater point clouds.
#[derive(Parser, Debug)]
#[command(name = "blockscan", version, about, after_help = TOP_EXAMPLES)]
struct Cli {
    /// Without a subcommand, the app opens on the bundled sample.
    #[command(subcommand)]
    command: Option<Command>,
}

const TOP_EXAMPLES: &str = "Examples:
  blockscan detect uav:survey.ply mbes:soundings.xyz --out plan.json
  blockscan gui --open uav:survey.ply --plan plan.json
  blockscan eval --truth truth.json --plan plan.json";

const DETECT_EXAMPLES: &str = "Examples:
  blockscan detect uav:survey.ply mbes:soundings.xyz --out plan.json
  blockscan detect survey.laz --types TP4,TP8 --out plan.csv --labels labelled.ply
  blockscan detect survey.ply --classical --out baseline.json   # the region-growing baseline
  blockscan detect big.laz --out plan.json --resume             # go on after a stop (Ctrl-C, kill)
  blockscan detect big.laz --tiles-of 4 --tile 2 --out share2.json   # one share; then `blockscan merge`";

const MERGE_EXAMPLES: &str = "Examples:
  blockscan detect survey.laz --tiles-of 4 --tile 0 --out share0.json   # and shares 1, 2, 3 elsewhere
  blockscan merge share0.json share1.json share2.json share3.json --out plan.json";

#[derive(Subcommand, Debug)]
enum Command {
    /// Describe point-cloud files (format, points, bounds, fields, density) and the
    /// catalog and network `detect` uses.
    Info(cli::info::InfoArgs),
    /// Merge clouds and write PLY, LAS or LAZ in survey coordinates.
    Convert(cli::convert::ConvertArgs),
    /// Block catalog: generate the parametric catalog, describe a catalog.
    Blocks(cli::blocks::BlocksArgs),
    /// The whole job: segmentation, pose and type of every block, as a plan.
    #[command(after_help = DETECT_EXAMPLES)]
    Detect(cli::detect::DetectArgs),
    /// Join the share plans of `detect --tiles-of N --tile K` into one plan.
    #[command(after_help = MERGE_EXAMPLES)]
    Merge(cli::merge::MergeArgs),
    /// Synthetic breakwater scenes: physics stacking, UAV/MBES simulation, truth plans.
    Synth(cli::synth::SynthArgs),
    /// Train the segmentation network on synthetic scenes.
    #[cfg(feature = "learn")]
    Train(cli::train::TrainArgs),
    /// Instance segmentation of clouds with a trained model.
    #[cfg(feature = "learn")]
    Segment(cli::segment::SegmentArgs),
    /// Picture of clouds (top or oblique view) as PNG, without a display.
    Render(cli::render::RenderArgs),
    /// What changed between two surveys' plans: moved, sunk, rotated, missing and new blocks.
    Compare(cli::compare::CompareArgs),
    /// Supplemental works: new blocks placed by physics up to the design section.
    Supplement(cli::supplement::SupplementArgs),
    /// Compare a plan with a truth plan: segmentation, pose, detection, type metrics.
    Eval(cli::eval::EvalArgs),
    /// Fit the pose and type of every segment of labelled clouds (PPF + ICP).
    Fit(cli::fit::FitArgs),
    /// Benchmarks that print a table.
    Bench(cli::bench::BenchArgs),
    /// The desktop app (default), or its headless mode (`--headless`) for tests and screenshots.
    #[cfg(feature = "gui")]
    Gui(cli::gui::GuiArgs),
}

fn main() -> std::process::ExitCode {
    let args = Cli::parse();
    let result = match args.command {
        Some(Command::Info(a)) => cli::info::run(a),
        Some(Command::Convert(a)) => cli::convert::run(a),
        Some(Command::Blocks(a)) => cli::blocks::run(a),
        Some(Command::Detect(a)) => cli::detect::run(a),
        Some(Command::Merge(a)) => cli::merge::run(a),
        Some(Command::Synth(a)) => cli::synth::run(a),
        Some(Command::Render(a)) => cli::render::run(a),
        #[cfg(feature = "learn")]
        Some(Command::Train(a)) => cli::train::run(a),
        #[cfg(feature = "learn")]
        Some(Command::Segment(a)) => cli::segment::run(a),
        Some(Command::Compare(a)) => cli::compare::run(a),
        Some(Command::Supplement(a)) => cli::supplement::run(a),
        Some(Command::Eval(a)) => cli::eval::run(a),
        Some(Command::Fit(a)) => cli::fit::run(a),
        Some(Command::Bench(a)) => cli::bench::run(a),
        #[cfg(feature = "gui")]
        Some(Command::Gui(a)) => cli::gui::run(a),
        #[cfg(feature = "gui")]
        None => cli::gui::run(cli::gui::GuiArgs::default()),
        #[cfg(not(feature = "gui"))]
        None => {
            use clap::CommandFactory;
            Cli::command().print_help().map_err(anyhow::Error::from)
        }
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
