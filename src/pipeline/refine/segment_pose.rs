//! The pose of a segment's fit that the survey picks, before any block is accepted.

use crate::pose::PoseModel;
use super::Fitted;
use super::choose::choose;
use super::params::RefineParams;
use super::survey::Survey;

/// Of a segment's alternative poses (the fit's own choice first), the one a refinement
/// ball's fit would keep ([`choose`]) while no block is accepted yet: the pose explaining
/// the most survey points the segmentation calls block points, among those that pass the
/// tests of step 2; the fit's own choice when none passes. A segment holding part of a
/// block, or parts of two, is fitted about as well by poses that put the rest of the
/// block elsewhere; the survey around tells them apart. `p` should be calibrated.
pub fn choose_segment_pose(survey: &Survey, models: &[&PoseModel], alternatives: Vec<Fitted>, foreground: &[bool], p: &RefineParams) -> Option<Fitted> {
    let unassigned = vec![-1; survey.points.len()];
    choose(survey, models, alternatives, &unassigned, foreground, p)
}
