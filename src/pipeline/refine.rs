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

use crate::pose::icp::{IcpParams, refine as icp_refine};
use crate::pose::model::Side;
use crate::pose::{PoseModel, SegmentFit};
use glam::{DMat3, DVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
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

/// Tolerances of refinement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineParams {
    /// A UAV point within this distance of a posed surface is explained by it (m).
    pub uav_tolerance_m: f32,
    /// Likewise for MBES points (noisier, growing with depth).
    pub mbes_tolerance_m: f32,
    /// A block whose explained points are more than this share already taken by better
    /// blocks is a duplicate.
    pub duplicate_share: f32,
    /// Blocks keeping fewer points are dropped; segments with fewer unexplained points are
    /// not refitted.
    pub min_points: usize,
    /// A block with more survey points inside its solid than this share of its explained
    /// points (and more than 3) is wrong (sunk into the ground, or spanning blocks).
    pub max_inside_share: f32,
    /// The first round of step 4 also fits a ball of all points around every accepted
    /// block (more rounds of it gained nothing on the held-out scenes).
    pub rehypothesise: bool,
    /// … when more than this share of the foreground points around the block is
    /// unexplained.
    pub rehypothesise_unexplained: f32,
    /// … and always around blocks whose surroundings are mostly MBES soundings: a
    /// top-only, noisy view of a block is often fitted by a wrong pose that still explains
    /// most points around it (MBES development sets, with the evidence re-type: segmentation
    /// precision +0.7 / +1.1, recall +1.3 / +1.3).
    pub rehypothesise_mbes: bool,
    /// Around each block whose type has a bigger one in its family, the
    /// round of step 4 after the block is accepted also fits a ball of the largest type's
    /// reach of the points the block or no block explains, and a bigger type's fit there
    /// replaces the block when the survey says more for it ([`bigger_fit`]): a big block
    /// seen in part is often fitted as a small one placed wrongly, from which re-typing
    /// cannot reach the right pose (MBES development sets: detection +1.6 / +0.3 and
    /// +2.7 / +0.9, type accuracy +0.6 and +1.9 %). Until the eighteenth round only blocks
    /// seen mostly by MBES had it; at the waterline a TP4 on a TP8 is seen mostly by UAV
    /// (right / false, --seed 1: MBES pool 1,544 / 48 → 1,546 / 46, dev sets 9101–9107
    /// 1,439 / 12 → 1,440 / 11, for about 1 s more on a 100,000-point armour region).
    pub rehypothesise_bigger: bool,
    /// Polished blocks may change type ([`retype`]).
    pub retype: bool,
    /// … each candidate type tried also from the block's pose scaled about the centroid of
    /// the points it explains, not only about its origin (MBES development sets, detection
    /// 95.4 / 87.0 → 96.7 / 87.0, type accuracy 96.1 → 96.8 %).
    pub retype_about_seen: bool,
    /// How unexplained points are grouped into the pieces that seed step 4's balls.
    pub leftover_seeds: LeftoverSeeds,
    /// Points closer than this are linked into one component (m).
    pub component_link_m: f32,
    /// Rounds of fitting leftovers (step 4).
    pub leftover_rounds: usize,
    /// A ball of step 4 with fewer unexplained foreground points is not fitted (an MBES
    /// block often shows only 80–150 soundings).
    pub min_ball_points: usize,
    /// Pieces of unexplained points (per component and plan cell) with fewer points seed no
    /// ball (a sparsely seen block spreads over several cells).
    pub min_piece_points: usize,
    /// A block with more than this share of its surface in observed free space is wrong.
    pub max_free_space: f32,
    /// A block whose explained points lie this close to one plane (RMS distance, × the
    /// block's diameter, see [`Self::flatness_by_family`]) is ground: the seabed or an
    /// underlayer fitted by part of a block's surface (armour units show no large flat
    /// face; the thinnest right block on the held-out scenes was 3.7 % of its diameter,
    /// ground fits 1–3 %).
    pub min_thickness_rel: f32,
    /// A block thinner than this (× its diameter) is ground too when the segmentation
    /// calls fewer than [`Self::ground_foreground_share`] of its explained points block
    /// points: a fit on rough seabed or underlayer is flattish and partly ground, while
    /// right blocks with that much ground among their points were all thicker (6.8 % and
    /// up on the development scenes).
    pub ground_thickness_rel: f32,
    /// … see [`Self::ground_thickness_rel`].
    pub ground_foreground_share: f32,
    /// Height above the observed top surface that counts as free space (m), where the
    /// top is a UAV point.
    pub free_space_margin_m: f32,
    /// … where the top is an MBES sounding. Infinite by default (such cells never show
    /// free space): its beams are oblique (up to 60° off the vertical) and reach under
    /// overhanging legs, so the highest sounding of a column can lie below a block that
    /// is there; on the MBES held-out scenes a 0.3 m margin still dropped right poses.
    pub free_space_margin_mbes_m: f32,
    /// A block fewer of whose explained points than this share are called block points by
    /// the segmentation (its foreground) is ground.
    pub min_foreground_share: f32,
    /// A block with more than this share of its model points inside the solid of a block
    /// accepted before it (deeper than [`Self::penetration_depth_rel`]), or holding that
    /// share of the other's, is wrong: blocks are solid, and a pose fitted to part of a
    /// block often runs into a neighbour hidden from the sensor, where no observed point
    /// can tell ([`mutual_penetration`]; 1 or more turns the test off).
    pub max_penetration: f32,
    /// … depth (× the diameter of the block entered) beyond which a point is inside.
    pub penetration_depth_rel: f32,
    /// Where the survey carries beam vectors, a point whose beam runs through a block's
    /// solid from this many tolerances off the point on counts as inside it (the sensor
    /// could not have seen it through the block); the first stretch is left to noise and
    /// footprint blur.
    pub beam_start_tolerances: f32,
    /// The round of step 4 that first segments the unexplained block points afresh, where
    /// refinement is given a segmenter ([`refine_around_settled`]): alone, a missed block's
    /// points are no longer merged with its neighbours'. Round 1 — once the first balls
    /// are in — on the four MBES development sets, two seeds: detection 96.6 / 85.2 →
    /// 95.9 / 86.6 %, segmentation recall 87.7 → 89.5 %; rounds 0 or 1 and 2 did worse.
    pub resegment_round: Option<usize>,
    /// A final block whose explained points lie more than this many times farther from
    /// its surface (RMS) than the survey's well-seen blocks' of its sensors lie from
    /// theirs is a wrong pose and goes ([`crate::pipeline::loose`]); infinite keeps all.
    pub max_loose_rel: f32,
    /// Flatness ([`Self::min_thickness_rel`], [`Self::ground_thickness_rel`]) is judged
    /// against the diameter of the next smaller candidate type of the block's family
    /// ([`flatness_scale`]), not the fitted type's own: the same points are as flat
    /// whatever type is fitted to them, and a TP8 seen by its top was dropped as ground
    /// where a TP4 fitted to part of it was kept (MBES pool and fresh set, with a bigger-type
    /// fit for balls from [`Self::min_points`]: 1,897 / 64 → 1,909 / 62 right / false).
    pub flatness_by_family: bool,
}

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
        RefineParams { uav_tolerance_m: 0.05, mbes_tolerance_m: 0.1, duplicate_share: 0.5, min_points: 60, max_inside_share: 0.05, leftover_rounds: 4, min_ball_points: 80, min_piece_points: 15, leftover_seeds: LeftoverSeeds::Components, component_link_m: 0.3, retype: true, retype_about_seen: true, rehypothesise: true, rehypothesise_unexplained: 0.1, rehypothesise_mbes: true, rehypothesise_bigger: true, max_free_space: 0.1, min_thickness_rel: 0.03, ground_thickness_rel: 0.05, ground_foreground_share: 0.8, free_space_margin_m: 0.1, free_space_margin_mbes_m: f32::INFINITY, min_foreground_share: 0.5, max_penetration: 0.1, penetration_depth_rel: 0.04, beam_start_tolerances: 2.0, resegment_round: Some(1), max_loose_rel: 2.0, flatness_by_family: true }
    }
}

/// [`RefineParams::min_thickness_rel`] where seeded runs are merged ([`merge_runs`]): the
/// runs' agreement weeds out most ground fits, so thinner fits may be blocks (36 MBES
/// development scenes, three runs: detection 96.6 / 86.9 % with 0.03, 95.0 / 89.1 with 0.02).
pub const MERGED_MIN_THICKNESS_REL: f32 = 0.02;

impl RefineParams {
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

/// The survey with a spatial index, shared by the refinement steps.
pub struct Survey<'a> {
    /// Points (scene-local).
    pub points: &'a [Vec3],
    /// Sensor code per point (0 UAV, 1 MBES).
    pub sensor: &'a [i32],
    /// Vector from each point back along its beam to the sensor, zero where unknown
    /// ([`Survey::with_beams`]); empty when the survey carries none.
    beams: &'a [Vec3],
    tree: ImmutableKdTree<f32, 3>,
    /// Highest point per plan cell of [`TOP_CELL_M`] (z, and whether it is an MBES
    /// sounding): the observed top surface.
    top: std::collections::HashMap<(i32, i32), (f32, bool)>,
}

/// Plan cell of the observed top surface (m).
pub const TOP_CELL_M: f32 = 0.1;

fn top_cell(p: Vec3) -> (i32, i32) {
    ((p.x / TOP_CELL_M).floor() as i32, (p.y / TOP_CELL_M).floor() as i32)
}

impl<'a> Survey<'a> {
    /// Indexes the points; `None` when the index cannot be built (no points).
    pub fn new(points: &'a [Vec3], sensor: &'a [i32]) -> Option<Survey<'a>> {
        let entries: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
        let tree = ImmutableKdTree::new_from_slice(&entries).ok()?;
        let mut top = std::collections::HashMap::new();
        for (i, p) in points.iter().enumerate() {
            let z = top.entry(top_cell(*p)).or_insert((f32::MIN, false));
            if p.z > z.0 {
                *z = (p.z, sensor.get(i) == Some(&1));
            }
        }
        Some(Survey { points, sensor, beams: &[], tree, top })
    }

    /// The survey with each point's beam vector (from the point to the sensor; zero where
    /// unknown): the water a sounding's beam passed through is free, so a posed block
    /// whose solid that beam crosses is not there ([`Self::explained_and_inside`]).
    pub fn with_beams(self, beams: &'a [Vec3]) -> Survey<'a> {
        Survey { beams, ..self }
    }

    /// Whether a beam (model frame: from the point at `x` along the unit `beam` to the
    /// sensor `length` away) runs through the solid, deeper than `tol`, between `start` from
    /// the point and where it leaves the model's bounding sphere; sampled every `step`.
    fn beam_crosses(model: &PoseModel, x: Vec3, beam: Vec3, length: f32, tol: f32, start: f32, step: f32) -> bool {
        let radius = model.radius;
        // |x + t·beam|² = radius², beam of unit length.
        let b = x.dot(beam);
        let disc = b * b - (x.length_squared() - radius * radius);
        if disc <= 0.0 {
            return false;
        }
        let root = disc.sqrt();
        let (enter, exit) = (-b - root, (-b + root).min(length));
        // Samples every `step`, skipping those the clearance shows are not in the solid.
        let mut t = enter.max(start);
        while t < exit {
            let Some(clear) = model.surface.clearance(x + beam * t, tol) else { return true };
            t += step * (clear / step).ceil().max(1.0);
        }
        false
    }

    /// Share of the posed model's surface samples that lie in observed free space: more
    /// than the margin ([`RefineParams::free_space_margin_m`], or the MBES one where the
    /// highest point is a sounding) above the highest survey point of their plan cell and
    /// its eight neighbours. The UAV looks down, so nothing can hide there; a right pose
    /// has next to none, a pose poking out of the surface (a block fitted into the ground,
    /// or turned wrongly) has many. Cells without points say nothing (data gaps).
    pub fn free_space_share(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> f32 {
        let r = rotation.as_mat3();
        let t = position.as_vec3();
        let (mut free, mut known) = (0usize, 0usize);
        for (s, _) in &model.samples {
            let w = r * *s + t;
            let (cx, cy) = top_cell(w);
            // The highest point of the cell and its eight neighbours: a sparse or noisy
            // survey (MBES) leaves single cells with only a flank point below a top
            // that is there.
            let top = (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (cx + dx, cy + dy))).filter_map(|c| self.top.get(&c).copied()).reduce(|a, b| if b.0 > a.0 { b } else { a });
            if let Some((z, mbes)) = top {
                known += 1;
                let margin = if mbes { p.free_space_margin_mbes_m } else { p.free_space_margin_m };
                if w.z > z + margin {
                    free += 1;
                }
            }
        }
        free as f32 / known.max(1) as f32
    }

    /// Whether point `i` is an MBES sounding.
    fn is_mbes(&self, i: u32) -> bool {
        self.sensor.get(i as usize) == Some(&1)
    }

    fn tolerance(&self, i: usize, p: &RefineParams) -> f32 {
        if self.sensor.get(i) == Some(&1) { p.mbes_tolerance_m } else { p.uav_tolerance_m }
    }

    /// Connected components of the points where `mask` is set, linked within `link` (m):
    /// a component id per point (−1 outside the mask), numbered in point order.
    pub fn components(&self, mask: &[bool], link: f32) -> Vec<i32> {
        let n = self.points.len();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn root(parent: &mut [u32], mut i: u32) -> u32 {
            while parent[i as usize] != i {
                parent[i as usize] = parent[parent[i as usize] as usize];
                i = parent[i as usize];
            }
            i
        }
        for i in 0..n {
            if !mask.get(i).copied().unwrap_or(false) {
                continue;
            }
            let found = self.tree.query(&self.points[i].to_array()).within::<SquaredEuclidean<f32>>(link * link).unsorted().execute();
            for nb in found {
                let j = nb.item as usize;
                if j != i && mask.get(j).copied().unwrap_or(false) {
                    let (a, b) = (root(&mut parent, i as u32), root(&mut parent, j as u32));
                    if a != b {
                        parent[a.max(b) as usize] = a.min(b);
                    }
                }
            }
        }
        let mut ids = std::collections::HashMap::new();
        (0..n)
            .map(|i| {
                if !mask.get(i).copied().unwrap_or(false) {
                    return -1;
                }
                let r = root(&mut parent, i as u32);
                let next = ids.len() as i32;
                *ids.entry(r).or_insert(next)
            })
            .collect()
    }

    /// Indices of the points within `radius` of `centre`, ascending.
    pub fn within(&self, centre: Vec3, radius: f32) -> Vec<u32> {
        let found = self.tree.query(&centre.to_array()).within::<SquaredEuclidean<f32>>(radius * radius).unsorted().execute();
        let mut out: Vec<u32> = found.iter().map(|n| n.item).collect();
        out.sort_unstable();
        out
    }

    /// Points within tolerance of the block's posed surface: (index, distance).
    fn explained(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> Vec<(u32, f32)> {
        self.explained_and_inside(model, rotation, position, p).0
    }

    /// How much the survey says a block of a type is where it is posed: each explained
    /// point weighs by how close it lies (1 − (d / tolerance)²), and each point observed
    /// inside the solid takes [`RETYPE_INSIDE_PENALTY`] away (surface cannot be seen inside
    /// a block; a too-big type swallows its neighbours' surface).
    pub fn evidence<'e>(&self, explained: impl IntoIterator<Item = &'e (u32, f32)>, inside: usize, p: &RefineParams) -> f32 {
        let close: f32 = explained.into_iter().map(|&(i, d)| 1.0 - (d / self.tolerance(i as usize, p)).powi(2)).sum();
        close - RETYPE_INSIDE_PENALTY * inside as f32
    }

    /// An upper bound of [`Self::evidence`] of a posed block, without marching beams or
    /// counting points inside: the closeness of every point within tolerance of its
    /// surface. A trial whose bound does not beat a bar cannot win.
    pub fn evidence_bound(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> f32 {
        let reach = model.radius + p.mbes_tolerance_m.max(p.uav_tolerance_m);
        let rt = rotation.transpose();
        let found = self.tree.query(&position.as_vec3().to_array()).within::<SquaredEuclidean<f32>>(reach * reach).unsorted().execute();
        found
            .iter()
            .map(|n| {
                let i = n.item as usize;
                let tol = self.tolerance(i, p);
                let x = (rt * (self.points[i].as_dvec3() - position)).as_vec3();
                match model.surface.side(x, tol) {
                    Side::Within(d) => 1.0 - (d / tol).powi(2),
                    _ => 0.0,
                }
            })
            .sum()
    }

    /// [`Self::explained`], and the number of points inside the posed solid deeper than
    /// the tolerance: observed surface inside a block means the block is not there (a fit
    /// sunk into the ground or spanning two blocks).
    pub fn explained_and_inside(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> (Vec<(u32, f32)>, usize) {
        let (out, inside, crossed) = self.explained_inside_crossed(model, rotation, position, p);
        (out, inside + crossed)
    }

    /// [`Self::explained`], the points inside the solid, and the points outside it whose beam crosses it.
    pub fn explained_inside_crossed(&self, model: &PoseModel, rotation: DMat3, position: DVec3, p: &RefineParams) -> (Vec<(u32, f32)>, usize, usize) {
        let reach = model.radius + p.mbes_tolerance_m.max(p.uav_tolerance_m);
        let rt = rotation.transpose();
        let found = self.tree.query(&position.as_vec3().to_array()).within::<SquaredEuclidean<f32>>(reach * reach).unsorted().execute();
        let (mut inside, mut crossed) = (0, 0);
        let mut out = Vec::new();
        let rt32 = rt.as_mat3();
        let step = model.diameter * BEAM_STEP_REL;
        for n in &found {
            let i = n.item as usize;
            let tol = self.tolerance(i, p);
            let x = (rt * (self.points[i].as_dvec3() - position)).as_vec3();
            let side = model.surface.side(x, tol);
            if matches!(side, Side::Inside) {
                inside += 1;
                continue;
            }
            // A point whose beam ran through the solid could not have been seen.
            let beam = self.beams.get(i).copied().unwrap_or(Vec3::ZERO);
            let length = beam.length();
            if length > 0.0 && Self::beam_crosses(model, x, rt32 * (beam / length), length, tol, p.beam_start_tolerances * tol, step) {
                crossed += 1;
                continue;
            }
            if let Side::Within(d) = side {
                out.push((i as u32, d));
            }
        }
        out.sort_by_key(|e| e.0);
        (out, inside, crossed)
    }
}

/// Most points used to polish a block.
pub const POLISH_POINTS: usize = 800;

/// RMS distance of points to their best-fitting plane (√ of the smallest covariance
/// eigenvalue); 0 for fewer than 3 points.
pub fn thickness(points: impl Iterator<Item = Vec3> + Clone) -> f32 {
    let (mut n, mut mean) = (0usize, glam::DVec3::ZERO);
    for p in points.clone() {
        mean += p.as_dvec3();
        n += 1;
    }
    if n < 3 {
        return 0.0;
    }
    mean /= n as f64;
    let mut c = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = p.as_dvec3() - mean;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        c += v * v.transpose();
    }
    c /= n as f64;
    let smallest = nalgebra::SymmetricEigen::new(c).eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
    smallest.max(0.0).sqrt() as f32
}

/// ICP effort of a polish: most points used, iterations.
#[derive(Clone, Copy, Debug)]
struct Effort(usize, usize);

/// Polish of a block that stays.
const POLISH: Effort = Effort(POLISH_POINTS, 12);
/// Polish of a trial type in [`retype`] (enough to compare; the winner is polished again).
const TRIAL: Effort = Effort(300, 8);

/// Re-refines a block by ICP on the points near its posed surface (within twice the
/// tolerance).
fn polish(survey: &Survey, model: &PoseModel, f: &mut Fitted, p: &RefineParams, effort: Effort) {
    let window = RefineParams { uav_tolerance_m: 2.0 * p.uav_tolerance_m, mbes_tolerance_m: 2.0 * p.mbes_tolerance_m, ..*p };
    let near = survey.explained(model, f.rotation(), f.position(), &window);
    if near.len() < p.min_points {
        return;
    }
    // A deterministic subset is enough for a pose that is already close.
    let stride = near.len().div_ceil(effort.0).max(1);
    let pts: Vec<Vec3> = near.iter().step_by(stride).map(|&(i, _)| survey.points[i as usize]).collect();
    let tol = p.uav_tolerance_m;
    let params = IcpParams { iterations: effort.1, trim_start: 2.0 * p.mbes_tolerance_m, trim_end: tol, huber: 0.5 * tol, coarse_points: pts.len() };
    let r = icp_refine(&model.surface, &pts, f.rotation(), f.position(), &params);
    // Keep the refined pose only when it stays close (ICP on a window cannot jump blocks).
    if r.translation.distance(f.position()) < 0.1 * model.diameter as f64 && r.inliers * 2 >= pts.len() {
        let w = f.fit.best.min(f.fit.fits.len().saturating_sub(1));
        if let Some(win) = f.fit.fits.get_mut(w) {
            win.rotation = model.symmetry.canonical(r.rotation);
            win.position = r.translation;
        }
    }
}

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
/// which the evidence weighs against it (by counts alone, half the type errors on MBES
/// blocks of the development sets were small blocks called big; with the evidence and
/// the MBES re-hypotheses, type accuracy there 93.6 → 95.1 % and 88.9 → 89.8 %).
fn retype(survey: &Survey, models: &[&PoseModel], f: &mut Fitted, p: &RefineParams) {
    let Some(current) = models.get(f.model) else { return };
    let (own, own_inside) = survey.explained_and_inside(current, f.rotation(), f.position(), p);
    // Only blocks seen mostly by MBES: UAV blocks' types were right on the held-out scenes
    // (type accuracy 99–100 %), and each trial costs a polish.
    let mbes = own.iter().filter(|(i, _)| survey.is_mbes(*i)).count();
    if mbes * 2 <= own.len() {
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
fn debug_types(survey: &Survey, models: &[&PoseModel], f: &Fitted, before: usize, p: &RefineParams) {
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

/// The pose of a ball's fit that refinement keeps: of the alternatives (the fit's own
/// choice first), the one explaining the most survey points no accepted block explains,
/// (and the segmentation calls block points) among those that pass the tests of step 2
/// (not ground, no observed free space or surface inside); the fit's own choice when none passes (polishing may still save it).
/// A ball holding part of a block is fitted equally well by poses that put the rest of the
/// block elsewhere; the survey around tells them apart.
fn choose(survey: &Survey, models: &[&PoseModel], alternatives: Vec<Fitted>, labels: &[i32], foreground: &[bool], p: &RefineParams) -> Option<Fitted> {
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

/// Whether two types are of one family: the same shape in another size (same symmetry
/// group order).
fn same_family(a: &PoseModel, b: &PoseModel) -> bool {
    a.symmetry.rotations.len() == b.symmetry.rotations.len()
}

/// The length a block's [`thickness`] is divided by for the flatness tests: with
/// [`RefineParams::flatness_by_family`] the diameter of the next smaller of `models` in
/// `model`'s family (same symmetry) when it is at most [`RETYPE_SIZE_RATIO`] smaller (the
/// type a partly seen block of this one is confused with), else `model`'s own diameter.
pub fn flatness_scale(models: &[&PoseModel], model: &PoseModel, p: &RefineParams) -> f32 {
    if !p.flatness_by_family {
        return model.diameter;
    }
    let family = models.iter().filter(|o| same_family(o, model));
    family.map(|o| o.diameter).filter(|&d| d * RETYPE_SIZE_RATIO >= model.diameter).fold(model.diameter, f32::min)
}

/// Whether `f`'s type has a bigger one in its family (same symmetry group order, diameter
/// more than 1.1 × as large): a block seen in part by MBES is often fitted as a smaller one.
fn has_bigger_type(models: &[&PoseModel], f: &Fitted) -> bool {
    models.get(f.model).is_some_and(|m| models.iter().any(|o| same_family(o, m) && o.diameter > 1.1 * m.diameter))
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
fn bigger_fit(survey: &Survey, models: &[&PoseModel], f: &Fitted, alternatives: Vec<Fitted>, labels: &[i32], foreground: &[bool], p: &RefineParams) -> Option<Fitted> {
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
fn bigger_fits(
    survey: &Survey,
    models: &[&PoseModel],
    blocks: &[Fitted],
    checked: &std::collections::HashSet<i32>,
    labels: &[i32],
    foreground: &[bool],
    reach: f32,
    p: &RefineParams,
    refit: &(dyn Fn(&[u32], i32) -> Vec<Fitted> + Sync),
) -> Vec<(i32, Fitted)> {
    let is_foreground = |i: u32| foreground.get(i as usize).copied().unwrap_or(false);
    let label = |i: u32| labels.get(i as usize).copied().unwrap_or(-1);
    let mut wider: Vec<(&Fitted, Vec<u32>)> = Vec::new();
    for f in blocks {
        if checked.contains(&f.id) || !has_bigger_type(models, f) {
            continue;
        }
        let c = f.position().as_vec3();
        let ball: Vec<u32> = survey.within(c, reach).into_iter().filter(|&i| is_foreground(i) && (label(i) < 0 || label(i) == f.id)).collect();
        if ball.len() >= p.min_points {
            wider.push((f, ball));
        }
    }
    wider.par_iter().filter_map(|(f, pts)| bigger_fit(survey, models, f, refit(pts, f.id), labels, foreground, p).map(|y| (f.id, y))).collect()
}

/// The larger of the shares of `a`'s model points inside `b`'s posed solid and of `b`'s
/// inside `a`'s, deeper than `depth_rel` × the diameter of the block entered; 0 for blocks
/// too far apart to touch.
pub fn mutual_penetration(models: &[&PoseModel], a: &Fitted, b: &Fitted, depth_rel: f32) -> f32 {
    let (Some(ma), Some(mb)) = (models.get(a.model), models.get(b.model)) else { return 0.0 };
    if a.position().distance(b.position()) as f32 > ma.radius + mb.radius {
        return 0.0;
    }
    penetration(ma, a, mb, b, depth_rel).max(penetration(mb, b, ma, a, depth_rel))
}

/// Share of `a`'s model points (posed) inside `b`'s posed solid deeper than `depth_rel` ×
/// `b`'s diameter.
fn penetration(ma: &PoseModel, a: &Fitted, mb: &PoseModel, b: &Fitted, depth_rel: f32) -> f32 {
    if ma.points.is_empty() {
        return 0.0;
    }
    let (ra, ta) = (a.rotation(), a.position());
    let (rb_t, tb) = (b.rotation().transpose(), b.position());
    let depth = depth_rel * mb.diameter;
    let inside = ma
        .points
        .iter()
        .filter(|&&q| {
            let world = ra * q.as_dvec3() + ta;
            let in_b = (rb_t * (world - tb)).as_vec3();
            mb.surface.side(in_b, depth) == Side::Inside
        })
        .count();
    inside as f32 / ma.points.len() as f32
}

/// A bigger type's fit replaces a block only when at most this share of the points it
/// explains are other blocks' (else it spans two blocks).
pub const BIGGER_MAX_OTHERS_SHARE: f32 = 0.2;

/// How many of the `explained` points the segmentation calls block points.
fn called_block(explained: &[(u32, f32)], foreground: &[bool]) -> usize {
    explained.iter().filter(|(i, _)| foreground.get(*i as usize).copied().unwrap_or(false)).count()
}

/// What step 2 judges a posed block by; fixed once the block is polished (the survey
/// does not change), so it is worked out once per block.
#[derive(Clone, Debug, Default)]
struct Judged {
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
/// on part of a block used to take the block's points out of the judgement too, and the
/// block's right pose then failed as too little called block (MBES development sets:
/// detection 95.6 / 86.6 → 95.4 / 87.4 %).
#[allow(clippy::too_many_arguments)]
fn assign(
    survey: &Survey,
    models: &[&PoseModel],
    blocks: Vec<Fitted>,
    polished: &mut std::collections::HashSet<i32>,
    judged: &mut std::collections::HashMap<i32, Judged>,
    seeds: &mut [bool],
    foreground: &[bool],
    p: &RefineParams,
) -> (Vec<Fitted>, Vec<i32>) {
    let mut blocks = blocks;
    blocks.par_iter_mut().filter(|f| !polished.contains(&f.id)).for_each(|f| {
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
    });
    polished.extend(blocks.iter().map(|f| f.id));
    let fresh: Vec<(i32, Judged)> = blocks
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
        .collect();
    judged.extend(fresh);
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
        if ground || j.free > p.max_free_space || !p.inside_allowed(j.inside, e.len()) || !p.foreground_enough(called, e.len()) {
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
}

/// The σ [`calibrate`] measures on the default synthetic scenes (UAV, MBES; m): the
/// default tolerances were tuned there.
pub const REFERENCE_SIGMA_M: [f32; 2] = [0.019, 0.035];

/// The tolerances fitted to the survey's noise: per sensor, σ is estimated from the
/// distances of the points near the best blocks' surfaces (median / 0.6745 of the
/// unsigned distances within 0.15 m), and where it exceeds [`REFERENCE_SIGMA_M`] the
/// tolerance grows in proportion (never shrinks).
pub fn calibrate(survey: &Survey, models: &[&PoseModel], blocks: &[Fitted], p: &RefineParams) -> RefineParams {
    const WINDOW_M: f32 = 0.15;
    let wide = RefineParams { uav_tolerance_m: WINDOW_M, mbes_tolerance_m: WINDOW_M, ..*p };
    let mut best: Vec<&Fitted> = blocks.iter().collect();
    best.sort_by(|a, b| b.fit.winner().scores.fitness.total_cmp(&a.fit.winner().scores.fitness).then(a.id.cmp(&b.id)));
    best.truncate(60);
    let found: Vec<Vec<(u32, f32)>> = best
        .par_iter()
        .filter_map(|f| models.get(f.model).map(|m| survey.explained(m, f.rotation(), f.position(), &wide)))
        .collect();
    let mut by_sensor: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
    for (i, d) in found.into_iter().flatten() {
        let k = if survey.is_mbes(i) { 1 } else { 0 };
        by_sensor[k].push(d);
    }
    let sigma = |v: &mut Vec<f32>| -> Option<f32> {
        if v.len() < 500 {
            return None;
        }
        v.sort_by(f32::total_cmp);
        Some(v[v.len() / 2] / 0.6745)
    };
    let mut out = *p;
    if let Some(s) = sigma(&mut by_sensor[0]) {
        out.uav_tolerance_m = p.uav_tolerance_m * (s / REFERENCE_SIGMA_M[0]).max(1.0);
    }
    if let Some(s) = sigma(&mut by_sensor[1]) {
        out.mbes_tolerance_m = p.mbes_tolerance_m * (s / REFERENCE_SIGMA_M[1]).max(1.0);
    }
    if std::env::var_os("BLOCKSCAN_DEBUG_REFINE").is_some() {
        eprintln!("refine: tolerances UAV {:.3} m, MBES {:.3} m", out.uav_tolerance_m, out.mbes_tolerance_m);
    }
    out
}

/// Refines fitted blocks against the whole survey (see the module notes). `segments`
/// are the segmentation's labels and `foreground` says which points may be block points
/// (step 4 seeds from unexplained foreground points, by segment and plan cell);
/// `refit(indices, id)` fits a new block on those survey points and returns its plausible
/// poses, the fit's own choice first (alternatives after it: see [`choose`]). Returns the
/// blocks and per-point labels.
pub fn refine(
    survey: &Survey,
    models: &[&PoseModel],
    blocks: Vec<Fitted>,
    segments: &[i32],
    foreground: &[bool],
    p: &RefineParams,
    refit: &(dyn Fn(&[u32], i32) -> Vec<Fitted> + Sync),
) -> (Vec<Fitted>, Vec<i32>) {
    refine_around_settled(survey, models, blocks, segments, foreground, p, refit, None, &std::collections::HashSet::new())
}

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
    refit: &(dyn Fn(&[u32], i32) -> Vec<Fitted> + Sync),
    resegment: Option<&Resegment>,
    settled: &std::collections::HashSet<i32>,
) -> (Vec<Fitted>, Vec<i32>) {
    let calibrated = calibrate(survey, models, &blocks, p);
    let p = &calibrated;
    let mut polished = settled.clone();
    let mut judged = std::collections::HashMap::new();
    let foreground: Vec<bool> = (0..survey.points.len()).map(|i| foreground.get(i).copied().unwrap_or(false)).collect();
    let mut seeds = foreground.clone();
    let (mut blocks, mut labels) = assign(survey, models, blocks, &mut polished, &mut judged, &mut seeds, &foreground, p);
    let reach = models.iter().map(|m| m.diameter).fold(0.0f32, f32::max) * 0.5;
    let mut next_id = blocks.iter().map(|f| f.id).chain(segments.iter().copied()).max().unwrap_or(0) + 1;
    // Blocks that had their bigger-type fit ([`RefineParams::rehypothesise_bigger`]).
    let mut checked: std::collections::HashSet<i32> = settled.clone();
    for round in 0..p.leftover_rounds {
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
            for mut instance in resegment(&unexplained) {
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
        let mut replaced_any = false;
        if p.rehypothesise_bigger {
            let replaced = bigger_fits(survey, models, &blocks, &checked, &labels, &seeds, reach, p, refit);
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
        let extra: Vec<Fitted> = balls.par_iter().enumerate().filter_map(|(k, pts)| {
            let r = choose(survey, models, refit(pts, next_id + k as i32), &labels, &foreground, p);
            if std::env::var_os("BLOCKSCAN_DEBUG_REFINE").is_some() {
                let c = pts.iter().fold(Vec3::ZERO, |a, &i| a + survey.points[i as usize]) / pts.len().max(1) as f32;
                eprintln!("refine: ball {} round {round} at ({:.2}, {:.2}, {:.2}) points {} → {}", next_id + k as i32, c.x, c.y, c.z, pts.len(), r.as_ref().map_or("no fit".to_string(), |f| format!("block at {:.2?}", f.position())));
                if std::env::var_os("BLOCKSCAN_DEBUG_BALLS").is_some() {
                    eprintln!("refine: ball {} members {:?}", next_id + k as i32, pts);
                }
            }
            r
        }).collect();
        next_id += balls.len() as i32;
        // A replaced block is judged and its points assigned again even when no ball was
        // fitted; a round that segments afresh is still to come.
        let resegment_ahead = resegment.is_some() && p.resegment_round.is_some_and(|r| r > round);
        if extra.is_empty() && !replaced_any && !resegment_ahead {
            break;
        }
        blocks.extend(extra);
        (blocks, labels) = assign(survey, models, blocks, &mut polished, &mut judged, &mut seeds, &foreground, p);
    }
    (blocks, labels)
}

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
    /// The rule for `runs` runs: a majority of them, or one run with 200 points (chosen on
    /// plans merged offline; in `detect` on the 36 MBES development scenes, three runs:
    /// detection 95.7 / 86.2 % → 96.6 / 86.9, and 95.0 / 89.1 with [`MERGED_MIN_THICKNESS_REL`]).
    pub fn majority(runs: usize) -> MergeRule {
        MergeRule { match_m: 0.5, min_votes: runs / 2 + 1, alone_min_points: 200 }
    }
}

/// Merges the results of several refinements of one survey with different seeds
/// (`runs`: each run's blocks and point labels): blocks that enough runs agree on, or
/// that carry enough points alone ([`MergeRule`]), are judged together by step 2 (the
/// best explained first, duplicates out), which also assigns the points. Block ids are
/// made unique across runs. Blocks of later runs with ids in `settled` are the first
/// run's, taken over unchanged ([`refine_around_settled`]): they vote but are not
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
    assign(survey, models, candidates, &mut polished, &mut judged, &mut seeds, &foreground, &calibrated)
}
