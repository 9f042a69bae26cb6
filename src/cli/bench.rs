//! `blockscan bench`: speed measurements that print a table (never asserted in tests).

use crate::cloud::read_cloud;
use anyhow::Result;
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
        /// Block catalog.
        #[arg(long, default_value = "assets/blocks/catalog.toml")]
        catalog: PathBuf,
        /// Block types.
        #[arg(long, default_value = "TP4,TP8")]
        types: String,
        /// Placement.
        #[arg(long, value_enum, default_value_t = crate::synth::Placement::Random)]
        placement: crate::synth::Placement,
        /// Keep the scenes in this folder (else a temporary one).
        #[arg(long)]
        keep: Option<PathBuf>,
        /// Print JSON instead of tables.
        #[arg(long)]
        json: bool,
    },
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
        BenchCommand::Synth { blocks, scenes, seed, catalog, types, placement, keep, json } => {
            super::bench_synth::run(super::bench_synth::Options { blocks, scenes, seed, catalog, types, placement, keep, json })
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
    }
}
