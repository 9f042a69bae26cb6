//! Instance segmentation precision and recall at IoU ≥ 0.5, matched one-to-one.
//!
//! Inputs are two per-point label arrays of equal length and order: the truth instance of
//! each point and the predicted one (any negative value means "no instance"). One pass
//! counts the points of every instance and of every (truth, predicted) overlap; a pair is a
//! candidate when `IoU = |t ∩ p| / |t ∪ p| ≥ 0.5` (compared exactly, in integers). Candidates
//! are matched greedily by IoU, highest first (ties by truth id, then predicted id), each
//! instance at most once. At IoU ≥ 0.5 each instance has at most one candidate partner
//! except at exactly 0.5, where the greedy order decides.
//!
//! Truth instances with fewer than [`MIN_TRUTH_POINTS`] points are left out: they are
//! counted separately, and a predicted instance matched to one is neither a true nor a
//! false positive (it leaves the precision denominator).

use super::EvalError;
use serde::Serialize;
use std::collections::HashMap;

/// Truth instances with fewer points than this are left out of precision and recall.
pub const MIN_TRUTH_POINTS: usize = 50;

/// One matched pair of instances.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InstanceMatch {
    /// The truth instance id.
    pub truth: i32,
    /// The predicted instance id.
    pub predicted: i32,
    /// Intersection over union of their point sets.
    pub iou: f64,
    /// Points in the truth instance.
    pub truth_points: usize,
    /// Points in the predicted instance.
    pub predicted_points: usize,
    /// Whether the truth instance has fewer than [`MIN_TRUTH_POINTS`] points (the pair
    /// counts neither as a true positive nor as a false positive).
    pub small: bool,
}

/// Segmentation figures of one labelled cloud.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SegmentationReport {
    /// Points compared.
    pub points: usize,
    /// Truth instances with at least [`MIN_TRUTH_POINTS`] points (the recall denominator).
    pub truth_instances: usize,
    /// Truth instances with fewer points, left out.
    pub small_truth_instances: usize,
    /// Predicted instances, all of them.
    pub predicted_instances: usize,
    /// Predicted instances matched to a small truth instance (left out of precision).
    pub predicted_on_small: usize,
    /// Matches with a truth instance of at least [`MIN_TRUTH_POINTS`] points.
    pub true_positives: usize,
    /// `true_positives / (predicted_instances − predicted_on_small)`; `None` when that is 0.
    pub precision: Option<f64>,
    /// `true_positives / truth_instances`; `None` when there are none.
    pub recall: Option<f64>,
    /// Mean IoU over the true positives; `None` when there are none.
    pub mean_iou: Option<f64>,
    /// Every match (small ones included), by truth id.
    pub matches: Vec<InstanceMatch>,
}

impl SegmentationReport {
    /// The predicted instance matched to truth instance `truth`, if any (small ones included).
    pub fn predicted_for(&self, truth: i32) -> Option<i32> {
        self.matches.iter().find(|m| m.truth == truth).map(|m| m.predicted)
    }
}

/// `a / b`, `None` when `b` is 0.
pub(crate) fn ratio(a: usize, b: usize) -> Option<f64> {
    (b > 0).then(|| a as f64 / b as f64)
}

/// Compares per-point truth and predicted instance ids (negative = none); see the module
/// notes for the definitions. Errors when the arrays differ in length.
pub fn evaluate_segmentation(truth: &[i32], predicted: &[i32]) -> Result<SegmentationReport, EvalError> {
    if truth.len() != predicted.len() {
        return Err(EvalError::LabelCount { truth: truth.len(), predicted: predicted.len() });
    }
    let mut truth_size: HashMap<i32, usize> = HashMap::new();
    let mut pred_size: HashMap<i32, usize> = HashMap::new();
    let mut overlap: HashMap<(i32, i32), usize> = HashMap::new();
    for (&t, &p) in truth.iter().zip(predicted) {
        if t >= 0 {
            *truth_size.entry(t).or_default() += 1;
        }
        if p >= 0 {
            *pred_size.entry(p).or_default() += 1;
        }
        if t >= 0 && p >= 0 {
            *overlap.entry((t, p)).or_default() += 1;
        }
    }
    // Candidates: 2·|t ∩ p| ≥ |t ∪ p| (IoU ≥ 0.5, exact).
    let mut candidates: Vec<(f64, i32, i32, usize, usize)> = Vec::new();
    for (&(t, p), &inter) in &overlap {
        let ts = truth_size.get(&t).copied().unwrap_or(0);
        let ps = pred_size.get(&p).copied().unwrap_or(0);
        let union = ts + ps - inter;
        if union > 0 && 2 * inter >= union {
            candidates.push((inter as f64 / union as f64, t, p, ts, ps));
        }
    }
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut truth_taken = std::collections::HashSet::new();
    let mut pred_taken = std::collections::HashSet::new();
    let mut matches = Vec::new();
    for (iou, t, p, ts, ps) in candidates {
        if truth_taken.contains(&t) || pred_taken.contains(&p) {
            continue;
        }
        truth_taken.insert(t);
        pred_taken.insert(p);
        matches.push(InstanceMatch { truth: t, predicted: p, iou, truth_points: ts, predicted_points: ps, small: ts < MIN_TRUTH_POINTS });
    }
    matches.sort_by_key(|m| (m.truth, m.predicted));

    let truth_instances = truth_size.values().filter(|&&n| n >= MIN_TRUTH_POINTS).count();
    let small_truth_instances = truth_size.len() - truth_instances;
    let predicted_instances = pred_size.len();
    let predicted_on_small = matches.iter().filter(|m| m.small).count();
    let tp: Vec<&InstanceMatch> = matches.iter().filter(|m| !m.small).collect();
    let true_positives = tp.len();
    let mean_iou = (!tp.is_empty()).then(|| tp.iter().map(|m| m.iou).sum::<f64>() / tp.len() as f64);
    Ok(SegmentationReport {
        points: truth.len(),
        truth_instances,
        small_truth_instances,
        predicted_instances,
        predicted_on_small,
        true_positives,
        precision: ratio(true_positives, predicted_instances - predicted_on_small),
        recall: ratio(true_positives, truth_instances),
        mean_iou,
        matches,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(sizes: &[(i32, usize)]) -> Vec<i32> {
        sizes.iter().flat_map(|&(id, n)| std::iter::repeat_n(id, n)).collect()
    }

    #[test]
    fn perfect_and_empty() {
        let t = labels(&[(1, 60), (-1, 10), (2, 70), (3, 20)]);
        let r = evaluate_segmentation(&t, &t).unwrap();
        assert_eq!((r.truth_instances, r.small_truth_instances, r.predicted_instances), (2, 1, 3));
        assert_eq!((r.true_positives, r.predicted_on_small), (2, 1));
        assert_eq!((r.precision, r.recall, r.mean_iou), (Some(1.0), Some(1.0), Some(1.0)));
        let none = vec![-1; t.len()];
        let r = evaluate_segmentation(&t, &none).unwrap();
        assert_eq!((r.precision, r.recall), (None, Some(0.0)));
        assert!(evaluate_segmentation(&t, &t[1..]).is_err());
    }

    #[test]
    fn half_overlap_matches_once() {
        // Truth 1 split into two predicted halves: both have IoU exactly 0.5, one matches.
        let t = labels(&[(1, 100)]);
        let p = labels(&[(7, 50), (8, 50)]);
        let r = evaluate_segmentation(&t, &p).unwrap();
        assert_eq!(r.true_positives, 1);
        assert_eq!(r.matches[0].iou, 0.5);
        assert_eq!(r.precision, Some(0.5));
        // 49 of 100 points: IoU 0.49 misses; the other part (0.51) matches.
        let p = labels(&[(7, 49), (8, 51)]);
        let r = evaluate_segmentation(&t, &p).unwrap();
        assert_eq!((r.true_positives, r.matches[0].predicted), (1, 8));
    }
}
