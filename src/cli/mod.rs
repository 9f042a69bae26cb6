//! The command-line shells over the library: one module per subcommand.
//! Each has an `Args` struct (clap) and a `run` function returning `anyhow::Result`.

pub mod bench;
pub mod bench_detect;
pub mod bench_synth;
pub mod blocks;
pub mod compare;
pub mod convert;
pub mod detect;
pub mod eval;
pub mod fit;
#[cfg(feature = "gui")]
pub mod gui;
pub mod info;
pub mod merge;
pub mod render;
pub mod supplement;
pub mod synth;
#[cfg(feature = "learn")]
pub mod segment;
#[cfg(feature = "learn")]
pub mod train;

use crate::cloud::Sensor;

/// Parses `--sensor` values for clap.
pub fn sensor_arg(s: &str) -> Result<Sensor, String> {
    Sensor::parse(s).ok_or_else(|| format!("unknown sensor {s:?} (use uav, mbes or other)"))
}
