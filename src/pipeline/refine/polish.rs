//! Step 1: a block re-refined by ICP on the survey points it explains.

use crate::pose::icp::{IcpParams, refine as icp_refine};
use crate::pose::PoseModel;
use glam::Vec3;
use super::Fitted;
use super::params::RefineParams;
use super::survey::Survey;

/// Most points used to polish a block.
pub const POLISH_POINTS: usize = 800;

/// ICP effort of a polish: most points used, iterations.
#[derive(Clone, Copy, Debug)]
pub(super) struct Effort(usize, usize);

/// Polish of a block that stays.
pub(super) const POLISH: Effort = Effort(POLISH_POINTS, 12);
/// Polish of a trial type in [`retype`](super::retype::retype) (enough to compare; the winner is polished again).
pub(super) const TRIAL: Effort = Effort(300, 8);

/// Re-refines a block by ICP on the points near its posed surface (within twice the
/// tolerance).
pub(super) fn polish(survey: &Survey, model: &PoseModel, f: &mut Fitted, p: &RefineParams, effort: Effort) {
    let window = RefineParams { uav_tolerance_m: 2.0 * p.uav_tolerance_m, mbes_tolerance_m: 2.0 * p.mbes_tolerance_m, ..*p };
    let near = survey.explained(model, f.rotation(), f.position(), &window);
    if near.len() < p.min_points {
        return;
    }
    // A deterministic subset is enough for a pose that is already close.
    let stride = near.len().div_ceil(effort.0).max(1);
    let pts: Vec<Vec3> = near.iter().step_by(stride).map(|&(i, _)| survey.points[i as usize]).collect();
    let tol = p.uav_tolerance_m;
    let params = IcpParams { iterations: effort.1, trim_start: 2.0 * p.mbes_tolerance_m, trim_end: tol, huber: 0.5 * tol, coarse_points: pts.len() };
    let r = icp_refine(&model.surface, &pts, f.rotation(), f.position(), &params);
    // Keep the refined pose only when it stays close (ICP on a window cannot jump blocks).
    if r.translation.distance(f.position()) < 0.1 * model.diameter as f64 && r.inliers * 2 >= pts.len() {
        let w = f.fit.best.min(f.fit.fits.len().saturating_sub(1));
        if let Some(win) = f.fit.fits.get_mut(w) {
            win.rotation = model.symmetry.canonical(r.rotation);
            win.position = r.translation;
        }
    }
}
