//! Fitting error and matching rate: how well each block's points lie on its posed mesh.
//!
//! A block's points are those labelled with its id. Each is carried into the block's model
//! frame (`rotationᵀ · (point − position)`, f64) and its distance `d` to the type's mesh
//! surface measured exactly (point-to-triangle). Fitting error = `sqrt(mean d²)` (RMSE);
//! matching rate = share of points with `d ≤ tolerance` (default
//! [`DEFAULT_FIT_TOLERANCE_M`]). These need no truth, so they also apply to real surveys.

use super::segmentation::ratio;
use super::{EvalError, PlanRole, block_types};
use crate::catalog::symmetry_check::SurfaceDistance;
use crate::catalog::Catalog;
use crate::plan::Plan;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;

/// The default matching distance (m).
pub const DEFAULT_FIT_TOLERANCE_M: f64 = 0.05;

/// The fit of one block.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BlockFit {
    /// Block id.
    pub id: u32,
    /// Block type.
    pub type_name: String,
    /// Points labelled with the block's id.
    pub points: usize,
    /// Root-mean-square point-to-surface distance (m).
    pub rmse_m: f64,
    /// Share of the points within the tolerance of the surface.
    pub matching_rate: f64,
}

/// Fit figures of a plan over a labelled cloud.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitReport {
    /// The matching distance (m).
    pub tolerance_m: f64,
    /// Blocks with at least one point.
    pub blocks_fitted: usize,
    /// Blocks without points (not in `blocks`).
    pub blocks_without_points: usize,
    /// Points of the fitted blocks.
    pub points: usize,
    /// Points labelled with an id that no block of the plan has.
    pub points_of_unknown_ids: usize,
    /// RMSE over all points of all fitted blocks (m); `None` without points.
    pub rmse_m: Option<f64>,
    /// Matching rate over all those points; `None` without points.
    pub matching_rate: Option<f64>,
    /// Mean of the per-block RMSE (m); `None` without fitted blocks.
    pub mean_block_rmse_m: Option<f64>,
    /// Mean of the per-block matching rates; `None` without fitted blocks.
    pub mean_block_matching_rate: Option<f64>,
    /// Every fitted block, in plan order.
    pub blocks: Vec<BlockFit>,
}

/// Measures the fit of every block of `plan` to the points labelled with its id.
/// `points` are relative to `origin` (survey frame = origin + point), `labels` one per
/// point (negative = none). Errors when lengths differ, the tolerance is not positive or a
/// type is not in the catalog.
pub fn evaluate_fit(
    plan: &Plan,
    catalog: &Catalog,
    origin: DVec3,
    points: &[Vec3],
    labels: &[i32],
    tolerance_m: f64,
) -> Result<FitReport, EvalError> {
    if points.len() != labels.len() {
        return Err(EvalError::PointCount { points: points.len(), labels: labels.len() });
    }
    if !(tolerance_m.is_finite() && tolerance_m > 0.0) {
        return Err(EvalError::InvalidOption { message: format!("fit tolerance must be a positive number of metres, got {tolerance_m}") });
    }
    let types = block_types(plan, catalog, PlanRole::Predicted)?;
    let mut members: HashMap<i32, Vec<usize>> = HashMap::new();
    for (i, &l) in labels.iter().enumerate() {
        if l >= 0 {
            members.entry(l).or_default().push(i);
        }
    }
    let mut surfaces: HashMap<&str, SurfaceDistance> = HashMap::new();
    for t in &types {
        if !surfaces.contains_key(t.name.as_str()) {
            let s = SurfaceDistance::new(&t.mesh).ok_or_else(|| EvalError::NoSurface { type_name: t.name.clone() })?;
            surfaces.insert(t.name.as_str(), s);
        }
    }
    let known: std::collections::HashSet<i32> = plan.blocks.iter().filter_map(|b| i32::try_from(b.id).ok()).collect();
    let points_of_unknown_ids = members.iter().filter(|(id, _)| !known.contains(id)).map(|(_, v)| v.len()).sum();

    // (block, squared distances summed, points within tolerance, points)
    let fits: Vec<Option<(BlockFit, f64, usize)>> = plan
        .blocks
        .par_iter()
        .zip(types.par_iter())
        .map(|(b, t)| {
            let idx = members.get(&i32::try_from(b.id).ok()?)?;
            let surface = surfaces.get(t.name.as_str())?;
            let r_inv = b.rotation_matrix().transpose();
            let x = b.position_vec();
            let (mut sq, mut within) = (0.0_f64, 0_usize);
            for &i in idx {
                let p = points.get(i)?;
                let local = r_inv * (origin + p.as_dvec3() - x);
                let d = surface.distance(local.as_vec3());
                sq += d * d;
                within += usize::from(d <= tolerance_m);
            }
            let n = idx.len();
            let fit = BlockFit {
                id: b.id,
                type_name: t.name.clone(),
                points: n,
                rmse_m: (sq / n as f64).sqrt(),
                matching_rate: within as f64 / n as f64,
            };
            Some((fit, sq, within))
        })
        .collect();
    let fitted: Vec<(BlockFit, f64, usize)> = fits.into_iter().flatten().collect();
    let total: usize = fitted.iter().map(|f| f.0.points).sum();
    let sq: f64 = fitted.iter().map(|f| f.1).sum();
    let within: usize = fitted.iter().map(|f| f.2).sum();
    let nb = fitted.len();
    let mean = |f: fn(&BlockFit) -> f64| (nb > 0).then(|| fitted.iter().map(|x| f(&x.0)).sum::<f64>() / nb as f64);
    Ok(FitReport {
        tolerance_m,
        blocks_fitted: nb,
        blocks_without_points: plan.blocks.len() - nb,
        points: total,
        points_of_unknown_ids,
        rmse_m: (total > 0).then(|| (sq / total as f64).sqrt()),
        matching_rate: ratio(within, total),
        mean_block_rmse_m: mean(|f| f.rmse_m),
        mean_block_matching_rate: mean(|f| f.matching_rate),
        blocks: fitted.into_iter().map(|f| f.0).collect(),
    })
}
