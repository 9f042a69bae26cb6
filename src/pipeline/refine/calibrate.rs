//! Step 0: tolerances fitted to the survey's noise.

use crate::pose::PoseModel;
use rayon::prelude::*;
use super::Fitted;
use super::params::RefineParams;
use super::survey::Survey;

/// The σ [`calibrate`] measures on the default synthetic scenes (UAV, MBES; m): the
/// default tolerances were tuned there.
pub const REFERENCE_SIGMA_M: [f32; 2] = [0.019, 0.035];

/// The tolerances fitted to the survey's noise: per sensor, σ is estimated from the
/// distances of the points near the best blocks' surfaces (median / 0.6745 of the
/// unsigned distances within 0.15 m), and where it exceeds [`REFERENCE_SIGMA_M`] the
/// tolerance grows in proportion (never shrinks).
pub fn calibrate(survey: &Survey, models: &[&PoseModel], blocks: &[Fitted], p: &RefineParams) -> RefineParams {
    const WINDOW_M: f32 = 0.15;
    let wide = RefineParams { uav_tolerance_m: WINDOW_M, mbes_tolerance_m: WINDOW_M, ..*p };
    let mut best: Vec<&Fitted> = blocks.iter().collect();
    best.sort_by(|a, b| b.fit.winner().scores.fitness.total_cmp(&a.fit.winner().scores.fitness).then(a.id.cmp(&b.id)));
    best.truncate(60);
    let found: Vec<Vec<(u32, f32)>> = best
        .par_iter()
        .filter_map(|f| models.get(f.model).map(|m| survey.explained(m, f.rotation(), f.position(), &wide)))
        .collect();
    let mut by_sensor: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
    for (i, d) in found.into_iter().flatten() {
        let k = if survey.is_mbes(i) { 1 } else { 0 };
        by_sensor[k].push(d);
    }
    let sigma = |v: &mut Vec<f32>| -> Option<f32> {
        if v.len() < 500 {
            return None;
        }
        v.sort_by(f32::total_cmp);
        Some(v[v.len() / 2] / 0.6745)
    };
    let mut out = *p;
    if let Some(s) = sigma(&mut by_sensor[0]) {
        out.uav_tolerance_m = p.uav_tolerance_m * (s / REFERENCE_SIGMA_M[0]).max(1.0);
    }
    if let Some(s) = sigma(&mut by_sensor[1]) {
        out.mbes_tolerance_m = p.mbes_tolerance_m * (s / REFERENCE_SIGMA_M[1]).max(1.0);
    }
    if std::env::var_os("BLOCKSCAN_DEBUG_REFINE").is_some() {
        eprintln!("refine: tolerances UAV {:.3} m, MBES {:.3} m", out.uav_tolerance_m, out.mbes_tolerance_m);
    }
    out
}
