//! The pose of a ball's fit that the survey picks among the alternatives.

use crate::pose::PoseModel;
use super::assign::called_block;
use super::Fitted;
use super::flatness::{flatness_scale, thickness};
use super::params::RefineParams;
use super::survey::Survey;

/// The pose of a ball's fit that refinement keeps: of the alternatives (the fit's own
/// choice first), the one explaining the most survey points no accepted block explains,
/// (and the segmentation calls block points) among those that pass the tests of step 2
/// (not ground, no observed free space or surface inside); the fit's own choice when none passes (polishing may still save it).
/// A ball holding part of a block is fitted equally well by poses that put the rest of the
/// block elsewhere; the survey around tells them apart.
pub(super) fn choose(survey: &Survey, models: &[&PoseModel], alternatives: Vec<Fitted>, labels: &[i32], foreground: &[bool], p: &RefineParams) -> Option<Fitted> {
    if alternatives.len() <= 1 {
        return alternatives.into_iter().next();
    }
    let is_block = |i: u32| foreground.get(i as usize).copied().unwrap_or(false);
    // The cheap tests first, on every alternative; the costlier ones best first.
    // (alternative, new points explained, explained points)
    type Ranked = (usize, usize, Vec<(u32, f32)>);
    let mut ranked: Vec<Ranked> = Vec::new();
    for (k, f) in alternatives.iter().enumerate() {
        let Some(m) = models.get(f.model) else { continue };
        let (e, inside) = survey.explained_and_inside(m, f.rotation(), f.position(), p);
        if e.len() < p.min_points || !p.inside_allowed(inside, e.len()) || !p.foreground_enough(called_block(&e, foreground), e.len()) {
            continue;
        }
        let new = e.iter().filter(|(i, _)| labels.get(*i as usize).is_some_and(|&l| l < 0) && is_block(*i)).count();
        ranked.push((k, new, e));
    }
    ranked.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let chosen = ranked.into_iter().find(|(k, _, e)| {
        let f = &alternatives[*k];
        models.get(f.model).is_some_and(|m| {
            !p.ground_like(thickness(e.iter().map(|&(i, _)| survey.points[i as usize])) / flatness_scale(models, m, p), called_block(e, foreground), e.len()) && survey.free_space_share(m, f.rotation(), f.position(), p) <= p.max_free_space
        })
    });
    let k = chosen.map_or(0, |c| c.0);
    alternatives.into_iter().nth(k)
}
