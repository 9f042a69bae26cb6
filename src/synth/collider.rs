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

/// Voxel resolutions tried in turn: parry's V-HACD panics on some meshes ("exiting an
/// unfinished work" in its convex hull of a degenerate voxel cluster), and another
/// resolution gives other clusters.
const RESOLUTIONS: [u32; 4] = [64, 56, 72, 48];

fn decompose(block: &BlockType) -> SharedShape {
    let vertices: Vec<Vector> = block.mesh.vertices.clone();
    for resolution in RESOLUTIONS {
        let params = VHACDParameters { resolution, ..decomposition_params() };
        if let Some(shape) = without_panic_message(|| {
            SharedShape::convex_decomposition_with_params(&vertices, &block.mesh.triangles, &params)
        }) {
            return shape;
        }
    }
    // Every decomposition failed: one convex hull (legs cannot interlock, blocks still
    // cannot pass through each other), and for a mesh without volume its bounding ball.
    if let Some(hull) = without_panic_message(|| SharedShape::convex_hull(&vertices)).flatten() {
        return hull;
    }
    let radius = vertices.iter().map(|v| v.length()).fold(0.0f32, f32::max);
    SharedShape::ball(radius.max(1e-3))
}

thread_local! {
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, turning a panic inside it into `None` without the panic message on stderr
/// (other threads' panics print as before).
fn without_panic_message<T>(f: impl FnOnce() -> T) -> Option<T> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                previous(info);
            }
        }));
    });
    let outer = QUIET.with(|q| q.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(outer));
    result.ok()
}

/// Number of convex parts in a compound collider (1 for a single convex shape).
pub fn part_count(shape: &SharedShape) -> usize {
    shape.as_compound().map(|c| c.shapes().len()).unwrap_or(1)
}
