//! Instance segmentation of interlocked blocks: an FPCC-style network (centre score and
//! per-point embedding heads, plus block/ground and centre-offset heads) on spatial tiles in tile-local
//! coordinates, trained on `blockscan synth` scenes.
//!
//! Flow: [`tiles`] (plan tiles with overlap, fixed-size samples, kNN graphs) →
//! [`dataset`] (synthetic scenes → tiles with targets) → [`model`] (EdgeConv or PointNet
//! backbone, heads) → [`loss`] (FPCC's pair embedding loss + smooth-L1 centre loss +
//! ground BCE + smooth-L1 offsets) → [`train`] (Adam, checkpoints, validation P/R) and
//! [`cluster`] (points moved by their offsets grouped around density peaks, or regions of
//! agreeing votes merged by their mean votes, or FPCC's centres by score and NMS with
//! points joined in embedding space).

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

pub use config::{Backbone, Clustering, SegmentConfig};
