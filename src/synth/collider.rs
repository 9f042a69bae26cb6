//! Physics shapes of block types: a compound of convex parts of the mesh (parry's
//! V-HACD), so that legs interlock as on site. Decomposed once per mesh and process.

use crate::catalog::BlockType;
use parry3d::math::Vector;
use parry3d::shape::SharedShape;
use parry3d::transformation::vhacd::VHACDParameters;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// V-HACD settings used for every block type: voxel resolution 64 and at most 16 parts.
pub fn decomposition_params() -> VHACDParameters {
    VHACDParameters { resolution: 64, concavity: 0.01, max_convex_hulls: 16, ..VHACDParameters::default() }
}

type Cache = Mutex<HashMap<[u8; 32], Arc<OnceLock<SharedShape>>>>;

fn cache() -> &'static Cache {
    static CACHE: OnceLock<Cache> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The compound collider of a block type, in its model frame (cached by mesh hash).
pub fn block_collider(block: &BlockType) -> SharedShape {
    let cell = {
        let mut map = cache().lock().unwrap_or_else(|e| e.into_inner());
        map.entry(block.mesh_hash).or_default().clone()
    };
    cell.get_or_init(|| decompose(block)).clone()
}

fn decompose(block: &BlockType) -> SharedShape {
    let vertices: Vec<Vector> = block.mesh.vertices.clone();
    SharedShape::convex_decomposition_with_params(&vertices, &block.mesh.triangles, &decomposition_params())
}

/// Number of convex parts in a compound collider (1 for a single convex shape).
pub fn part_count(shape: &SharedShape) -> usize {
    shape.as_compound().map(|c| c.shapes().len()).unwrap_or(1)
}
