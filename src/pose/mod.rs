//! Block pose and type per segment: Point Pair Features (Drost et al. 2010, with the
//! improvements of Hinterstoisser et al. 2016 and Vidal et al. 2018), ICP against the
//! mesh surface, scores, and type classification.
//!
//! Data flow of [`fit_segment`], one file per step:
//! 1. [`normals`]: scene normals from k nearest neighbours, oriented towards the sensor;
//! 2. per candidate type ([`model`]: the PPF table of the type, built once, cached on disk):
//!    [`subsample`] the segment, [`vote`] from reference points, [`cluster`] the
//!    hypotheses with a symmetry-aware rotation distance, [`icp`] the best clusters,
//!    [`score`] the best refined pose;
//! 3. [`classify`]: the type with the best score wins; the pose is exported canonical
//!    (`SymmetryGroup::canonical`), so the same block always gives the same rotation.
//!
//! Tuning (measured with `blockscan bench fit --scene` on `blockscan synth` scenes, TP4 + TP8,
//! truth segments): a distance step of 0.05 × diameter (the literature's start) and 0.065 give
//! the same accuracy on blocks with ≥ 30 % of their surface seen (100 % correct, UAV and MBES)
//! and within one block on all blocks, while 0.065 casts 3× fewer votes; 0.08 loses ~3 points
//! of correct detections on heavily occluded blocks. 15, 25 or 40 voting references per
//! segment and type changed nothing on ≥ 30 % blocks; 25 is kept for margin on partial views.
//!
//! Frames: the segment's points come in some frame ("world": for the CLI, relative to the
//! scene origin); internally they are taken relative to their centroid (f64) to keep f32
//! precise. Results are `world_from_block`. Determinism: the only random choice (which
//! points are voting references) is drawn from the given seed.

pub mod batch;
pub mod classify;
pub mod closest_grid;
pub mod cluster;
pub mod icp;
pub mod model;
pub mod normals;
pub mod ppf;
pub mod score;
pub mod simulate;
pub mod subsample;
pub mod vote;

pub use icp::IcpParams;
pub use model::PoseModel;
pub use score::Scores;

use glam::{DMat3, DVec3, Vec3};
use kiddo::ImmutableKdTree;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

/// Why a segment could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// The segment has too few (finite) points; skip it or merge it with a neighbour.
    #[error("segment has {points} usable points, at least {needed} are needed")]
    TooFewPoints {
        /// Finite points given.
        points: usize,
        /// The minimum ([`FitParams::min_points`]).
        needed: usize,
    },
    /// No candidate type was given.
    #[error("no candidate block types")]
    NoCandidates,
    /// Normals were given but not one per point.
    #[error("{normals} normals for {points} points")]
    NormalsMismatch {
        /// Points.
        points: usize,
        /// Normals.
        normals: usize,
    },
    /// A block type's mesh has no valid triangles or samples.
    #[error("block type {type_name:?}: the mesh has no valid triangles or surface samples")]
    NoSurface {
        /// The type.
        type_name: String,
    },
    /// The k-d tree could not be built (internal).
    #[error("spatial index: {message}")]
    Index {
        /// kiddo's message.
        message: String,
    },
    /// A parameter is out of range.
    #[error("invalid parameter: {message}")]
    InvalidParams {
        /// What is wrong.
        message: String,
    },
    /// No pose hypothesis came out of voting for any type (e.g. all normals degenerate).
    #[error("no pose hypothesis for any candidate type")]
    NoHypothesis,
}

/// Model-side parameters (they key the on-disk cache).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelParams {
    /// Distance step and subsampling cell as a fraction of the model diameter.
    pub distance_step_rel: f32,
    /// Angle bins over 2π (Drost's convention).
    pub angle_bins: u32,
    /// Normal-aware subsampling keeps points in one cell whose normals differ by more.
    pub normal_angle_deg: f32,
}

impl Default for ModelParams {
    fn default() -> Self {
        ModelParams { distance_step_rel: 0.065, angle_bins: 30, normal_angle_deg: 45.0 }
    }
}

/// All fitting parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitParams {
    /// Model side.
    pub model: ModelParams,
    /// Neighbours of the scene normal estimate.
    pub normal_k: usize,
    /// Scene subsampling keeps points of one cell whose normals differ by more than this
    /// (180: one point per cell; noisy scene normals would otherwise keep many).
    pub scene_normal_angle_deg: f32,
    /// Share of the subsampled scene points used as voting references.
    pub reference_fraction: f32,
    /// Fewest and most references.
    pub min_references: usize,
    /// Most references.
    pub max_references: usize,
    /// Segments with fewer points are refused.
    pub min_points: usize,
    /// Clustering: centre distance as a fraction of the diameter.
    pub cluster_distance_rel: f64,
    /// Clustering: rotation angle (degrees, up to symmetry).
    pub cluster_angle_deg: f64,
    /// Clusters refined by ICP per type.
    pub icp_candidates: usize,
    /// A refined cluster with at least this share of the ICP points as inliers is taken
    /// without refining the next clusters.
    pub icp_accept: f32,
    /// Most points used by ICP (a deterministic subset).
    pub icp_points: usize,
    /// ICP iterations.
    pub icp_iterations: usize,
    /// Noise level of the cloud (σ, m); sets τ and the ICP end trimming distance.
    pub noise_m: f32,
    /// Unit direction towards the sensor (both UAV and MBES: +z, see [`normals`]).
    pub view: Vec3,
}

impl Default for FitParams {
    fn default() -> Self {
        FitParams {
            model: ModelParams::default(),
            normal_k: 12,
            scene_normal_angle_deg: 180.0,
            reference_fraction: 0.2,
            min_references: 12,
            max_references: 25,
            min_points: 30,
            cluster_distance_rel: 0.1,
            cluster_angle_deg: 15.0,
            icp_candidates: 3,
            icp_accept: 0.85,
            icp_points: 400,
            icp_iterations: 25,
            noise_m: 0.015,
            view: Vec3::Z,
        }
    }
}

impl FitParams {
    /// Parameters for a sensor: the noise level of its clouds (UAV 15 mm, MBES 25 mm).
    pub fn for_sensor(sensor: crate::cloud::Sensor) -> FitParams {
        let noise_m = match sensor {
            crate::cloud::Sensor::Mbes => 0.025,
            _ => 0.015,
        };
        FitParams { noise_m, ..FitParams::default() }
    }

    /// The inlier distance τ of fitness: 2.5 σ, at least 1 cm.
    pub fn tau(&self) -> f32 {
        (2.5 * self.noise_m).max(0.01)
    }

    fn check(&self) -> Result<(), PoseError> {
        let bad = |m: &str| Err(PoseError::InvalidParams { message: m.to_string() });
        if !(self.model.distance_step_rel > 0.0 && self.model.distance_step_rel < 1.0) {
            return bad("distance step must be in (0, 1) × diameter");
        }
        if !(4..=32).contains(&self.model.angle_bins) {
            return bad("angle bins must be 4..=32");
        }
        if !(self.noise_m.is_finite() && self.noise_m >= 0.0) {
            return bad("noise must be a non-negative number");
        }
        if !(self.reference_fraction > 0.0 && self.reference_fraction <= 1.0) {
            return bad("reference fraction must be in (0, 1]");
        }
        Ok(())
    }
}

/// Time spent per stage (summed over types).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Normal estimation and indexing.
    pub normals: Duration,
    /// Scene subsampling and voting.
    pub vote: Duration,
    /// Pose clustering.
    pub cluster: Duration,
    /// ICP.
    pub icp: Duration,
    /// Scores.
    pub score: Duration,
    /// Scene pairs formed in voting.
    pub pairs: u64,
    /// Scene pairs skipped as duplicates.
    pub duplicate_pairs: u64,
    /// Votes cast.
    pub votes: u64,
}

impl std::ops::AddAssign for StageTimes {
    fn add_assign(&mut self, o: StageTimes) {
        self.normals += o.normals;
        self.vote += o.vote;
        self.cluster += o.cluster;
        self.icp += o.icp;
        self.score += o.score;
        self.pairs += o.pairs;
        self.duplicate_pairs += o.duplicate_pairs;
        self.votes += o.votes;
    }
}

/// The best pose of one candidate type.
#[derive(Clone, Debug, PartialEq)]
pub struct TypeFit {
    /// The type.
    pub type_name: String,
    /// Rotation `world_from_block` (canonical among its symmetric equivalents).
    pub rotation: DMat3,
    /// Position of the model origin (frame of the input points).
    pub position: DVec3,
    /// Scores of that pose.
    pub scores: Scores,
    /// Votes of the pose's cluster.
    pub votes: u32,
}

/// The fit of a segment: the winning type and every type's fit.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentFit {
    /// Index of the winner in `fits`.
    pub best: usize,
    /// One fit per candidate type that produced a hypothesis, in candidate order.
    pub fits: Vec<TypeFit>,
    /// Points of the segment.
    pub points: usize,
    /// Time per stage.
    pub times: StageTimes,
}

impl SegmentFit {
    /// The winning fit.
    pub fn winner(&self) -> &TypeFit {
        // `best` is always a valid index by construction.
        &self.fits[self.best.min(self.fits.len().saturating_sub(1))]
    }
}

/// Fits a segment: `points` (any frame, f32) with optional `normals` (unit, oriented to
/// the sensor; estimated when `None`), against each candidate model. Deterministic in
/// `seed`. Errors: too few points, no candidates, mismatched normals, no hypothesis.
pub fn fit_segment(
    points: &[Vec3],
    normals: Option<&[Vec3]>,
    candidates: &[&PoseModel],
    params: &FitParams,
    seed: u64,
) -> Result<SegmentFit, PoseError> {
    let mut prepared = Prepared::new(points, normals, candidates, params, seed)?;
    let mut fits = Vec::with_capacity(candidates.len());
    for model in candidates {
        if let Some(fit) = fit_type(model, &mut prepared, params, 1)?.into_iter().next() {
            fits.push(fit);
        }
    }
    let best = classify::best_type(&fits).ok_or(PoseError::NoHypothesis)?;
    Ok(SegmentFit { best, fits, points: prepared.points.len(), times: prepared.times })
}

/// Like [`fit_segment`], but every type gives up to `per_type` refined poses (its best
/// vote clusters, each refined by ICP, best first) instead of one: for a partial view the
/// pose that best fits the segment's points is often not the block's, and a caller that
/// can judge poses on more than the segment (refinement, on the whole survey) picks among
/// them. Each alternative is a [`SegmentFit`] whose winner is that pose; the other types'
/// slots hold their best poses.
pub fn fit_segment_alternatives(
    points: &[Vec3],
    normals: Option<&[Vec3]>,
    candidates: &[&PoseModel],
    params: &FitParams,
    seed: u64,
    per_type: usize,
) -> Result<Vec<SegmentFit>, PoseError> {
    let mut prepared = Prepared::new(points, normals, candidates, params, seed)?;
    let mut per_model: Vec<Vec<TypeFit>> = Vec::with_capacity(candidates.len());
    for model in candidates {
        let fits = fit_type(model, &mut prepared, params, per_type.max(1))?;
        if !fits.is_empty() {
            per_model.push(fits);
        }
    }
    let best_fits: Vec<TypeFit> = per_model.iter().filter_map(|f| f.first().cloned()).collect();
    if best_fits.is_empty() {
        return Err(PoseError::NoHypothesis);
    }
    let mut out = Vec::new();
    for (k, alternatives) in per_model.into_iter().enumerate() {
        for a in alternatives {
            let mut fits = best_fits.clone();
            fits[k] = a;
            out.push(SegmentFit { best: k, fits, points: prepared.points.len(), times: prepared.times });
        }
    }
    Ok(out)
}

/// A segment made ready for fitting: finite points about their centroid, normals, index,
/// spacing and the seeded point order.
struct Prepared {
    centre: DVec3,
    points: Vec<Vec3>,
    normals: Vec<Vec3>,
    tree: ImmutableKdTree<f32, 3>,
    spacing: f32,
    order: Vec<usize>,
    times: StageTimes,
}

impl Prepared {
    fn new(points: &[Vec3], normals: Option<&[Vec3]>, candidates: &[&PoseModel], params: &FitParams, seed: u64) -> Result<Prepared, PoseError> {
        params.check()?;
        if candidates.is_empty() {
            return Err(PoseError::NoCandidates);
        }
        if let Some(n) = normals
            && n.len() != points.len()
        {
            return Err(PoseError::NormalsMismatch { points: points.len(), normals: n.len() });
        }
        let t0 = Instant::now();
        let keep: Vec<usize> = (0..points.len())
            .filter(|&i| points[i].is_finite() && normals.is_none_or(|n| n[i].is_finite()))
            .collect();
        if keep.len() < params.min_points.max(3) {
            return Err(PoseError::TooFewPoints { points: keep.len(), needed: params.min_points.max(3) });
        }
        let centre = keep.iter().fold(DVec3::ZERO, |a, &i| a + points[i].as_dvec3()) / keep.len() as f64;
        let local: Vec<Vec3> = keep.iter().map(|&i| (points[i].as_dvec3() - centre).as_vec3()).collect();
        let local_normals = match normals {
            Some(n) => keep.iter().map(|&i| n[i].normalize_or(Vec3::Z)).collect(),
            None => normals::estimate_normals(&local, params.normal_k)?,
        };
        let tree = kd_tree(&local)?;
        let spacing = point_spacing(&local, &tree);
        let times = StageTimes { normals: t0.elapsed(), ..StageTimes::default() };
        // A fixed, seeded order of the points: the voting references and the ICP subset are
        // prefixes of it.
        let mut order: Vec<usize> = (0..local.len()).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        Ok(Prepared { centre, points: local, normals: local_normals, tree, spacing, order, times })
    }
}

/// The refined poses of one type, best first: with `alternatives` 1 the best of the top
/// clusters (refining stops at the first that fits well enough), else up to that many of
/// them, all refined. Positions are in the input frame.
fn fit_type(model: &PoseModel, prepared: &mut Prepared, params: &FitParams, alternatives: usize) -> Result<Vec<TypeFit>, PoseError> {
    let Prepared { centre, points, normals, tree, spacing, order, times } = prepared;
    let (points, normals, tree, spacing, order) = (&points[..], &normals[..], &*tree, *spacing, &order[..]);
    let t = Instant::now();
    // Scene subsampling in the seeded order, so the kept point of a cell is random but
    // reproducible.
    let ordered_pts: Vec<Vec3> = order.iter().map(|&i| points[i]).collect();
    let ordered_nrm: Vec<Vec3> = order.iter().map(|&i| normals[i]).collect();
    let cell = model.quantizer.distance_step;
    let kept = subsample::subsample(&ordered_pts, &ordered_nrm, cell, params.scene_normal_angle_deg.to_radians());
    let sp: Vec<Vec3> = kept.iter().map(|&i| ordered_pts[i]).collect();
    let sn: Vec<Vec3> = kept.iter().map(|&i| ordered_nrm[i]).collect();
    if sp.len() < 3 {
        times.vote += t.elapsed();
        return Ok(Vec::new());
    }
    let scene_tree = kd_tree(&sp)?;
    let n_ref = ((sp.len() as f32 * params.reference_fraction).ceil() as usize)
        .max(params.min_references)
        .min(params.max_references)
        .min(sp.len());
    // `sp` is already in random order: its prefix is a random subset, spread by the cells.
    let references: Vec<usize> = (0..n_ref).collect();
    let (hypotheses, stats) = vote::vote(model, &sp, &sn, &scene_tree, &references);
    times.vote += t.elapsed();
    times.pairs += stats.pairs;
    times.duplicate_pairs += stats.duplicates;
    times.votes += stats.votes;

    let t = Instant::now();
    let clusters = cluster::cluster(
        &hypotheses,
        &model.symmetry,
        params.cluster_distance_rel * f64::from(model.diameter),
        params.cluster_angle_deg,
    );
    times.cluster += t.elapsed();
    if clusters.is_empty() {
        return Ok(Vec::new());
    }

    let t = Instant::now();
    let icp_pts: Vec<Vec3> = order.iter().take(params.icp_points.max(10)).map(|&i| points[i]).collect();
    let tau = params.tau();
    let icp_params = IcpParams {
        iterations: params.icp_iterations,
        trim_start: 0.1 * model.diameter,
        trim_end: 1.5 * tau,
        huber: tau,
        coarse_points: params.icp_points / 3,
    };
    let better = |r: &icp::IcpResult, b: &icp::IcpResult| r.inliers > b.inliers || (r.inliers == b.inliers && r.inlier_rmse < b.inlier_rmse);
    let mut refined: Vec<(icp::IcpResult, u32)> = Vec::new();
    for c in clusters.iter().take(params.icp_candidates.max(alternatives)) {
        let r = icp::refine(&model.surface, &icp_pts, c.rotation, c.translation, &icp_params);
        let good = r.inliers as f32 >= params.icp_accept * icp_pts.len() as f32;
        if alternatives > 1 {
            refined.push((r, c.votes));
            continue;
        }
        if refined.first().is_none_or(|(b, _)| better(&r, b)) {
            refined = vec![(r, c.votes)];
        }
        if good {
            break;
        }
    }
    // Best first (a stable sort: equal poses keep the clusters' order).
    refined.sort_by(|(a, _), (b, _)| b.inliers.cmp(&a.inliers).then(a.inlier_rmse.total_cmp(&b.inlier_rmse)));
    refined.truncate(alternatives);
    times.icp += t.elapsed();

    let t = Instant::now();
    let reach = (2.0 * tau).max(1.5 * spacing);
    let out = refined
        .into_iter()
        .map(|(r, votes)| TypeFit {
            type_name: model.type_name.clone(),
            rotation: model.symmetry.canonical(r.rotation),
            position: r.translation + *centre,
            scores: score::score(model, points, tree, r.rotation, r.translation, tau, params.view, reach),
            votes,
        })
        .collect();
    times.score += t.elapsed();
    Ok(out)
}

fn kd_tree(points: &[Vec3]) -> Result<ImmutableKdTree<f32, 3>, PoseError> {
    let entries: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    ImmutableKdTree::new_from_slice(&entries).map_err(|e| PoseError::Index { message: format!("{e:?}") })
}

/// Median distance to the nearest other point, over up to 256 points.
fn point_spacing(points: &[Vec3], tree: &ImmutableKdTree<f32, 3>) -> f32 {
    use kiddo::SquaredEuclidean;
    let Some(two) = std::num::NonZero::new(2usize) else { return 0.0 };
    let stride = points.len().div_ceil(256).max(1);
    let mut d: Vec<f32> = points
        .iter()
        .step_by(stride)
        .filter_map(|p| {
            let nn = tree.query(&p.to_array()).nearest_n::<SquaredEuclidean<f32>>(two).execute();
            nn.get(1).map(|r| r.distance.max(0.0).sqrt())
        })
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f32::total_cmp);
    d[d.len() / 2]
}
