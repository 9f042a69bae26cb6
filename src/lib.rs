//! blockscan: individual wave-dissipating blocks and their 6D poses from breakwater point clouds.
//!
//! The crate follows the data flow of the product (see README.md):
//! survey files → [`cloud`] (Scene with an f64 origin) → segmentation → pose → type → [`plan`].
//! Block types come from the [`catalog`]; shared math lives in [`geom`].

#[cfg(feature = "gui")]
pub mod app;
pub mod catalog;
pub mod change;
pub mod cli;
pub mod clock;
pub mod cloud;
pub mod design;
pub mod eval;
pub mod fs;
pub mod geom;
pub mod interrupt;
pub mod pipeline;
pub mod placement;
pub mod plan;
pub mod pose;
pub mod preview;
pub mod segment;
pub mod shipped;
pub mod supplement;
pub mod synth;
