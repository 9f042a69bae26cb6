//! `blockscan blocks`: write the built-in block catalog, or describe a catalog.

use crate::catalog::{Catalog, generate, summary};
use anyhow::Context;
use std::path::PathBuf;

/// Block catalogs: generate the built-in one, or show what a catalog holds.
#[derive(clap::Args, Debug)]
pub struct BlocksArgs {
    #[command(subcommand)]
    pub command: BlocksCommand,
}

/// The `blocks` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum BlocksCommand {
    /// Write the parametric Tetrapods and Dolos-like blocks (PLY meshes + catalog.toml).
    Generate {
        /// Folder to write into (meshes go to OUT/meshes/).
        #[arg(long, default_value = "assets/blocks")]
        out: PathBuf,
    },
    /// Load a catalog, check every mesh, and print a table of its block types.
    Info {
        /// The catalog TOML file.
        catalog: PathBuf,
    },
}

/// Runs a `blocks` subcommand.
pub fn run(args: BlocksArgs) -> anyhow::Result<()> {
    match args.command {
        BlocksCommand::Generate { out } => {
            let path = generate::write_standard_catalog(&out)
                .with_context(|| format!("writing the block catalog to {}", out.display()))?;
            let catalog = Catalog::load(&path)?;
            print!("{}", summary::summary_table(&catalog));
            println!("wrote {}", path.display());
        }
        BlocksCommand::Info { catalog } => {
            let catalog = Catalog::load(&catalog)?;
            print!("{}", summary::summary_table(&catalog));
        }
    }
    Ok(())
}
