//! Step 1, continued: each other candidate type tried from a polished block's pose.

use crate::pose::PoseModel;
use glam::{DVec3, Vec3};
use kiddo::SquaredEuclidean;
use super::Fitted;
use super::flatness::same_family;
use super::params::RefineParams;
use super::polish::{POLISH, TRIAL, polish};
use super::survey::Survey;

/// The block as type `k` (`model`), at the block's pose: the start of a re-type trial.
fn as_type(f: &Fitted, k: usize, model: &PoseModel) -> Fitted {
    let mut trial = f.clone();
    let winner = f.fit.winner().clone();
    let slot = match trial.fit.fits.iter().position(|t| t.type_name == model.type_name) {
        Some(i) => i,
        None => {
            trial.fit.fits.push(crate::pose::TypeFit { type_name: model.type_name.clone(), ..winner.clone() });
            trial.fit.fits.len() - 1
        }
    };
    if let Some(t) = trial.fit.fits.get_mut(slot) {
        t.rotation = model.symmetry.canonical(winner.rotation);
        t.position = winner.position;
    }
    trial.fit.best = slot;
    trial.model = k;
    trial
}

/// `f` with its position scaled by `ratio` about `anchor` (its rotation kept): where a
/// type `ratio` times as large puts the surface seen around `anchor` where it was.
fn scaled_about(mut f: Fitted, anchor: DVec3, ratio: f32) -> Fitted {
    let w = f.fit.best.min(f.fit.fits.len().saturating_sub(1));
    if let Some(t) = f.fit.fits.get_mut(w) {
        t.position = anchor + (t.position - anchor) * f64::from(ratio);
    }
    f
}

/// Re-decides the type of a polished block seen mostly by MBES on every survey point
/// around it, not only its segment's: each candidate of the neighbouring sizes of its
/// shape starts from the block's pose (at its origin, and scaled about the points it
/// explains: [`RefineParams::retype_about_seen`]), is polished the same way, and wins when its
/// [`Survey::evidence`] is at least [`RETYPE_GAIN`] × the current type's, without
/// observed surface inside its solid. A segment holding part of a big block (a block
/// split by the segmentation, or seen in part by a noisy sensor) is often fitted best by
/// a smaller type of the same family; the whole block's points say otherwise. A too-big
/// type explains its neighbours' soundings loosely and swallows some of their surface,
/// which the evidence weighs against it.
pub(super) fn retype(survey: &Survey, models: &[&PoseModel], f: &mut Fitted, p: &RefineParams) {
    let Some(current) = models.get(f.model) else { return };
    let (own, own_inside) = survey.explained_and_inside(current, f.rotation(), f.position(), p);
    // Only blocks seen mostly by MBES: UAV blocks' types were right on the held-out scenes
    // (type accuracy 99–100 %), and each trial costs a polish.
    if !survey.mostly_mbes(&own) {
        return;
    }
    let mut best: Option<(Fitted, f32)> = None;
    let own_evidence = survey.evidence(&own, own_inside, p);
    let seen_centroid = own.iter().map(|&(i, _)| survey.points[i as usize].as_dvec3()).sum::<DVec3>() / own.len().max(1) as f64;
    for (k, model) in models.iter().enumerate() {
        // Only the neighbouring sizes of the same shape (same symmetry group order, diameter
        // within RETYPE_SIZE_RATIO): a part of a big block looks like a smaller block of its
        // family, not like another family.
        let ratio = model.diameter / current.diameter.max(1e-6);
        if k == f.model || !same_family(model, current) || !(1.0 / RETYPE_SIZE_RATIO..=RETYPE_SIZE_RATIO).contains(&ratio) {
            continue;
        }
        // It can only win with more evidence than points within its reach: skip it cheaply
        // when there are not that many (most blocks, whose neighbours are explained).
        let reach = model.radius + p.mbes_tolerance_m.max(p.uav_tolerance_m);
        let within = survey.tree.query(&f.position().as_vec3().to_array()).within::<SquaredEuclidean<f32>>(reach * reach).unsorted().execute();
        let bar = best.as_ref().map_or(RETYPE_GAIN * own_evidence, |b| b.1);
        if within.len() as f32 <= bar {
            continue;
        }
        // Two starts: the block's origin, and the pose scaled about the centroid of the
        // points it explains, which keeps the seen part of its surface in place (grown
        // about the origin, a bigger type pushes a seen leg end into its neighbours).
        let at_origin = as_type(f, k, model);
        let mut starts = vec![at_origin.clone()];
        if p.retype_about_seen {
            starts.push(scaled_about(at_origin, seen_centroid, ratio));
        }
        for mut trial in starts {
            polish(survey, model, &mut trial, p, TRIAL);
            let bar = best.as_ref().map_or(RETYPE_GAIN * own_evidence, |b| b.1);
            if survey.evidence_bound(model, trial.rotation(), trial.position(), p) <= bar {
                continue;
            }
            let (explained, inside) = survey.explained_and_inside(model, trial.rotation(), trial.position(), p);
            let evidence = survey.evidence(&explained, inside, p);
            if p.inside_allowed(inside, explained.len()) && evidence > bar {
                best = Some((trial, evidence));
            }
        }
    }
    if let Some((mut trial, evidence)) = best {
        if let Some(m) = models.get(trial.model) {
            polish(survey, m, &mut trial, p, POLISH);
        }
        // The winner's fitness now describes the points it explains around it.
        let w = trial.fit.best;
        if let Some(t) = trial.fit.fits.get_mut(w) {
            t.scores.fitness = t.scores.fitness.max(f.fit.winner().scores.fitness * f64::from(evidence / own_evidence.max(1.0))).min(1.0);
        }
        *f = trial;
    }
}

/// Debug (`BLOCKSCAN_DEBUG_RETYPE`): per type of the block's family, polished from the
/// block's pose, the points it explains, their kernel sum, mean distance, the points
/// inside, and the coverage of its upward surface.
pub(super) fn debug_types(survey: &Survey, models: &[&PoseModel], f: &Fitted, before: usize, p: &RefineParams) {
    let Some(current) = models.get(f.model) else { return };
    let w = f.position();
    let own = survey.explained(current, f.rotation(), w, p);
    let mbes = own.iter().filter(|(i, _)| survey.is_mbes(*i)).count();
    let mut line = format!("retype: at ({:.2}, {:.2}, {:.2}) mbes {mbes}/{} was {} now {}", w.x, w.y, w.z, own.len(), models.get(before).map_or("?", |m| m.type_name.as_str()), current.type_name);
    for (k, model) in models.iter().enumerate() {
        let ratio = model.diameter / current.diameter.max(1e-6);
        if !same_family(model, current) || !(1.0 / 1.6..=1.6).contains(&ratio) {
            continue;
        }
        let trial = if k == f.model {
            f.clone()
        } else {
            let mut t = as_type(f, k, model);
            polish(survey, model, &mut t, p, POLISH);
            t
        };
        let (e, inside) = survey.explained_and_inside(model, trial.rotation(), trial.position(), p);
        let kernel = survey.evidence(&e, 0, p);
        let sum_d: f32 = e.iter().map(|&(_, d)| d).sum();
        let pts: Vec<Vec3> = e.iter().map(|&(i, _)| survey.points[i as usize]).collect();
        let s = crate::pose::score::score(model, &pts, &survey.tree, trial.rotation(), trial.position(), p.mbes_tolerance_m, Vec3::Z, p.mbes_tolerance_m);
        let shift = trial.position().distance(w);
        line += &format!(" | {} n {} k {:.1} d {:.3} in {} vis {:.3} rmse {:.3} shift {:.3}", model.type_name, e.len(), kernel, sum_d / e.len().max(1) as f32, inside, s.visibility, s.rmse, shift);
    }
    eprintln!("{line}");
}

/// Another type replaces a block's type when its evidence is this many times the current's.
pub const RETYPE_GAIN: f32 = 1.1;
/// Types tried by [`retype`] differ in diameter by at most this factor (the catalog's
/// tetrapods step by 2^(1/3) ≈ 1.26 in size).
pub const RETYPE_SIZE_RATIO: f32 = 1.3;
/// Evidence a point observed inside a block's solid takes away (in explained points).
pub const RETYPE_INSIDE_PENALTY: f32 = 4.0;
