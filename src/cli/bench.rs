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
