//! Scores of a posed block against its segment.
//!
//! - **fitness**: share of the segment's points within τ of the posed mesh surface
//!   (τ from the noise level, see `FitParams::tau`);
//! - **rmse**: root-mean-square distance of all the segment's points to the surface
//!   (the fitting error of `blockscan eval`);
//! - **visibility** (coverage): of the mesh surface the sensor should see — samples whose
//!   normal faces the sensor and whose line of sight is not blocked by the block itself —
//!   the share that has a segment point nearby. Mesh surface the sensor should have seen
//!   but the cloud lacks lowers it (Vidal et al. 2018's view-dependent re-scoring, without
//!   rendering). Occlusion by neighbouring blocks is not modelled, so on a pile all types
//!   lose coverage alike;
//! - **score** = fitness · √visibility, the quantity types are ranked by.

use super::model::PoseModel;
use glam::{DMat3, DVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// At most this many mesh samples are tested for visibility.
pub const VISIBILITY_SAMPLES: usize = 1024;
/// A sample faces the sensor when `normal · view` exceeds this.
pub const FACING_COS: f32 = 0.2;

/// The scores of one pose.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Scores {
    /// Share of points within τ of the surface.
    pub fitness: f64,
    /// RMS point-to-surface distance (m).
    pub rmse: f64,
    /// Share of the surface the sensor should see that has points.
    pub visibility: f64,
    /// fitness · √visibility.
    pub score: f64,
}

/// Scores `points` (segment frame, with `tree` over them) against `model` at the pose.
/// `view` is the unit direction from the block towards the sensor; `reach` the distance
/// within which a point counts as covering a visible sample.
#[allow(clippy::too_many_arguments)]
pub fn score(
    model: &PoseModel,
    points: &[Vec3],
    tree: &ImmutableKdTree<f32, 3>,
    rotation: DMat3,
    translation: DVec3,
    tau: f32,
    view: Vec3,
    reach: f32,
) -> Scores {
    if points.is_empty() {
        return Scores::default();
    }
    let rt = rotation.transpose();
    let mut inside = 0usize;
    let mut sum2 = 0.0f64;
    for p in points {
        let x = (rt * (p.as_dvec3() - translation)).as_vec3();
        let d = model.surface.distance(x);
        if d <= tau {
            inside += 1;
        }
        sum2 += f64::from(d) * f64::from(d);
    }
    let fitness = inside as f64 / points.len() as f64;
    let rmse = (sum2 / points.len() as f64).sqrt();

    let view_in_block = (rt * view.as_dvec3()).as_vec3();
    let stride = model.samples.len().div_ceil(VISIBILITY_SAMPLES).max(1);
    let lift = 0.002 * model.diameter;
    let (mut visible, mut covered) = (0usize, 0usize);
    for (s, n) in model.samples.iter().step_by(stride) {
        if n.dot(view_in_block) <= FACING_COS {
            continue;
        }
        if model.surface.ray_hits(*s + *n * lift, view_in_block, 2.0 * model.diameter) {
            continue;
        }
        visible += 1;
        let w = (rotation * s.as_dvec3() + translation).as_vec3();
        let nn = tree.query(&w.to_array()).nearest_one::<SquaredEuclidean<f32>>().execute();
        if nn.distance <= reach * reach {
            covered += 1;
        }
    }
    let visibility = if visible > 0 { covered as f64 / visible as f64 } else { 0.0 };
    Scores { fitness, rmse, visibility, score: fitness * visibility.sqrt() }
}
