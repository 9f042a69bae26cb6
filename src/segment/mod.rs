//! Instance segmentation of interlocked blocks: an FPCC-style network (centre score and
//! per-point embedding heads, plus a block/ground head) on spatial tiles in tile-local
//! coordinates, trained on `blockscan synth` scenes.
//!
//! Flow: [`tiles`] (plan tiles with overlap, fixed-size samples, kNN graphs) →
//! [`dataset`] (synthetic scenes → tiles with targets) → [`model`] (EdgeConv or PointNet
//! backbone, heads) → [`loss`] (FPCC's pair embedding loss + smooth-L1 centre loss +
//! ground BCE) → [`train`] (Adam, checkpoints, validation P/R) and [`cluster`] (centres by
//! score and NMS, points to the nearest centre in embedding space).

pub mod classical;
pub mod cluster;
pub mod config;
pub mod dataset;
#[cfg(feature = "learn")]
pub mod infer;
pub mod tiles;

#[cfg(feature = "learn")]
pub mod loss;
#[cfg(feature = "learn")]
pub mod model;
#[cfg(feature = "learn")]
pub mod train;

pub use config::{Backbone, SegmentConfig};
