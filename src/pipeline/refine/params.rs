//! The tolerances and switches of refinement.

/// Tolerances and switches of refinement. Shares are fractions (0–1); `_m` values are
/// metres; `_rel` values are multiples of a block's diameter. How each default was chosen is
/// in docs/experiments.md.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineParams {
    /// A UAV point within this distance of a posed surface is explained by it (m).
    pub uav_tolerance_m: f32,
    /// Likewise for MBES points (m).
    pub mbes_tolerance_m: f32,
    /// A block whose explained points are more than this share already taken by blocks
    /// accepted before it is a duplicate and is dropped.
    pub duplicate_share: f32,
    /// Blocks keeping fewer points are dropped; segments with fewer unexplained points are
    /// not refitted (points).
    pub min_points: usize,
    /// A block with more survey points inside its solid than this share of its explained
    /// points (and more than 3) is dropped.
    pub max_inside_share: f32,
    /// The first round of step 4 also fits a ball of all points around every accepted
    /// block.
    pub rehypothesise: bool,
    /// … when more than this share of the foreground points around the block is
    /// unexplained.
    pub rehypothesise_unexplained: f32,
    /// … and always around blocks whose surroundings are mostly MBES soundings.
    pub rehypothesise_mbes: bool,
    /// Around each block whose type has a bigger one in its family, the round of step 4
    /// after the block is accepted also fits a ball of the largest type's reach, and a
    /// bigger type's fit there replaces the block when the survey says more for it
    /// ([`bigger_fit`](super::bigger::bigger_fit)).
    pub rehypothesise_bigger: bool,
    /// After the last round, a block seen mostly by MBES is turned half a step about a
    /// symmetry axis of its type where that explains its points as well and runs clearly
    /// less into the other blocks ([`untangle`](super::turn::untangle)).
    pub untangle: bool,
    /// Polished blocks may change type ([`retype`](super::retype::retype)).
    pub retype: bool,
    /// … each candidate type is tried also from the block's pose scaled about the centroid
    /// of the points it explains, not only about its origin.
    pub retype_about_seen: bool,
    /// How unexplained points are grouped into the pieces that seed step 4's balls.
    pub leftover_seeds: LeftoverSeeds,
    /// Points closer than this are linked into one component (m).
    pub component_link_m: f32,
    /// Rounds of fitting leftovers (step 4).
    pub leftover_rounds: usize,
    /// A ball of step 4 with fewer unexplained foreground points is not fitted (points).
    pub min_ball_points: usize,
    /// Pieces of unexplained points (per component and plan cell) with fewer points seed no
    /// ball (points).
    pub min_piece_points: usize,
    /// A block with more than this share of its surface in observed free space is dropped.
    pub max_free_space: f32,
    /// A block whose explained points lie closer than this to one plane (RMS distance,
    /// × the diameter, see [`Self::flatness_by_family`]) is ground, not a block.
    pub min_thickness_rel: f32,
    /// A block thinner than this (× its diameter) is ground too when the segmentation
    /// calls fewer than [`Self::ground_foreground_share`] of its explained points block
    /// points.
    pub ground_thickness_rel: f32,
    /// … see [`Self::ground_thickness_rel`] (share).
    pub ground_foreground_share: f32,
    /// Height above the observed top surface that counts as free space where the top is a
    /// UAV point (m).
    pub free_space_margin_m: f32,
    /// … where the top is an MBES sounding (m); infinite: such cells never show free space
    /// (oblique beams reach under overhanging legs).
    pub free_space_margin_mbes_m: f32,
    /// A block fewer of whose explained points than this share are called block points by
    /// the segmentation (its foreground) is ground.
    pub min_foreground_share: f32,
    /// A block with more than this share of its model points inside the solid of a block
    /// accepted before it (deeper than [`Self::penetration_depth_rel`]), or holding that
    /// share of the other's, is dropped ([`mutual_penetration`](super::mutual_penetration);
    /// 1 or more turns the test off).
    pub max_penetration: f32,
    /// … depth (× the diameter of the block entered) beyond which a point is inside.
    pub penetration_depth_rel: f32,
    /// Where the survey carries beam vectors, a point whose beam runs through a block's
    /// solid from this many tolerances off the point on counts as inside it (multiples of
    /// the sensor's tolerance).
    pub beam_start_tolerances: f32,
    /// The round of step 4 that first segments the unexplained block points afresh, where
    /// refinement is given a segmenter ([`refine_around_settled`](super::refine_around_settled));
    /// `None`: never.
    pub resegment_round: Option<usize>,
    /// A final block whose explained points lie more than this many times farther from its
    /// surface (RMS) than the survey's well-seen blocks' of its sensors lie from theirs is
    /// dropped ([`crate::pipeline::loose`]); infinite keeps all.
    pub max_loose_rel: f32,
    /// Flatness ([`Self::min_thickness_rel`], [`Self::ground_thickness_rel`]) is judged
    /// against the diameter of the next smaller candidate type of the block's family
    /// ([`flatness_scale`](super::flatness_scale)), not the fitted type's own.
    pub flatness_by_family: bool,
    /// Step 2 accepts a block by the learned verifier ([`Verifier`](super::Verifier)) instead
    /// of the rules on free space, points inside, flatness and the segmentation's block call.
    pub verify: bool,
    /// How many of the fitted type's best poses (its best vote clusters, each refined by
    /// ICP; the first is usually the fit's own pose again) each segment's fit offers beside
    /// its own; the survey picks among them before any block is accepted
    /// ([`choose_segment_pose`](super::choose_segment_pose)). 0: the fit's own only.
    pub segment_alternatives: usize,
}

/// Default of [`RefineParams::segment_alternatives`].
pub const SEGMENT_ALTERNATIVES: usize = 4;

/// Step of marching a beam through a block, × the block's diameter (the cell of its
/// surface grid).
pub const BEAM_STEP_REL: f32 = 1.0 / 32.0;

impl RefineParams {
    /// Whether `inside` points within a block's solid are few enough beside its
    /// `explained` points (at most [`Self::max_inside_share`] of them, or 3).
    pub fn inside_allowed(&self, inside: usize, explained: usize) -> bool {
        inside as f32 <= (self.max_inside_share * explained as f32).max(3.0)
    }

    /// Whether a block whose explained points have `thickness_rel` (× its diameter) and of
    /// which the segmentation calls `called_block` of `explained` block points is ground
    /// ([`Self::min_thickness_rel`], [`Self::ground_thickness_rel`]).
    pub fn ground_like(&self, thickness_rel: f32, called_block: usize, explained: usize) -> bool {
        thickness_rel < self.min_thickness_rel || (thickness_rel < self.ground_thickness_rel && (called_block as f32) < self.ground_foreground_share * explained as f32)
    }

    /// Whether enough of a block's `explained` points are ones the segmentation calls block
    /// points (`called_block`, at least [`Self::min_foreground_share`]).
    pub fn foreground_enough(&self, called_block: usize, explained: usize) -> bool {
        called_block as f32 >= self.min_foreground_share * explained as f32
    }
}

impl Default for RefineParams {
    fn default() -> Self {
        RefineParams { uav_tolerance_m: 0.05, mbes_tolerance_m: 0.1, duplicate_share: 0.5, min_points: 60, max_inside_share: 0.05, leftover_rounds: 4, min_ball_points: 80, min_piece_points: 15, leftover_seeds: LeftoverSeeds::Components, component_link_m: 0.3, retype: true, retype_about_seen: true, rehypothesise: true, rehypothesise_unexplained: 0.1, rehypothesise_mbes: true, rehypothesise_bigger: true, max_free_space: 0.1, min_thickness_rel: 0.02, ground_thickness_rel: 0.05, ground_foreground_share: 0.8, free_space_margin_m: 0.1, free_space_margin_mbes_m: f32::INFINITY, min_foreground_share: 0.5, max_penetration: 0.1, penetration_depth_rel: 0.04, beam_start_tolerances: 2.0, resegment_round: Some(1), max_loose_rel: 2.0, flatness_by_family: true, untangle: true, verify: true, segment_alternatives: SEGMENT_ALTERNATIVES }
    }
}

/// The largest [`RefineParams::min_thickness_rel`] where seeded runs are merged
/// ([`merge_runs`](super::merge_runs)), × the diameter: the runs' agreement weeds out ground
/// fits, so thinner fits may be blocks.
pub const MERGED_MIN_THICKNESS_REL: f32 = 0.02;

/// The smallest [`RefineParams::min_thickness_rel`] without the network's block / ground
/// call (the classical baseline's region growing), × the diameter: no ground call backs the
/// flatness test there. Merged runs still thin it to [`MERGED_MIN_THICKNESS_REL`]
/// ([`RefineParams::for_runs`]).
pub const NO_GROUND_CALL_MIN_THICKNESS_REL: f32 = 0.03;

impl RefineParams {
    /// These parameters where no network calls points block or ground: every explained
    /// point counts as called block ([`Self::min_foreground_share`] 0), and flat fits are
    /// ground below [`NO_GROUND_CALL_MIN_THICKNESS_REL`] at least (before [`Self::for_runs`]).
    pub fn without_ground_call(&self) -> RefineParams {
        RefineParams { min_foreground_share: 0.0, min_thickness_rel: self.min_thickness_rel.max(NO_GROUND_CALL_MIN_THICKNESS_REL), ..*self }
    }

    /// The parameters for each of `runs` seeded runs and their merge: these with the
    /// thinner ground test of [`MERGED_MIN_THICKNESS_REL`] where there are several.
    pub fn for_runs(&self, runs: usize) -> RefineParams {
        match runs {
            0 | 1 => *self,
            _ => RefineParams { min_thickness_rel: self.min_thickness_rel.min(MERGED_MIN_THICKNESS_REL), ..*self },
        }
    }
}

/// How step 4 groups unexplained foreground points before cutting them by plan cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LeftoverSeeds {
    /// By the segment they were in.
    SegmentCells,
    /// By connected components of the unexplained points themselves (the visible part of
    /// a missed block is bounded by the blocks already explaining their points).
    Components,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_the_ground_call_flat_fits_stay_ground_for_one_run_only() {
        let p = RefineParams::default();
        let thin = 0.025;
        // With the network's call a fit 2.5 % of its diameter thick is a block; without it, ground.
        assert!(!p.ground_like(thin, 100, 100));
        let classical = p.without_ground_call();
        assert!(classical.ground_like(thin, 100, 100));
        assert!(classical.foreground_enough(0, 100), "every explained point counts as called block");
        // Merged runs thin the test as they did before.
        assert!(!classical.for_runs(3).ground_like(thin, 100, 100));
        assert_eq!(classical.for_runs(1), classical);
    }
}
