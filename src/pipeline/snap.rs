//! Fits for hand corrections in the app: "snap" (ICP from a pose the user set, or from the
//! current pose after a type change) and a full fit at a clicked point (an added block).

use super::refine::{RefineParams, Survey};
use crate::pose::icp::{IcpParams, refine as icp_refine};
use crate::pose::{FitParams, PoseModel, fit_segment};
use glam::{DMat3, DVec3, Vec3};

/// A fitted pose and its figures.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapped {
    /// The type fitted.
    pub type_name: String,
    /// Rotation `world_from_block`.
    pub rotation: DMat3,
    /// Position (scene-local, like the survey's points).
    pub position: DVec3,
    /// Share of the points near the posed surface (within 3 tolerances) that lie within
    /// the tolerance.
    pub fitness: f64,
    /// RMS distance of those points to the surface (m).
    pub rmse: f64,
    /// Points within the tolerance.
    pub points: usize,
}

/// How far from the surface ICP looks for points at first (m): edits are rarely off by more.
pub const SNAP_REACH_M: f32 = 0.3;

/// ICP of `model` from the given pose against the survey points around it; `None` when
/// too few points are near.
pub fn snap(survey: &Survey, model: &PoseModel, rotation: DMat3, position: DVec3) -> Option<Snapped> {
    let p = RefineParams::default();
    let near = survey.within(position.as_vec3(), 0.5 * model.diameter + SNAP_REACH_M);
    if near.len() < p.min_points {
        return None;
    }
    let pts: Vec<Vec3> = near.iter().map(|&i| survey.points[i as usize]).collect();
    let tol = p.uav_tolerance_m;
    let params = IcpParams { iterations: 40, trim_start: SNAP_REACH_M, trim_end: tol, huber: 0.5 * tol, coarse_points: pts.len() };
    let r = icp_refine(&model.surface, &pts, rotation, position, &params);
    let rotation = model.symmetry.canonical(r.rotation);
    let (fitness, rmse, points) = figures(survey, model, rotation, r.translation, &p)?;
    Some(Snapped { type_name: model.type_name.clone(), rotation, position: r.translation, fitness, rmse, points })
}

/// A posed block's figures against the survey: (fitness = share of the points within 3
/// tolerances of the surface that lie within the tolerance, RMS distance of those (m),
/// their count); `None` when no point is within the tolerance.
pub fn figures(survey: &Survey, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> Option<(f64, f64, usize)> {
    let (explained, _) = survey.explained_and_inside(model, rotation, position, p);
    let wide = RefineParams { uav_tolerance_m: 3.0 * p.uav_tolerance_m, mbes_tolerance_m: 3.0 * p.mbes_tolerance_m, ..*p };
    let (around, _) = survey.explained_and_inside(model, rotation, position, &wide);
    if explained.is_empty() {
        return None;
    }
    let rmse = (explained.iter().map(|(_, d)| (*d as f64).powi(2)).sum::<f64>() / explained.len() as f64).sqrt();
    Some((explained.len() as f64 / around.len().max(1) as f64, rmse, explained.len()))
}

/// A full fit (PPF + ICP over `candidates`) on the points within half the largest
/// candidate's diameter of `centre`, then snapped against all points around it.
pub fn fit_at(survey: &Survey, candidates: &[&PoseModel], centre: Vec3, seed: u64) -> Option<Snapped> {
    let reach = candidates.iter().map(|m| m.diameter).fold(0.0f32, f32::max) * 0.5;
    let ball: Vec<Vec3> = survey.within(centre, reach).iter().map(|&i| survey.points[i as usize]).collect();
    let fit = fit_segment(&ball, None, candidates, &FitParams::default(), seed).ok()?;
    let w = fit.winner();
    let model = candidates.iter().find(|m| m.type_name == w.type_name)?;
    snap(survey, model, w.rotation, w.position)
}
