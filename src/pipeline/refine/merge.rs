//! Seeded runs merged into one set of blocks.

use crate::pose::PoseModel;
use glam::DVec3;
use super::assign::assign;
use super::calibrate::calibrate;
use super::Fitted;
use super::params::RefineParams;
use super::survey::Survey;

/// How [`merge_runs`] keeps the blocks of several seeded runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MergeRule {
    /// Blocks of two runs whose origins lie within this distance are the same block (m).
    pub match_m: f32,
    /// A block is kept when at least this many runs found it …
    pub min_votes: usize,
    /// … or when its own run assigned it at least this many points.
    pub alone_min_points: usize,
}

impl MergeRule {
    /// The rule for `runs` runs: blocks within 0.5 m in a majority of them, or in one run
    /// with 200 points.
    pub fn majority(runs: usize) -> MergeRule {
        MergeRule { match_m: 0.5, min_votes: runs / 2 + 1, alone_min_points: 200 }
    }
}

/// Merges the results of several refinements of one survey with different seeds
/// (`runs`: each run's blocks and point labels): blocks that enough runs agree on, or
/// that carry enough points alone ([`MergeRule`]), are judged together by step 2 (the
/// best explained first, duplicates out), which also assigns the points. Block ids are
/// made unique across runs. Blocks of later runs with ids in `settled` are the first
/// run's, taken over unchanged ([`refine_around_settled`](super::refine_around_settled)): they vote but are not
/// candidates again.
pub fn merge_runs(
    survey: &Survey,
    models: &[&PoseModel],
    runs: Vec<(Vec<Fitted>, Vec<i32>)>,
    foreground: &[bool],
    p: &RefineParams,
    rule: &MergeRule,
    settled: &std::collections::HashSet<i32>,
) -> (Vec<Fitted>, Vec<i32>) {
    let positions: Vec<Vec<DVec3>> = runs.iter().map(|(blocks, _)| blocks.iter().map(Fitted::position).collect()).collect();
    let mut candidates = Vec::new();
    let mut offset = 0i32;
    for (r, (blocks, labels)) in runs.into_iter().enumerate() {
        let mut counts = std::collections::HashMap::<i32, usize>::new();
        for &l in &labels {
            if l >= 0 {
                *counts.entry(l).or_default() += 1;
            }
        }
        let top = blocks.iter().map(|f| f.id).max().unwrap_or(0);
        for mut f in blocks {
            if r > 0 && settled.contains(&f.id) {
                continue;
            }
            let at = f.position();
            let votes = positions.iter().enumerate().filter(|&(s, other)| s == r || other.iter().any(|q| q.distance(at) < f64::from(rule.match_m))).count();
            let points = counts.get(&f.id).copied().unwrap_or(0);
            if votes >= rule.min_votes || points >= rule.alone_min_points {
                f.id += offset;
                candidates.push(f);
            }
        }
        offset += top + 1;
    }
    let calibrated = calibrate(survey, models, &candidates, p);
    // Every candidate was polished (and re-typed) in its own run.
    let mut polished: std::collections::HashSet<i32> = candidates.iter().map(|f| f.id).collect();
    let mut judged = std::collections::HashMap::new();
    let foreground: Vec<bool> = (0..survey.points.len()).map(|i| foreground.get(i).copied().unwrap_or(false)).collect();
    let mut seeds = foreground.clone();
    assign(survey, models, candidates, &mut polished, &mut judged, &mut seeds, &foreground, &calibrated, &super::StepTimes::new())
}
