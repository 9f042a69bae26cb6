//! Fit-driven refinement: once blocks are fitted, the posed models — not the segments —
//! decide which points belong to which block.
//!
//! 0. The tolerances follow the survey's noise ([`calibrate`]).
//! 1. Each fitted block gathers the survey points within the sensor's tolerance of its
//!    posed mesh (its *explained* points) and is re-refined by ICP on them, so a block
//!    found from part of its points (a segment cut short or merged with a neighbour) ends
//!    on all of them; then each other candidate type is tried from that pose and takes
//!    over when it explains clearly more ([`retype`]).
//! 2. Blocks are accepted best first: by the evidence of the points no block accepted
//!    before explains ([`Survey::evidence`]; ties by fitness × explained points). A block with much of
//!    its surface in observed free space (above the highest survey point around it) is a
//!    wrong pose and is dropped; so is a block whose points are mostly explained by blocks
//!    already accepted (a duplicate: a block split into two segments gives two fits), and
//!    one that runs into the solid of a block already accepted. Where the soundings carry
//!    their beams (the vector to the transducer, [`crate::cloud::BEAM_FIELDS`]), a sounding
//!    whose beam runs through a block's solid counts as observed inside it, in every test
//!    and evidence: the block would have hidden it.
//! 3. Every point goes to the accepted block whose surface is nearest, within tolerance.
//! 4. Each piece of a segment left unexplained (per plan cell of half the largest block
//!    diameter) seeds a ball of that radius of unexplained points, fitted once — a second block hidden in a merged segment, or
//!    a block cut into fragments — and steps 1–3 repeat ([`RefineParams::leftover_rounds`] times:
//!    each round's balls can only take what the last round left, so a ball holding two
//!    blocks' points gives up the second one to the next round). The ball's fit offers
//!    several poses per type and the survey picks one ([`choose`]): a ball often holds only
//!    part of a block, which poses that put the rest of it elsewhere fit as well.
//!    In round [`RefineParams::resegment_round`] the network first segments the unexplained
//!    block points on their own, and each of its instances is fitted like a ball.
//!
//! 5. In the round after a block is accepted, a block typed as the smaller of its family
//!    also gets a bigger type's fit on a wider ball around it, which
//!    replaces it when the survey says more for it ([`RefineParams::rehypothesise_bigger`]).
//!
//! Blocks most of whose points the segmentation calls ground are dropped in step 2 too, and
//! so are flat ones (ground fitted by part of a block's surface), the more readily the more
//! of their points the segmentation calls ground ([`RefineParams::ground_like`]).

mod assign;
mod bigger;
mod calibrate;
mod choose;
mod flatness;
mod merge;
mod params;
mod penetration;
mod polish;
mod profile;
mod retype;
mod segment_pose;
mod survey;
mod turn;
mod verifier;

pub use bigger::BIGGER_MAX_OTHERS_SHARE;
pub use calibrate::{REFERENCE_SIGMA_M, calibrate};
pub use flatness::{flatness_scale, thickness};
pub use merge::{MergeRule, merge_runs};
pub use params::{BEAM_STEP_REL, LeftoverSeeds, MERGED_MIN_THICKNESS_REL, NO_GROUND_CALL_MIN_THICKNESS_REL, RefineParams, SEGMENT_ALTERNATIVES};
pub use penetration::mutual_penetration;
pub use polish::POLISH_POINTS;
pub use profile::{StepTime, StepTimes};
pub use segment_pose::choose_segment_pose;
pub use retype::{RETYPE_GAIN, RETYPE_INSIDE_PENALTY, RETYPE_SIZE_RATIO};
pub use survey::{Survey, TOP_CELL_M};
pub use turn::{UNTANGLE_MARGIN, UNTANGLE_TIE, half_turns};
pub use verifier::{Evidence, VERIFIER_FORMAT, Verifier};

use crate::pose::{PoseModel, SegmentFit};
use assign::assign;
use bigger::bigger_fits;
use choose::choose;
use glam::{DMat3, DVec3, Vec3};
use kiddo::SquaredEuclidean;
use rayon::prelude::*;

/// A fitted block during refinement.
#[derive(Clone, Debug)]
pub struct Fitted {
    /// Segment (and plan block) id.
    pub id: i32,
    /// Index of the winning type's model in the candidate list.
    pub model: usize,
    /// The segment fit (every type's scores; the winner's pose is updated here).
    pub fit: SegmentFit,
}

impl Fitted {
    fn rotation(&self) -> DMat3 {
        self.fit.winner().rotation
    }
    fn position(&self) -> DVec3 {
        self.fit.winner().position
    }
}

/// Refines fitted blocks against the whole survey (see the module notes). `segments`
/// are the segmentation's labels and `foreground` says which points may be block points
/// (step 4 seeds from unexplained foreground points, by segment and plan cell);
/// `refit(indices, id, None)` fits a new block on those survey points and returns its
/// plausible poses, the fit's own choice first (alternatives after it: see [`choose`])
/// ([`Refit`]). Returns the blocks and per-point labels.
pub fn refine(
    survey: &Survey,
    models: &[&PoseModel],
    blocks: Vec<Fitted>,
    segments: &[i32],
    foreground: &[bool],
    p: &RefineParams,
    refit: &Refit,
) -> (Vec<Fitted>, Vec<i32>) {
    refine_around_settled(survey, models, blocks, segments, foreground, p, refit, None, &std::collections::HashSet::new())
}

/// Fits a new block on survey points (`refit(indices, id, types)`): its plausible poses,
/// the fit's own choice first; `types`, indices into the candidate models, limits the
/// types fitted (`None`: every candidate).
pub type Refit<'a> = dyn Fn(&[u32], i32, Option<&[usize]>) -> Vec<Fitted> + Sync + 'a;

/// Segments a subset of the survey (the points where the mask is set) afresh: instances
/// as lists of point indices.
pub type Resegment<'a> = dyn Fn(&[bool]) -> Vec<Vec<u32>> + Sync + 'a;

/// [`refine`], where round [`RefineParams::resegment_round`] of step 4 segments the
/// unexplained block points afresh (`resegment`: the network on them alone, the blocks
/// accepted so far gone) and fits each instance, before the balls of what is left; and
/// where the blocks of `blocks` with ids in `settled` were refined before (by an earlier
/// run): they are judged and assigned points with the others, but not polished, re-typed
/// or challenged again (no balls around them, no bigger-type fit), so the work goes to
/// the rest of the survey.
#[allow(clippy::too_many_arguments)]
pub fn refine_around_settled(
    survey: &Survey,
    models: &[&PoseModel],
    blocks: Vec<Fitted>,
    segments: &[i32],
    foreground: &[bool],
    p: &RefineParams,
    refit: &Refit,
    resegment: Option<&Resegment>,
    settled: &std::collections::HashSet<i32>,
) -> (Vec<Fitted>, Vec<i32>) {
    refine_timed(survey, models, blocks, segments, foreground, p, refit, resegment, settled, &StepTimes::new())
}

/// [`refine_around_settled`], adding the wall-clock and CPU time of each step to `times`.
#[allow(clippy::too_many_arguments)]
pub fn refine_timed(
    survey: &Survey,
    models: &[&PoseModel],
    blocks: Vec<Fitted>,
    segments: &[i32],
    foreground: &[bool],
    p: &RefineParams,
    refit: &Refit,
    resegment: Option<&Resegment>,
    settled: &std::collections::HashSet<i32>,
    times: &StepTimes,
) -> (Vec<Fitted>, Vec<i32>) {
    let calibrated = times.time("calibrate", || calibrate(survey, models, &blocks, p));
    let p = &calibrated;
    let mut polished = settled.clone();
    let mut judged = std::collections::HashMap::new();
    let foreground: Vec<bool> = (0..survey.points.len()).map(|i| foreground.get(i).copied().unwrap_or(false)).collect();
    let mut seeds = foreground.clone();
    let (mut blocks, mut labels) = assign(survey, models, blocks, &mut polished, &mut judged, &mut seeds, &foreground, p, times);
    let reach = models.iter().map(|m| m.diameter).fold(0.0f32, f32::max) * 0.5;
    let mut next_id = blocks.iter().map(|f| f.id).chain(segments.iter().copied()).max().unwrap_or(0) + 1;
    // Blocks that had their bigger-type fit ([`RefineParams::rehypothesise_bigger`]).
    let mut checked: std::collections::HashSet<i32> = settled.clone();
    for round in 0..p.leftover_rounds {
        let balls: Vec<Vec<u32>> = times.time("leftover balls", || {
            // Step 4: the unexplained points of segments, pieces largest first; each piece
            // seeds a ball of unexplained points (fragments of one block in several segments
            // come together) that is fitted once.
            let mut pieces: std::collections::BTreeMap<(i32, i32, i32), Vec<u32>> = std::collections::BTreeMap::new();
            let unexplained: Vec<bool> = labels.iter().enumerate().map(|(i, &l)| l < 0 && seeds.get(i).copied().unwrap_or(false)).collect();
            let group: Vec<i32> = match p.leftover_seeds {
                LeftoverSeeds::SegmentCells => segments.iter().map(|&s| s.max(-1)).collect(),
                LeftoverSeeds::Components => survey.components(&unexplained, p.component_link_m),
            };
            for (i, &g) in group.iter().enumerate() {
                if !unexplained[i] {
                    continue;
                }
                let q = survey.points[i];
                let key = (g, (q.x / reach.max(0.1)).floor() as i32, (q.y / reach.max(0.1)).floor() as i32);
                pieces.entry(key).or_default().push(i as u32);
            }
            let mut pieces: Vec<Vec<u32>> = pieces.into_values().filter(|v| v.len() >= p.min_piece_points).collect();
            pieces.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
            let mut used = vec![false; survey.points.len()];
            let mut balls: Vec<Vec<u32>> = Vec::new();
            if let Some(resegment) = resegment.filter(|_| p.resegment_round == Some(round)) {
                for mut instance in times.time("resegment (within leftover balls)", || resegment(&unexplained)) {
                    instance.retain(|&i| !used[i as usize] && unexplained.get(i as usize).copied().unwrap_or(false));
                    if instance.len() < p.min_points {
                        continue;
                    }
                    for &i in &instance {
                        used[i as usize] = true;
                    }
                    instance.sort_unstable();
                    balls.push(instance);
                }
            }
            for piece in pieces {
                if piece.iter().filter(|&&i| used[i as usize]).count() * 2 > piece.len() {
                    continue;
                }
                let c = piece.iter().fold(Vec3::ZERO, |a, &i| a + survey.points[i as usize]) / piece.len() as f32;
                let found = survey.tree.query(&c.to_array()).within::<SquaredEuclidean<f32>>(reach * reach).unsorted().execute();
                let ball: Vec<u32> = found
                    .iter()
                    .map(|n| n.item)
                    .filter(|&i| labels[i as usize] < 0 && seeds.get(i as usize).copied().unwrap_or(false) && !used[i as usize])
                    .collect();
                if ball.len() < p.min_ball_points {
                    continue;
                }
                for &i in &ball {
                    used[i as usize] = true;
                }
                let mut ball = ball;
                ball.sort_unstable();
                balls.push(ball);
            }
            if round == 0 && p.rehypothesise {
                // Every accepted block also seeds a ball of all points around it: a block
                // fitted from part of its points (a wrong pose on a fragment) meets a
                // hypothesis that explains more and loses in step 2.
                for f in blocks.iter().filter(|f| !settled.contains(&f.id)) {
                    let c = f.position().as_vec3();
                    let r = 0.8 * reach;
                    let found = survey.tree.query(&c.to_array()).within::<SquaredEuclidean<f32>>(r * r).unsorted().execute();
                    let mut ball: Vec<u32> = found.iter().map(|n| n.item).filter(|&i| seeds.get(i as usize).copied().unwrap_or(false)).collect();
                    // Where the accepted blocks explain nearly everything around, there is
                    // nothing for a competing hypothesis to win.
                    let unexplained = ball.iter().filter(|&&i| labels[i as usize] < 0).count();
                    let mbes = ball.iter().filter(|&&i| survey.is_mbes(i)).count();
                    let always = p.rehypothesise_mbes && mbes * 2 > ball.len();
                    if ball.len() >= 2 * p.min_points && (always || unexplained as f32 > p.rehypothesise_unexplained * ball.len() as f32) {
                        ball.sort_unstable();
                        balls.push(ball);
                    }
                }
            }
            balls
        });
        let mut replaced_any = false;
        if p.rehypothesise_bigger {
            let replaced = times.time("bigger types", || bigger_fits(survey, models, &blocks, &checked, &labels, &seeds, reach, p, refit));
            checked.extend(blocks.iter().map(|f| f.id));
            replaced_any = !replaced.is_empty();
            for (id, y) in replaced {
                if let Some(f) = blocks.iter_mut().find(|f| f.id == id) {
                    if std::env::var_os("BLOCKSCAN_DEBUG_REFINE").is_some() {
                        eprintln!("refine: block {id} at {:.2?} replaced by {} at {:.2?}", f.position(), models.get(y.model).map_or("?", |m| m.type_name.as_str()), y.position());
                    }
                    *f = y;
                    judged.remove(&id);
                }
            }
        }
        let extra: Vec<Fitted> = times.time("ball fits", || balls.par_iter().enumerate().filter_map(|(k, pts)| {
            let r = choose(survey, models, refit(pts, next_id + k as i32, None), &labels, &foreground, p);
            if std::env::var_os("BLOCKSCAN_DEBUG_REFINE").is_some() {
                let c = pts.iter().fold(Vec3::ZERO, |a, &i| a + survey.points[i as usize]) / pts.len().max(1) as f32;
                eprintln!("refine: ball {} round {round} at ({:.2}, {:.2}, {:.2}) points {} → {}", next_id + k as i32, c.x, c.y, c.z, pts.len(), r.as_ref().map_or("no fit".to_string(), |f| format!("block at {:.2?}", f.position())));
                if std::env::var_os("BLOCKSCAN_DEBUG_BALLS").is_some() {
                    eprintln!("refine: ball {} members {:?}", next_id + k as i32, pts);
                }
            }
            r
        }).collect());
        next_id += balls.len() as i32;
        // A replaced block is judged and its points assigned again even when no ball was
        // fitted; a round that segments afresh is still to come.
        let resegment_ahead = resegment.is_some() && p.resegment_round.is_some_and(|r| r > round);
        if extra.is_empty() && !replaced_any && !resegment_ahead {
            break;
        }
        blocks.extend(extra);
        (blocks, labels) = assign(survey, models, blocks, &mut polished, &mut judged, &mut seeds, &foreground, p, times);
    }
    if p.untangle {
        times.time("untangle", || turn::untangle(survey, models, &mut blocks, p));
    }
    (blocks, labels)
}
