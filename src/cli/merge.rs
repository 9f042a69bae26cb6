//! `blockscan merge SHARES... --out plan.json`: the share plans of `detect --tiles-of N
//! --tile K` joined into one plan by the rules that join tiles in one run.

use crate::pipeline::journal::merge_shares;
use crate::plan::{write_plan, write_plan_csv};
use crate::shipped::load_catalog;
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `blockscan merge`.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// Share plans written by `detect --tiles-of N --tile K` (together every share).
    #[arg(required = true)]
    pub shares: Vec<PathBuf>,
    /// The joined plan (JSON; `.csv` writes the CSV form).
    #[arg(long)]
    pub out: PathBuf,
    /// Block catalog the shares were detected with (TOML); default: the built-in one.
    #[arg(long)]
    pub catalog: Option<PathBuf>,
}

/// Runs `blockscan merge`.
pub fn run(args: MergeArgs) -> Result<()> {
    let catalog = load_catalog(args.catalog.as_deref())?;
    let plan = merge_shares(&args.shares, &catalog)?;
    if args.out.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) {
        write_plan_csv(&args.out, &plan)?;
    } else {
        write_plan(&args.out, &plan)?;
    }
    println!("{} shares → {} blocks → {}", args.shares.len(), plan.blocks.len(), args.out.display());
    Ok(())
}
