//! Shared math: rotations and the rotational symmetry groups of block shapes.
//!
//! Rotations are `glam::DMat3` (f64). A pose maps the model frame of a block to the
//! world: `point_in_world = world_from_block * point_in_block`.

pub mod overlap;
pub mod rotation;
pub mod symmetry;

pub use symmetry::{SymmetryGroup, UnknownSymmetry};
