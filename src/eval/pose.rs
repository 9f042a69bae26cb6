//! Pose errors and detection precision / recall of a plan against a truth plan.
//!
//! Blocks are matched one-to-one, either
//! - by segmentation ([`Matching::Labels`]): a predicted block and a truth block are a pair
//!   when their instances (instance id = block id in labelled clouds) were matched by
//!   [`super::segmentation`] (matches with small truth instances included), or
//! - by centres ([`Matching::Centres`]): the centre of a block is its posed mesh centroid;
//!   pairs closer than [`CENTRE_MATCH_FRACTION`] × the truth type's height are candidates,
//!   matched greedily by distance, nearest first.
//!
//! Per pair, with the truth type T (height H) and the predicted type P:
//! - translation error: `|position_pred − position_truth|` (m, f64), between the model
//!   origins in the survey frame;
//! - rotation error: `min_{g ∈ G_T} angle(R_truthᵀ · R_pred · g)` (degrees), G_T the truth
//!   type's symmetry group;
//! - ADD-S: the mean, over T's surface samples `s` posed by the truth pose, of the distance
//!   to the nearest of P's surface samples posed by the predicted pose (m). P's samples are
//!   taken together with their images under P's symmetry group (the same surface, sampled
//!   symmetrically), so a pose that differs from the truth only by a symmetry of the block
//!   has ADD-S ≈ 0 (rounding), as the identical pose does;
//! - correct: ADD-S < [`ADD_S_FRACTION`] × H; strictly correct: translation error <
//!   [`STRICT_TRANSLATION_FRACTION`] × H and rotation error < [`STRICT_ROTATION_DEG`].
//!
//! Detection precision = correct pairs / predicted blocks, recall = correct pairs / truth
//! blocks (likewise for strictly correct). Beside them, the same over the visible truth
//! blocks (at least [`MIN_TRUTH_POINTS`] points, as segmentation counts): a block nothing
//! or next to nothing was measured of cannot be detected from the survey. Type accuracy = pairs with P = T / pairs.

use super::segmentation::{MIN_TRUTH_POINTS, SegmentationReport, ratio};
use super::{EvalError, PlanRole, block_types};
use crate::catalog::{BlockType, Catalog};
use crate::plan::{Block, Plan};
use glam::{DMat3, DVec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::collections::hash_map::Entry;

/// Centre matching: candidates lie closer than this × the truth type's height.
pub const CENTRE_MATCH_FRACTION: f64 = 0.5;
/// A pair is correct when ADD-S is below this × the truth type's height.
pub const ADD_S_FRACTION: f64 = 0.1;
/// Strictly correct: translation error below this × the truth type's height ...
pub const STRICT_TRANSLATION_FRACTION: f64 = 0.05;
/// ... and rotation error below this many degrees.
pub const STRICT_ROTATION_DEG: f64 = 5.0;

/// How blocks were paired.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Matching {
    /// Through the segmentation match of their instances.
    Labels,
    /// By nearest centre.
    Centres,
}

/// The errors of one matched pair.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairErrors {
    /// Truth block id.
    pub truth_id: u32,
    /// Predicted block id.
    pub predicted_id: u32,
    /// Truth type.
    pub truth_type: String,
    /// Predicted type.
    pub predicted_type: String,
    /// Height of the truth type (m), the scale of the thresholds.
    pub height_m: f64,
    /// Distance between the block positions (m).
    pub translation_m: f64,
    /// Rotation error minimised over the truth type's symmetry group (degrees).
    pub rotation_deg: f64,
    /// ADD-S (m).
    pub add_s_m: f64,
    /// ADD-S < 0.1 × height.
    pub correct: bool,
    /// Translation < 0.05 × height and rotation < 5°.
    pub strictly_correct: bool,
    /// Predicted type = truth type.
    pub type_correct: bool,
}

/// Precision and recall of one correctness criterion.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Detection {
    /// Matched pairs meeting the criterion.
    pub true_positives: usize,
    /// `true_positives / predicted blocks`; `None` without predicted blocks.
    pub precision: Option<f64>,
    /// `true_positives / truth blocks`; `None` without truth blocks.
    pub recall: Option<f64>,
}

/// Median, mean and largest value of an error over the matched pairs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Median (mean of the two middle values for an even count).
    pub median: f64,
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub max: f64,
}

impl ErrorStats {
    /// The statistics of `values`; `None` when empty.
    pub fn of(values: &[f64]) -> Option<ErrorStats> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
        let mean = v.iter().sum::<f64>() / n as f64;
        Some(ErrorStats { median, mean, max: v[n - 1] })
    }
}

/// Pose and detection figures of a plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseReport {
    /// How blocks were paired.
    pub matching: Matching,
    /// Blocks in the truth plan (the recall denominator).
    pub truth_blocks: usize,
    /// Blocks in the evaluated plan (the precision denominator).
    pub predicted_blocks: usize,
    /// Matched pairs.
    pub matched: usize,
    /// Detections with ADD-S < 0.1 × height.
    pub correct: Detection,
    /// Detections with translation < 0.05 × height and rotation < 5°.
    pub strictly_correct: Detection,
    /// Truth blocks with at least [`MIN_TRUTH_POINTS`] visible points (the truth plan's
    /// `points`); `None` when the truth plan records no points.
    pub visible_truth_blocks: Option<usize>,
    /// [`Self::correct`] over the visible truth blocks, as segmentation counts them: a
    /// predicted block paired with a block of fewer points leaves the precision
    /// denominator, and the recall denominator is the visible blocks.
    pub correct_visible: Option<Detection>,
    /// [`Self::strictly_correct`] likewise.
    pub strictly_correct_visible: Option<Detection>,
    /// Predicted blocks paired with a truth block of fewer points (left out of the
    /// visible precision); `None` when the truth plan records no points.
    pub predicted_on_small: Option<usize>,
    /// Share of matched pairs whose type is right; `None` without pairs.
    pub type_accuracy: Option<f64>,
    /// Translation errors of the pairs (mm).
    pub translation_mm: Option<ErrorStats>,
    /// Rotation errors of the pairs (degrees).
    pub rotation_deg: Option<ErrorStats>,
    /// ADD-S of the pairs (mm).
    pub add_s_mm: Option<ErrorStats>,
    /// Every pair, in truth plan order.
    pub pairs: Vec<PairErrors>,
    /// Truth blocks without a match (ids).
    pub missed: Vec<u32>,
    /// Predicted blocks without a match (ids).
    pub unmatched_predicted: Vec<u32>,
}

/// Pairs blocks (through `segmentation` when given, else by centres) and measures every
/// pair; see the module notes. Errors when a type is not in the catalog.
pub fn evaluate_pose(
    truth: &Plan,
    plan: &Plan,
    catalog: &Catalog,
    segmentation: Option<&SegmentationReport>,
) -> Result<PoseReport, EvalError> {
    let truth_types = block_types(truth, catalog, PlanRole::Truth)?;
    let pred_types = block_types(plan, catalog, PlanRole::Predicted)?;
    let (matching, pairs) = match segmentation {
        Some(seg) => (Matching::Labels, pairs_by_labels(truth, plan, seg)),
        None => (Matching::Centres, pairs_by_centres(truth, &truth_types, plan, &pred_types)),
    };

    // One sample tree per predicted type, then the pairs in parallel (truth plan order).
    let mut trees: HashMap<&str, ImmutableKdTree<f64, 3>> = HashMap::new();
    for &(_, pi) in &pairs {
        let pt = pred_types[pi];
        if let Entry::Vacant(e) = trees.entry(pt.name.as_str()) {
            e.insert(sample_tree(pt)?);
        }
    }
    let out: Vec<PairErrors> = pairs
        .par_iter()
        .filter_map(|&(ti, pi)| {
            let (tb, tt) = (&truth.blocks[ti], truth_types[ti]);
            let (pb, pt) = (&plan.blocks[pi], pred_types[pi]);
            let tree = trees.get(pt.name.as_str())?;
            Some(pair_errors(tb, tt, pb, pt, tree))
        })
        .collect();

    let mut matched_truth = vec![false; truth.blocks.len()];
    let mut matched_pred = vec![false; plan.blocks.len()];
    for &(ti, pi) in &pairs {
        matched_truth[ti] = true;
        matched_pred[pi] = true;
    }
    let missed = truth.blocks.iter().zip(&matched_truth).filter(|(_, m)| !**m).map(|(b, _)| b.id).collect();
    let unmatched_predicted = plan.blocks.iter().zip(&matched_pred).filter(|(_, m)| !**m).map(|(b, _)| b.id).collect();

    let detection = |n: usize| Detection {
        true_positives: n,
        precision: ratio(n, plan.blocks.len()),
        recall: ratio(n, truth.blocks.len()),
    };
    // Over the visible blocks (only when the truth plan says how many points each has).
    let records_points = truth.blocks.iter().any(|b| b.points > 0);
    let visible = |id: u32| truth.blocks.iter().find(|b| b.id == id).is_some_and(|b| b.points >= MIN_TRUTH_POINTS as u64);
    let visible_truth_blocks = records_points.then(|| truth.blocks.iter().filter(|b| b.points >= MIN_TRUTH_POINTS as u64).count());
    let on_small = out.iter().filter(|p| !visible(p.truth_id)).count();
    let detection_visible = |n: usize| {
        visible_truth_blocks.map(|nv| Detection { true_positives: n, precision: ratio(n, plan.blocks.len().saturating_sub(on_small)), recall: ratio(n, nv) })
    };
    let correct_visible = detection_visible(out.iter().filter(|p| p.correct && visible(p.truth_id)).count());
    let strictly_correct_visible = detection_visible(out.iter().filter(|p| p.strictly_correct && visible(p.truth_id)).count());
    let column = |f: fn(&PairErrors) -> f64| ErrorStats::of(&out.iter().map(f).collect::<Vec<_>>());
    Ok(PoseReport {
        matching,
        truth_blocks: truth.blocks.len(),
        predicted_blocks: plan.blocks.len(),
        matched: out.len(),
        correct: detection(out.iter().filter(|p| p.correct).count()),
        strictly_correct: detection(out.iter().filter(|p| p.strictly_correct).count()),
        visible_truth_blocks,
        correct_visible,
        strictly_correct_visible,
        predicted_on_small: records_points.then_some(on_small),
        type_accuracy: ratio(out.iter().filter(|p| p.type_correct).count(), out.len()),
        translation_mm: column(|p| p.translation_m * 1e3),
        rotation_deg: column(|p| p.rotation_deg),
        add_s_mm: column(|p| p.add_s_m * 1e3),
        pairs: out,
        missed,
        unmatched_predicted,
    })
}

/// The errors of one pair.
fn pair_errors(tb: &Block, tt: &BlockType, pb: &Block, pt: &BlockType, tree: &ImmutableKdTree<f64, 3>) -> PairErrors {
    let (rt, rp) = (tb.rotation_matrix(), pb.rotation_matrix());
    let (xt, xp) = (tb.position_vec(), pb.position_vec());
    let translation_m = (xp - xt).length();
    let rotation_deg = tt.symmetry.rotation_distance_deg(rt, rp);
    let add_s_m = add_s(tt, rt, xt, tree, rp, xp);
    let h = tt.height;
    PairErrors {
        truth_id: tb.id,
        predicted_id: pb.id,
        truth_type: tt.name.clone(),
        predicted_type: pt.name.clone(),
        height_m: h,
        translation_m,
        rotation_deg,
        add_s_m,
        correct: add_s_m < ADD_S_FRACTION * h,
        strictly_correct: translation_m < STRICT_TRANSLATION_FRACTION * h && rotation_deg < STRICT_ROTATION_DEG,
        type_correct: tt.name == pt.name,
    }
}

/// A k-d tree over a type's surface samples and their images under its symmetry group
/// (model frame): the same surface, sampled so that the group maps the sample set onto itself.
fn sample_tree(t: &BlockType) -> Result<ImmutableKdTree<f64, 3>, EvalError> {
    let points: Vec<[f64; 3]> = t
        .symmetry
        .rotations
        .iter()
        .flat_map(|&g| t.samples.iter().map(move |(p, _)| (g * p.as_dvec3()).to_array()))
        .collect();
    if points.is_empty() {
        return Err(EvalError::NoSamples { type_name: t.name.clone() });
    }
    ImmutableKdTree::new_from_slice(&points).map_err(|e| EvalError::Samples { type_name: t.name.clone(), message: format!("{e:?}") })
}

/// ADD-S: mean distance from the truth type's samples posed by (rt, xt) to the nearest
/// predicted sample posed by (rp, xp). Computed in the predicted model frame, where a truth
/// sample `s` lies at `rpᵀ·(rt·s + xt − xp)` (f64 throughout, so survey-size coordinates
/// lose nothing).
fn add_s(tt: &BlockType, rt: DMat3, xt: DVec3, tree: &ImmutableKdTree<f64, 3>, rp: DMat3, xp: DVec3) -> f64 {
    if tt.samples.is_empty() {
        return 0.0;
    }
    let rel = rp.transpose() * rt;
    let offset = rp.transpose() * (xt - xp);
    let sum: f64 = tt
        .samples
        .iter()
        .map(|(s, _)| {
            let q = (rel * s.as_dvec3() + offset).to_array();
            let nearest = tree.query(&q).nearest_one::<SquaredEuclidean<f64>>().execute();
            nearest.distance.max(0.0).sqrt()
        })
        .sum();
    sum / tt.samples.len() as f64
}

/// Pairs (truth index, predicted index) from the segmentation matches.
fn pairs_by_labels(truth: &Plan, plan: &Plan, seg: &SegmentationReport) -> Vec<(usize, usize)> {
    let index = |p: &Plan| p.blocks.iter().enumerate().map(|(i, b)| (b.id, i)).collect::<HashMap<u32, usize>>();
    let (ti, pi) = (index(truth), index(plan));
    let mut pairs: Vec<(usize, usize)> = seg
        .matches
        .iter()
        .filter_map(|m| {
            let t = ti.get(&u32::try_from(m.truth).ok()?)?;
            let p = pi.get(&u32::try_from(m.predicted).ok()?)?;
            Some((*t, *p))
        })
        .collect();
    pairs.sort_unstable();
    pairs
}

/// The centre of a posed block: its mesh centroid in the survey frame.
fn centre(b: &Block, centroid: DVec3) -> DVec3 {
    b.world_from_block(centroid)
}

/// Pairs (truth index, predicted index) by nearest centre within 0.5 × truth height,
/// greedy, nearest first (ties by truth index, then predicted index); truth plan order.
fn pairs_by_centres(truth: &Plan, truth_types: &[&BlockType], plan: &Plan, pred_types: &[&BlockType]) -> Vec<(usize, usize)> {
    let mut centroids: HashMap<String, DVec3> = HashMap::new();
    let mut centroid_of = |t: &BlockType| -> DVec3 {
        if let Some(&c) = centroids.get(&t.name) {
            return c;
        }
        let c = t.mesh.centroid();
        centroids.insert(t.name.clone(), c);
        c
    };
    let tc: Vec<DVec3> = truth.blocks.iter().zip(truth_types).map(|(b, t)| centre(b, centroid_of(t))).collect();
    let pc: Vec<DVec3> = plan.blocks.iter().zip(pred_types).map(|(b, t)| centre(b, centroid_of(t))).collect();
    // Predicted centres sorted by x, searched in a window per truth block.
    let mut by_x: Vec<usize> = (0..pc.len()).collect();
    by_x.sort_by(|&a, &b| pc[a].x.total_cmp(&pc[b].x));
    let xs: Vec<f64> = by_x.iter().map(|&i| pc[i].x).collect();
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (ti, (c, t)) in tc.iter().zip(truth_types).enumerate() {
        let radius = CENTRE_MATCH_FRACTION * t.height;
        let start = xs.partition_point(|&x| x < c.x - radius);
        for (&pi, &x) in by_x[start..].iter().zip(&xs[start..]) {
            if x > c.x + radius {
                break;
            }
            let d = c.distance(pc[pi]);
            if d < radius {
                candidates.push((d, ti, pi));
            }
        }
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut truth_taken = vec![false; tc.len()];
    let mut pred_taken = vec![false; pc.len()];
    let mut pairs = Vec::new();
    for (_, ti, pi) in candidates {
        if !truth_taken[ti] && !pred_taken[pi] {
            truth_taken[ti] = true;
            pred_taken[pi] = true;
            pairs.push((ti, pi));
        }
    }
    pairs.sort_unstable();
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::parametric::tetrapod;
    use crate::geom::SymmetryGroup;
    use std::path::PathBuf;

    fn one_type_catalog() -> Catalog {
        let t = BlockType::from_mesh("T", "tetrapod", None, tetrapod(2.0), Some(SymmetryGroup::tetrahedral()));
        Catalog { path: PathBuf::from("test.toml"), blocks: vec![t] }
    }

    #[test]
    fn medians() {
        assert_eq!(ErrorStats::of(&[]), None);
        let s = ErrorStats::of(&[3.0, 1.0, 2.0]).unwrap();
        assert_eq!((s.median, s.mean, s.max), (2.0, 2.0, 3.0));
        assert_eq!(ErrorStats::of(&[4.0, 1.0, 2.0, 3.0]).unwrap().median, 2.5);
    }

    #[test]
    fn centres_pair_nearest_first_within_half_a_height() {
        let catalog = one_type_catalog();
        let h = catalog.blocks[0].height;
        let at = |id, x: f64| Block::new(id, "T", DVec3::new(5e5 + x, 4e6, 0.0), DMat3::IDENTITY);
        let mut truth = Plan::new(DVec3::ZERO, "");
        truth.blocks = vec![at(1, 0.0), at(2, 0.3 * h)];
        let mut plan = Plan::new(DVec3::ZERO, "");
        // 10: nearer to truth 2 than to truth 1; 11: only within reach of truth 1.
        plan.blocks = vec![at(10, 0.25 * h), at(11, -0.45 * h), at(12, 5.0 * h)];
        let r = evaluate_pose(&truth, &plan, &catalog, None).unwrap();
        let pairs: Vec<(u32, u32)> = r.pairs.iter().map(|p| (p.truth_id, p.predicted_id)).collect();
        assert_eq!(pairs, vec![(1, 11), (2, 10)]);
        assert_eq!(r.unmatched_predicted, vec![12]);
        assert!((r.pairs[0].translation_m - 0.45 * h).abs() < 1e-9);
    }

    #[test]
    fn visible_figures_leave_out_blocks_of_few_points() {
        let catalog = one_type_catalog();
        let h = catalog.blocks[0].height;
        let at = |id, x: f64, points| {
            let mut b = Block::new(id, "T", DVec3::new(x, 0.0, 0.0), DMat3::IDENTITY);
            b.points = points;
            b
        };
        let mut truth = Plan::new(DVec3::ZERO, "");
        // Seen well, seen by 10 points, not seen at all.
        truth.blocks = vec![at(1, 0.0, 800), at(2, 3.0 * h, 10), at(3, 6.0 * h, 0)];
        let mut plan = Plan::new(DVec3::ZERO, "");
        plan.blocks = vec![at(10, 0.0, 700), at(11, 3.0 * h, 10), at(12, 9.0 * h, 300)];
        let r = evaluate_pose(&truth, &plan, &catalog, None).unwrap();
        // All blocks: 2 of 3 predicted right, 2 of 3 truth found.
        assert_eq!((r.correct.precision, r.correct.recall), (Some(2.0 / 3.0), Some(2.0 / 3.0)));
        // Visible: block 11 (on the 10-point block) leaves precision; recall is 1 of 1.
        assert_eq!((r.visible_truth_blocks, r.predicted_on_small), (Some(1), Some(1)));
        let v = r.correct_visible.unwrap();
        assert_eq!((v.true_positives, v.precision, v.recall), (1, Some(0.5), Some(1.0)));
        // A truth plan without point counts has no visible figures.
        for b in &mut truth.blocks {
            b.points = 0;
        }
        let r = evaluate_pose(&truth, &plan, &catalog, None).unwrap();
        assert_eq!((r.visible_truth_blocks, r.correct_visible), (None, None));
    }
}
