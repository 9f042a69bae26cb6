//! Step 5: a bigger type of the family fitted around a block typed as a smaller one.

use crate::pose::PoseModel;
use rayon::prelude::*;
use super::assign::called_block;
use super::{Fitted, Refit};
use super::flatness::{flatness_scale, same_family, thickness};
use super::params::RefineParams;
use super::polish::{POLISH, polish};
use super::survey::Survey;

/// `y` (fitted on the bigger types only) given `f`'s fits of the types it lacks, in model
/// order, so that the plan's per-type scores still cover every candidate.
fn with_other_types(y: &mut Fitted, f: &Fitted, models: &[&PoseModel]) {
    let winner = y.fit.winner().type_name.clone();
    let mut fits = Vec::with_capacity(models.len());
    for m in models {
        let of = |fits: &[crate::pose::TypeFit]| fits.iter().find(|t| t.type_name == m.type_name).cloned();
        if let Some(t) = of(&y.fit.fits).or_else(|| of(&f.fit.fits)) {
            fits.push(t);
        }
    }
    if let Some(best) = fits.iter().position(|t| t.type_name == winner) {
        y.fit.fits = fits;
        y.fit.best = best;
    }
}

/// The models (indices) of `f`'s family bigger than its type (same symmetry group order,
/// diameter more than 1.1 × as large): a block seen in part by MBES is often fitted as a smaller one.
fn bigger_types(models: &[&PoseModel], f: &Fitted) -> Vec<usize> {
    let Some(m) = models.get(f.model) else { return Vec::new() };
    (0..models.len()).filter(|&k| same_family(models[k], m) && models[k].diameter > 1.1 * m.diameter).collect()
}

/// The fit of a bigger type that replaces block `f` ([`RefineParams::rehypothesise_bigger`]):
/// of the `alternatives` fitted on the wider ball around it, those of a bigger type of its
/// family are polished, and the one with the most [`Survey::evidence`] replaces `f` when
/// that is more than `f`'s own, at most [`BIGGER_MAX_OTHERS_SHARE`] of its explained
/// points are other blocks' (`labels`), it shows neither observed surface inside nor
/// free space, and step 2 would not drop it as ground or as too little called block
/// (`foreground`): such a replacement used to take a right block with it (a TP4 0.05 m
/// from the truth replaced by a TP8 whose thinner-looking points were judged flat). It
/// keeps `f`'s id.
pub(super) fn bigger_fit(survey: &Survey, models: &[&PoseModel], f: &Fitted, alternatives: Vec<Fitted>, labels: &[i32], foreground: &[bool], p: &RefineParams) -> Option<Fitted> {
    let current = models.get(f.model)?;
    let (own, own_inside) = survey.explained_and_inside(current, f.rotation(), f.position(), p);
    let mut best: Option<(Fitted, f32)> = None;
    let mut bar = survey.evidence(&own, own_inside, p);
    for mut y in alternatives {
        let Some(m) = models.get(y.model) else { continue };
        if !same_family(m, current) || m.diameter <= 1.1 * current.diameter {
            continue;
        }
        polish(survey, m, &mut y, p, POLISH);
        let (e, inside) = survey.explained_and_inside(m, y.rotation(), y.position(), p);
        let others = e.iter().filter(|(i, _)| labels.get(*i as usize).is_some_and(|&l| l >= 0 && l != f.id)).count();
        let evidence = survey.evidence(&e, inside, p);
        if evidence <= bar || !p.inside_allowed(inside, e.len()) || others as f32 > BIGGER_MAX_OTHERS_SHARE * e.len() as f32 || survey.free_space_share(m, y.rotation(), y.position(), p) > p.max_free_space {
            continue;
        }
        // A replacement that step 2 would drop as ground would take the block with it.
        let called = called_block(&e, foreground);
        if p.ground_like(thickness(e.iter().map(|&(i, _)| survey.points[i as usize])) / flatness_scale(models, m, p), called, e.len()) || !p.foreground_enough(called, e.len()) {
            continue;
        }
        y.id = f.id;
        with_other_types(&mut y, f, models);
        bar = evidence;
        best = Some((y, evidence));
    }
    best.map(|b| b.0)
}

/// [`RefineParams::rehypothesise_bigger`]: each block not `checked` before and of a type
/// with a bigger one in its family gets a fit on the ball of the points within `reach`
/// that it or no block explains, when there are [`RefineParams::min_points`] of them
/// (twice that left out TP8s whose neighbours had taken most of their soundings); the
/// fits that replace their block ([`bigger_fit`]), by block id.
#[allow(clippy::too_many_arguments)]
pub(super) fn bigger_fits(
    survey: &Survey,
    models: &[&PoseModel],
    blocks: &[Fitted],
    checked: &std::collections::HashSet<i32>,
    labels: &[i32],
    foreground: &[bool],
    reach: f32,
    p: &RefineParams,
    refit: &Refit,
) -> Vec<(i32, Fitted)> {
    let is_foreground = |i: u32| foreground.get(i as usize).copied().unwrap_or(false);
    let label = |i: u32| labels.get(i as usize).copied().unwrap_or(-1);
    let mut wider: Vec<(&Fitted, Vec<u32>, Vec<usize>)> = Vec::new();
    for f in blocks {
        let bigger = bigger_types(models, f);
        if checked.contains(&f.id) || bigger.is_empty() {
            continue;
        }
        let c = f.position().as_vec3();
        let ball: Vec<u32> = survey.within(c, reach).into_iter().filter(|&i| is_foreground(i) && (label(i) < 0 || label(i) == f.id)).collect();
        if ball.len() >= p.min_points {
            wider.push((f, ball, bigger));
        }
    }
    wider
        .par_iter()
        // Only the bigger types are fitted: the others' fits could not replace the block.
        .filter_map(|(f, pts, bigger)| bigger_fit(survey, models, f, refit(pts, f.id, Some(bigger)), labels, foreground, p).map(|y| (f.id, y)))
        .collect()
}

/// A bigger type's fit replaces a block only when at most this share of the points it
/// explains are other blocks' (else it spans two blocks).
pub const BIGGER_MAX_OTHERS_SHARE: f32 = 0.2;
