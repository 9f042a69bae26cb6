//! Steps 1–3 once: polish, judge and accept blocks best first, assign points.

use crate::pose::PoseModel;
use rayon::prelude::*;
use super::Fitted;
use super::flatness::{flatness_scale, thickness};
use super::params::RefineParams;
use super::penetration::mutual_penetration;
use super::polish::{POLISH, polish};
use super::retype::{debug_types, retype};
use super::profile::StepTimes;
use super::survey::Survey;
use super::verifier::{Evidence, Verifier};

/// How many of the `explained` points the segmentation calls block points.
pub(super) fn called_block(explained: &[(u32, f32)], foreground: &[bool]) -> usize {
    explained.iter().filter(|(i, _)| foreground.get(*i as usize).copied().unwrap_or(false)).count()
}

/// What step 2 judges a posed block by; fixed once the block is polished (the survey
/// does not change), so it is worked out once per block.
#[derive(Clone, Debug, Default)]
pub(super) struct Judged {
    /// Explained points (index, distance), ascending.
    explained: Vec<(u32, f32)>,
    /// Observed points inside the solid.
    inside: usize,
    /// Share of the surface in observed free space.
    free: f32,
    /// [`thickness`] of the explained points, × the block's [`flatness_scale`].
    thickness: f32,
}

/// [`Survey::evidence`] of the block's explained points that no accepted block explains
/// (`taken`), less the penalty of the points inside it: what accepting it adds.
fn untaken_evidence(survey: &Survey, j: &Judged, taken: &[bool], p: &RefineParams) -> f32 {
    survey.evidence(j.explained.iter().filter(|(i, _)| !taken.get(*i as usize).copied().unwrap_or(false)), j.inside, p)
}

/// One round of steps 1–3: polishes, removes duplicates, assigns points. Returns the
/// accepted blocks and the label (block id) per point.
/// `seeds` (the points later rounds may seed balls from) loses the points of fits found to
/// be ground (flat), so that later rounds do not seed balls there; blocks are judged by
/// the segmentation's own call, `foreground`, which no wrong fit changes: a flat wrong fit
/// on part of a block would otherwise take the block's points out of the judgement too.
#[allow(clippy::too_many_arguments)]
pub(super) fn assign(
    survey: &Survey,
    models: &[&PoseModel],
    blocks: Vec<Fitted>,
    polished: &mut std::collections::HashSet<i32>,
    judged: &mut std::collections::HashMap<i32, Judged>,
    seeds: &mut [bool],
    foreground: &[bool],
    p: &RefineParams,
    times: &StepTimes,
) -> (Vec<Fitted>, Vec<i32>) {
    let mut blocks = blocks;
    times.time("polish + re-type", || blocks.par_iter_mut().filter(|f| !polished.contains(&f.id)).for_each(|f| {
        if let Some(m) = models.get(f.model) {
            polish(survey, m, f, p, POLISH);
        }
        if p.retype {
            let before = f.model;
            retype(survey, models, f, p);
            if std::env::var_os("BLOCKSCAN_DEBUG_RETYPE").is_some() {
                debug_types(survey, models, f, before, p);
            }
        }
    }));
    polished.extend(blocks.iter().map(|f| f.id));
    let fresh: Vec<(i32, Judged)> = times.time("judge", || blocks
        .par_iter()
        .filter(|f| !judged.contains_key(&f.id))
        .map(|f| {
            let j = models.get(f.model).map_or_else(Judged::default, |m| {
                let (explained, inside) = survey.explained_and_inside(m, f.rotation(), f.position(), p);
                let free = survey.free_space_share(m, f.rotation(), f.position(), p);
                let thickness = thickness(explained.iter().map(|&(i, _)| survey.points[i as usize])) / flatness_scale(models, m, p);
                Judged { explained, inside, free, thickness }
            });
            (f.id, j)
        })
        .collect());
    judged.extend(fresh);
    times.time("accept", || {
        let empty = Judged::default();
        let judged_of: Vec<&Judged> = blocks.iter().map(|f| judged.get(&f.id).unwrap_or(&empty)).collect();
        let mut order: Vec<usize> = (0..blocks.len()).collect();
        let weight = |k: usize| blocks[k].fit.winner().scores.fitness * judged_of[k].explained.len() as f64;
        order.sort_by(|&a, &b| weight(b).total_cmp(&weight(a)).then(blocks[a].id.cmp(&blocks[b].id)));
        let n = survey.points.len();
        let mut best: Vec<(f32, i32)> = vec![(f32::INFINITY, -1); n];
        let mut taken = vec![false; n];
        let mut accepted = Vec::new();
        // Best first by the evidence of the points no accepted block explains yet (a lazy
        // greedy: that evidence only falls as blocks are accepted, so a block whose
        // recomputed value still beats every other's last value is the best).
        let rank: Vec<usize> = order.into_iter().filter(|&k| judged_of[k].explained.len() >= p.min_points).collect();
        let mut bound: Vec<f32> = rank.iter().map(|&k| untaken_evidence(survey, judged_of[k], &taken, p)).collect();
        let mut open = vec![true; rank.len()];
        while let Some(r) = (0..rank.len()).filter(|&r| open[r]).reduce(|a, b| if bound[b] > bound[a] { b } else { a }) {
            let now = untaken_evidence(survey, judged_of[rank[r]], &taken, p);
            if now < bound[r] {
                bound[r] = now;
                continue;
            }
            open[r] = false;
            let k = rank[r];
            let j = judged_of[k];
            let e = &j.explained;
            let called = called_block(e, foreground);
            if std::env::var_os("BLOCKSCAN_DEBUG_REFINE").is_some() {
                let w = blocks[k].position();
                let mbes = e.iter().filter(|(i, _)| survey.is_mbes(*i)).count();
                let already = e.iter().filter(|(i, _)| taken[*i as usize]).count();
                eprintln!("refine: block {} at ({:.2}, {:.2}, {:.2}) fitness {:.2} explained {} mbes {} free {:.3} inside {} thickness {:.3} foreground {} taken {already}", blocks[k].id, w.x, w.y, w.z, blocks[k].fit.winner().scores.fitness, e.len(), mbes, j.free, j.inside, j.thickness, called);
            }
            let ground = p.ground_like(j.thickness, called, e.len());
            if ground {
                for &(i, _) in e {
                    if let Some(f) = seeds.get_mut(i as usize) {
                        *f = false;
                    }
                }
            }
            let rejected = if p.verify {
                let n = e.len().max(1) as f64;
                let evidence = Evidence {
                    fitness: blocks[k].fit.winner().scores.fitness,
                    thickness: j.thickness as f64,
                    inside_share: j.inside as f64 / n,
                    free: j.free as f64,
                    foreground_share: called as f64 / n,
                    mbes_share: e.iter().filter(|(i, _)| survey.is_mbes(*i)).count() as f64 / n,
                };
                !Verifier::builtin().accepts(&evidence)
            } else {
                ground || j.free > p.max_free_space || !p.inside_allowed(j.inside, e.len()) || !p.foreground_enough(called, e.len())
            };
            if rejected {
                continue;
            }
            let already = e.iter().filter(|(i, _)| taken[*i as usize]).count();
            if already as f32 > p.duplicate_share * e.len() as f32 {
                continue;
            }
            if p.max_penetration < 1.0
                && let Some(share) = accepted.iter().map(|&a| mutual_penetration(models, &blocks[k], &blocks[a], p.penetration_depth_rel)).find(|&s| s > p.max_penetration)
            {
                if std::env::var_os("BLOCKSCAN_DEBUG_REFINE").is_some() {
                    eprintln!("refine: block {} enters an accepted block ({share:.3} of the model points)", blocks[k].id);
                }
                continue;
            }
            for &(i, d) in e {
                taken[i as usize] = true;
                if d < best[i as usize].0 {
                    best[i as usize] = (d, blocks[k].id);
                }
            }
            accepted.push(k);
        }
        let labels: Vec<i32> = best.iter().map(|b| b.1).collect();
        let mut counts = std::collections::HashMap::<i32, usize>::new();
        for &l in &labels {
            if l >= 0 {
                *counts.entry(l).or_default() += 1;
            }
        }
        let keep: Vec<Fitted> = accepted.into_iter().map(|k| blocks[k].clone()).filter(|f| counts.get(&f.id).copied().unwrap_or(0) >= p.min_points).collect();
        let kept: std::collections::HashSet<i32> = keep.iter().map(|f| f.id).collect();
        let labels = labels.into_iter().map(|l| if kept.contains(&l) { l } else { -1 }).collect();
        (keep, labels)
    })
}
