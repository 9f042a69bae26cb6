//! Metrics of a plan against a truth plan: one definition, used by `blockscan eval` and
//! the benchmarks (design.md, "Metrics").
//!
//! - [`segmentation`]: instance precision / recall at IoU ≥ 0.5 (needs per-point truth and
//!   predicted labels);
//! - [`pose`]: block matching, translation / rotation (symmetry-aware) errors, ADD-S,
//!   detection precision / recall (correct and strictly correct), type accuracy;
//! - [`fit`]: fitting error and matching rate of each block's points (needs a labelled cloud).
//!
//! [`evaluate`] runs those that its inputs allow and gathers them in a [`Report`].

pub mod fit;
pub mod ground;
pub mod pose;
pub mod segmentation;

pub use fit::{BlockFit, DEFAULT_FIT_TOLERANCE_M, FitReport, evaluate_fit};
pub use ground::{BareGroundReport, evaluate_bare_ground};
pub use pose::{Detection, ErrorStats, Matching, PairErrors, PoseReport, evaluate_pose};
pub use segmentation::{InstanceMatch, MIN_TRUTH_POINTS, SegmentationReport, evaluate_segmentation};

use crate::catalog::{BlockType, Catalog};
use crate::plan::Plan;
use glam::{DVec3, Vec3};
use serde::Serialize;
use std::path::PathBuf;

/// The format tag of evaluation reports.
pub const REPORT_FORMAT: &str = "blockscan-eval/1";

/// Which of the two plans something refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PlanRole {
    /// The truth plan.
    Truth,
    /// The evaluated plan.
    Predicted,
}

impl std::fmt::Display for PlanRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PlanRole::Truth => "truth",
            PlanRole::Predicted => "evaluated",
        })
    }
}

/// Why an evaluation could not run. Each names what is wrong; none is recoverable by
/// retrying: fix the input named.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A block's type is not in the catalog (wrong catalog, or a typo in the plan).
    #[error("{role} plan, block {block}: type {type_name:?} is not in the catalog {} (it has {known})", catalog.display())]
    UnknownType {
        /// Which plan.
        role: PlanRole,
        /// The block's id.
        block: u32,
        /// The type as written.
        type_name: String,
        /// The catalog file.
        catalog: PathBuf,
        /// The catalog's type names, comma-separated.
        known: String,
    },
    /// A plan breaks the plan rules (duplicate ids, non-finite numbers, improper rotations).
    #[error("{role} plan: {message}")]
    InvalidPlan {
        /// Which plan.
        role: PlanRole,
        /// What is wrong, naming the block.
        message: String,
    },
    /// The truth and predicted label arrays differ in length (not the same cloud).
    #[error("label arrays differ in length: {truth} truth labels, {predicted} predicted labels")]
    LabelCount {
        /// Truth labels.
        truth: usize,
        /// Predicted labels.
        predicted: usize,
    },
    /// The points and their labels differ in length.
    #[error("{points} points but {labels} labels")]
    PointCount {
        /// Points.
        points: usize,
        /// Labels.
        labels: usize,
    },
    /// A block type has no surface samples (an empty mesh).
    #[error("block type {type_name:?} has no surface samples")]
    NoSamples {
        /// The type.
        type_name: String,
    },
    /// A block type's samples could not be indexed.
    #[error("block type {type_name:?}: cannot index the surface samples: {message}")]
    Samples {
        /// The type.
        type_name: String,
        /// The k-d tree's message.
        message: String,
    },
    /// A block type's mesh has no valid triangles to measure distances to.
    #[error("block type {type_name:?}: the mesh has no valid triangles")]
    NoSurface {
        /// The type.
        type_name: String,
    },
    /// An option is out of range.
    #[error("{message}")]
    InvalidOption {
        /// What is wrong.
        message: String,
    },
}

/// Per-point labels (and, for the fit, the points) of one cloud.
#[derive(Clone, Copy, Debug)]
pub struct LabelledPoints<'a> {
    /// The survey origin the points are relative to.
    pub origin: DVec3,
    /// Points relative to `origin`; may be empty when only segmentation is wanted.
    pub points: &'a [Vec3],
    /// Predicted instance per point (the evaluated plan's block id; negative = none).
    pub predicted: &'a [i32],
    /// Truth instance per point (the truth plan's block id; negative = none), if known.
    pub truth: Option<&'a [i32]>,
}

/// Options of [`evaluate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalOptions {
    /// Matching distance of the fit's matching rate (m).
    pub fit_tolerance_m: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions { fit_tolerance_m: DEFAULT_FIT_TOLERANCE_M }
    }
}

/// Everything [`evaluate`] measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// Always [`REPORT_FORMAT`].
    pub format: String,
    /// Instance segmentation; present when truth labels were given.
    pub segmentation: Option<SegmentationReport>,
    /// Detection, pose errors and type accuracy.
    pub pose: PoseReport,
    /// Fitting error and matching rate; present when labelled points were given.
    pub fit: Option<FitReport>,
    /// False detections on bare ground; present when labelled points with truth labels were given.
    pub bare_ground: Option<BareGroundReport>,
}

/// Evaluates `plan` against `truth`, types from `catalog`.
///
/// With `labels` carrying truth labels, segmentation is measured and blocks are paired
/// through it; otherwise blocks are paired by nearest centre. With labelled points, each
/// predicted block's fit is measured too. Errors name an invalid plan, a type missing from
/// the catalog, or labels that do not line up.
pub fn evaluate(
    truth: &Plan,
    plan: &Plan,
    catalog: &Catalog,
    labels: Option<&LabelledPoints<'_>>,
    options: &EvalOptions,
) -> Result<Report, EvalError> {
    // Check both plans first, so that a bad plan fails before any work.
    for (p, role) in [(truth, PlanRole::Truth), (plan, PlanRole::Predicted)] {
        p.validate().map_err(|message| EvalError::InvalidPlan { role, message })?;
    }
    block_types(truth, catalog, PlanRole::Truth)?;
    block_types(plan, catalog, PlanRole::Predicted)?;
    let segmentation = match labels.and_then(|l| l.truth.map(|t| (t, l.predicted))) {
        Some((t, p)) => Some(evaluate_segmentation(t, p)?),
        None => None,
    };
    let pose = evaluate_pose(truth, plan, catalog, segmentation.as_ref())?;
    let fit = match labels {
        Some(l) if !l.points.is_empty() => {
            Some(evaluate_fit(plan, catalog, l.origin, l.points, l.predicted, options.fit_tolerance_m)?)
        }
        _ => None,
    };
    let bare_ground = match labels {
        Some(LabelledPoints { points, truth: Some(truth), origin, .. }) if !points.is_empty() && points.len() == truth.len() => {
            let correct = pose.pairs.iter().filter(|p| p.correct).map(|p| p.predicted_id).collect();
            Some(evaluate_bare_ground(plan, &correct, *origin, points, truth))
        }
        _ => None,
    };
    Ok(Report { format: REPORT_FORMAT.to_string(), segmentation, pose, fit, bare_ground })
}

/// The catalog type of every block of `plan`, in order; errors name the first unknown one.
pub(crate) fn block_types<'c>(plan: &Plan, catalog: &'c Catalog, role: PlanRole) -> Result<Vec<&'c BlockType>, EvalError> {
    plan.blocks
        .iter()
        .map(|b| {
            catalog.get(&b.type_name).ok_or_else(|| EvalError::UnknownType {
                role,
                block: b.id,
                type_name: b.type_name.clone(),
                catalog: catalog.path.clone(),
                known: catalog.blocks.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", "),
            })
        })
        .collect()
}
