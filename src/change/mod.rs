//! What changed between two surveys: the blocks of a before and an after plan matched
//! one-to-one by pose, each with its displacement, settlement, symmetry-aware rotation and
//! a status (`blockscan-change/1`, JSON and CSV; see design.md).
//!
//! [`compare`] matches the blocks by the world position of their centres (the catalog
//! mesh's volume centroid carried by the pose) within a radius scaled to the block size
//! ([`Thresholds::match_radius_rel`]), as a minimum-cost one-to-one assignment (see
//! [`matching`]). The ids of the two plans play no part: a re-numbered plan compares as
//! unchanged.
//!
//! **Type changes.** A block of the before plan may be matched to an after block of
//! another type only when the two types are of the same catalog family (e.g. TP4 and TP8,
//! both `tetrapod`) and have the same symmetry group: a detection that sized a block
//! differently in the two surveys, not a different block. Such a pair costs a little more
//! than a same-type pair at the same distance ([`CROSS_TYPE_PENALTY_REL`]), gets its status
//! from the pose as usual, keeps the before type in `type` and names the after type in
//! `type_after` (absent otherwise); the summary counts them as `type_changed`. Blocks of
//! types of different families are never matched: they are reported as `missing` and `new`.

pub mod matching;
mod write;

pub use write::{read_change, write_change_csv, write_change_json};

use crate::catalog::{BlockType, Catalog};
use crate::geom::SymmetryGroup;
use crate::plan::{Block, Plan};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::PathBuf;

/// The format tag of change files this version reads and writes.
pub const CHANGE_FORMAT: &str = "blockscan-change/1";

/// Extra matching cost of a pair of different types (same family), as a share of the
/// pair's matching radius: at equal distances a same-type partner is preferred.
pub const CROSS_TYPE_PENALTY_REL: f64 = 0.1;

/// Displacements and settlements are rounded to this step (m) before they are classified
/// and written, so a file's figures and its statuses always agree.
const METRE_STEP: f64 = 1e-4;
/// Rotations are rounded to this step (degrees) before they are classified and written.
const DEGREE_STEP: f64 = 1e-3;

/// The limits that give a block its status (the defaults are those of issue 45).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// A block whose centre moved at least this far (m, 3D) is `moved`.
    pub moved_m: f64,
    /// A block whose centre went down at least this far (m), and further down than it moved
    /// horizontally, is `sunk`.
    pub sunk_m: f64,
    /// A block turned by at least this angle (degrees, the smallest over its symmetries)
    /// without moving is `rotated`.
    pub rotated_deg: f64,
    /// Two blocks can be the same block when their centres are closer than this share of
    /// their diameter (the mean of the two types' largest vertex distances); a block that
    /// moved further is reported `missing` at its old place and `new` at its new one.
    pub match_radius_rel: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds { moved_m: 0.05, sunk_m: 0.10, rotated_deg: 3.0, match_radius_rel: 0.5 }
    }
}

impl Thresholds {
    /// Checks every limit is finite and not negative, and the matching radius positive.
    pub fn validate(&self) -> Result<(), ChangeError> {
        let bad = |name: &str, v: f64| ChangeError::Thresholds(format!("{name} must be a finite number ≥ 0, not {v}"));
        for (name, v) in [("moved_m", self.moved_m), ("sunk_m", self.sunk_m), ("rotated_deg", self.rotated_deg)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(name, v));
            }
        }
        if !(self.match_radius_rel.is_finite() && self.match_radius_rel > 0.0) {
            return Err(ChangeError::Thresholds(format!("match_radius_rel must be a positive number, not {}", self.match_radius_rel)));
        }
        Ok(())
    }
}

/// What happened to one block between the two surveys.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChangeStatus {
    /// Matched, and within every threshold.
    Unchanged,
    /// Matched; the centre moved at least [`Thresholds::moved_m`] (and did not sink).
    Moved,
    /// Matched; turned by at least [`Thresholds::rotated_deg`] without moving.
    Rotated,
    /// Matched; went down at least [`Thresholds::sunk_m`], more than it moved horizontally.
    Sunk,
    /// In the before plan only.
    Missing,
    /// In the after plan only.
    New,
}

impl ChangeStatus {
    /// Every status, in the order tables list them.
    pub const ALL: [ChangeStatus; 6] = [
        ChangeStatus::Unchanged,
        ChangeStatus::Moved,
        ChangeStatus::Rotated,
        ChangeStatus::Sunk,
        ChangeStatus::Missing,
        ChangeStatus::New,
    ];

    /// Lower-case name as in the files.
    pub fn name(self) -> &'static str {
        match self {
            ChangeStatus::Unchanged => "unchanged",
            ChangeStatus::Moved => "moved",
            ChangeStatus::Rotated => "rotated",
            ChangeStatus::Sunk => "sunk",
            ChangeStatus::Missing => "missing",
            ChangeStatus::New => "new",
        }
    }

    /// Parses a lower-case name.
    pub fn parse(s: &str) -> Option<ChangeStatus> {
        ChangeStatus::ALL.into_iter().find(|c| c.name() == s)
    }
}

/// One row of a change file: a matched pair, or a block of one plan only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockChange {
    /// The block's id in the before plan (`None`: a `new` block).
    pub before: Option<u32>,
    /// The block's id in the after plan (`None`: a `missing` block).
    pub after: Option<u32>,
    /// Catalog type (the before plan's, where there is one).
    #[serde(rename = "type")]
    pub type_name: String,
    /// The after plan's type where it differs from `type` (see the module notes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub type_after: Option<String>,
    /// What happened to it.
    pub status: ChangeStatus,
    /// Distance the block's centre moved (m, 3D); `None` unless matched.
    pub displacement_m: Option<f64>,
    /// How far the block's centre went down (m, positive downwards: before z − after z);
    /// `None` unless matched.
    pub settlement_m: Option<f64>,
    /// Angle the block turned (degrees), the smallest over its type's symmetry group, so a
    /// turn that maps the block onto itself is 0; `None` unless matched.
    pub rotation_deg: Option<f64>,
}

/// Blocks per status, and the matched pairs whose type changed.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Summary {
    /// Blocks `unchanged`.
    pub unchanged: usize,
    /// Blocks `moved`.
    pub moved: usize,
    /// Blocks `rotated`.
    pub rotated: usize,
    /// Blocks `sunk`.
    pub sunk: usize,
    /// Blocks `missing`.
    pub missing: usize,
    /// Blocks `new`.
    pub new: usize,
    /// Matched pairs with another type in the after plan (counted under their status too).
    pub type_changed: usize,
}

impl Summary {
    /// The count of one status.
    pub fn count(&self, status: ChangeStatus) -> usize {
        match status {
            ChangeStatus::Unchanged => self.unchanged,
            ChangeStatus::Moved => self.moved,
            ChangeStatus::Rotated => self.rotated,
            ChangeStatus::Sunk => self.sunk,
            ChangeStatus::Missing => self.missing,
            ChangeStatus::New => self.new,
        }
    }

    fn add(&mut self, status: ChangeStatus) {
        let slot = match status {
            ChangeStatus::Unchanged => &mut self.unchanged,
            ChangeStatus::Moved => &mut self.moved,
            ChangeStatus::Rotated => &mut self.rotated,
            ChangeStatus::Sunk => &mut self.sunk,
            ChangeStatus::Missing => &mut self.missing,
            ChangeStatus::New => &mut self.new,
        };
        *slot += 1;
    }
}

/// A whole comparison, as written to `blockscan-change/1` files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Change {
    /// Always [`CHANGE_FORMAT`].
    pub format: String,
    /// The limits the statuses were given by.
    pub thresholds: Thresholds,
    /// Blocks per status.
    pub summary: Summary,
    /// Matched and missing blocks in increasing before id, then new blocks in increasing
    /// after id.
    pub blocks: Vec<BlockChange>,
}

/// Why two plans could not be compared, or a change file not written or read.
#[derive(Debug, thiserror::Error)]
pub enum ChangeError {
    /// A block's type is not in the catalog, so its size and symmetry are unknown.
    #[error("block {id} of the {plan} plan has type {type_name:?}, which the catalog {} does not have (it has: {known})", catalog.display())]
    UnknownType {
        /// "before" or "after".
        plan: &'static str,
        /// The block's id in that plan.
        id: u32,
        /// The type it names.
        type_name: String,
        /// The catalog file.
        catalog: PathBuf,
        /// The catalog's type names, comma-separated.
        known: String,
    },
    /// A threshold out of range.
    #[error("thresholds: {0}")]
    Thresholds(String),
    /// The operating system refused to read or write the file.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// The file is not a valid change file; `place` says where.
    #[error("{}: {place}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Line and column, or the key.
        place: String,
        /// What is wrong.
        message: String,
    },
}

/// What matching and measuring need of one block type.
#[derive(Clone, Debug)]
pub(crate) struct Shape<'c> {
    /// Catalog family ("" when the catalog gives none).
    pub family: &'c str,
    /// Largest distance between two mesh vertices (m).
    pub diameter: f64,
    /// The mesh's volume centroid in the model frame (m).
    pub centre_in_block: DVec3,
    /// Rotations mapping the block onto itself.
    pub symmetry: &'c SymmetryGroup,
}

impl<'c> Shape<'c> {
    fn of(t: &'c BlockType) -> Shape<'c> {
        Shape { family: &t.family, diameter: t.diameter, centre_in_block: t.mesh.centroid(), symmetry: &t.symmetry }
    }

    /// Whether blocks of these two types may be the same block (see the module notes).
    pub fn can_match(&self, other: &Shape<'_>) -> bool {
        !self.family.is_empty() && self.family == other.family && self.symmetry.name == other.symmetry.name
    }
}

/// One plan's blocks as matching sees them.
pub(crate) struct Posed<'p, 'c> {
    /// The block.
    pub block: &'p Block,
    /// Its type's shape.
    pub shape: Shape<'c>,
    /// Index of its type in the catalog (same index: same type).
    pub type_index: usize,
    /// World position of the block's centre (survey frame, m).
    pub centre: DVec3,
}

fn posed<'p, 'c>(plan: &'p Plan, catalog: &'c Catalog, role: &'static str) -> Result<Vec<Posed<'p, 'c>>, ChangeError> {
    let index: HashMap<&str, usize> = catalog.blocks.iter().enumerate().map(|(i, t)| (t.name.as_str(), i)).collect();
    let shapes: Vec<Shape<'c>> = catalog.blocks.iter().map(Shape::of).collect();
    plan.blocks
        .iter()
        .map(|b| {
            let Some(&type_index) = index.get(b.type_name.as_str()) else {
                return Err(ChangeError::UnknownType {
                    plan: role,
                    id: b.id,
                    type_name: b.type_name.clone(),
                    catalog: catalog.path.clone(),
                    known: catalog.blocks.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", "),
                });
            };
            let shape = shapes[type_index].clone();
            let centre = b.world_from_block(shape.centre_in_block);
            Ok(Posed { block: b, shape, type_index, centre })
        })
        .collect()
}

fn round_to(v: f64, step: f64) -> f64 {
    let r = (v / step).round() * step;
    // No "-0.0000" in the files.
    if r == 0.0 { 0.0 } else { r }
}

/// The status of a matched block from its (rounded) figures, by the rules of issue 45:
/// sunk before moved before rotated.
pub fn classify(t: &Thresholds, displacement_m: f64, settlement_m: f64, horizontal_m: f64, rotation_deg: f64) -> ChangeStatus {
    if settlement_m >= t.sunk_m && settlement_m > horizontal_m {
        ChangeStatus::Sunk
    } else if displacement_m >= t.moved_m {
        ChangeStatus::Moved
    } else if rotation_deg >= t.rotated_deg {
        ChangeStatus::Rotated
    } else {
        ChangeStatus::Unchanged
    }
}

/// Compares two plans: matches their blocks one-to-one by pose (see the module notes) and
/// gives each block its figures and status. Errors when a block's type is not in the
/// catalog or a threshold is out of range.
pub fn compare(before: &Plan, after: &Plan, catalog: &Catalog, thresholds: &Thresholds) -> Result<Change, ChangeError> {
    thresholds.validate()?;
    let b = posed(before, catalog, "before")?;
    let a = posed(after, catalog, "after")?;
    let pairs = matching::match_blocks(&b, &a, thresholds.match_radius_rel);

    let mut after_taken = vec![false; a.len()];
    let mut partner: Vec<Option<usize>> = vec![None; b.len()];
    for &(i, j) in &pairs {
        partner[i] = Some(j);
        after_taken[j] = true;
    }
    let mut summary = Summary::default();
    let mut rows = Vec::with_capacity(b.len() + a.len());
    let mut before_order: Vec<usize> = (0..b.len()).collect();
    before_order.sort_by_key(|&i| b[i].block.id);
    for i in before_order {
        let pb = &b[i];
        let row = match partner[i] {
            Some(j) => {
                let pa = &a[j];
                let delta = pa.centre - pb.centre;
                let displacement_m = round_to(delta.length(), METRE_STEP);
                let settlement_m = round_to(-delta.z, METRE_STEP);
                let horizontal_m = round_to(delta.truncate().length(), METRE_STEP);
                let rotation_deg = round_to(
                    pb.shape.symmetry.rotation_distance_deg(pb.block.rotation_matrix(), pa.block.rotation_matrix()),
                    DEGREE_STEP,
                );
                let status = classify(thresholds, displacement_m, settlement_m, horizontal_m, rotation_deg);
                let type_after = (pa.type_index != pb.type_index).then(|| pa.block.type_name.clone());
                if type_after.is_some() {
                    summary.type_changed += 1;
                }
                BlockChange {
                    before: Some(pb.block.id),
                    after: Some(pa.block.id),
                    type_name: pb.block.type_name.clone(),
                    type_after,
                    status,
                    displacement_m: Some(displacement_m),
                    settlement_m: Some(settlement_m),
                    rotation_deg: Some(rotation_deg),
                }
            }
            None => BlockChange {
                before: Some(pb.block.id),
                after: None,
                type_name: pb.block.type_name.clone(),
                type_after: None,
                status: ChangeStatus::Missing,
                displacement_m: None,
                settlement_m: None,
                rotation_deg: None,
            },
        };
        summary.add(row.status);
        rows.push(row);
    }
    let mut new_blocks: Vec<usize> = (0..a.len()).filter(|&j| !after_taken[j]).collect();
    new_blocks.sort_by_key(|&j| a[j].block.id);
    for j in new_blocks {
        summary.add(ChangeStatus::New);
        rows.push(BlockChange {
            before: None,
            after: Some(a[j].block.id),
            type_name: a[j].block.type_name.clone(),
            type_after: None,
            status: ChangeStatus::New,
            displacement_m: None,
            settlement_m: None,
            rotation_deg: None,
        });
    }
    Ok(Change { format: CHANGE_FORMAT.to_string(), thresholds: *thresholds, summary, blocks: rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sunk_needs_more_settlement_than_horizontal_movement() {
        let t = Thresholds::default();
        assert_eq!(classify(&t, 0.30, 0.29, 0.077, 4.2), ChangeStatus::Sunk);
        // Went down 0.12 m but slid 0.2 m: moved.
        assert_eq!(classify(&t, 0.233, 0.12, 0.2, 0.0), ChangeStatus::Moved);
        assert_eq!(classify(&t, 0.05, 0.0, 0.05, 0.0), ChangeStatus::Moved);
        assert_eq!(classify(&t, 0.049, 0.0, 0.049, 3.0), ChangeStatus::Rotated);
        assert_eq!(classify(&t, 0.049, 0.0, 0.049, 2.999), ChangeStatus::Unchanged);
    }

    #[test]
    fn thresholds_are_checked() {
        assert!(Thresholds::default().validate().is_ok());
        assert!(Thresholds { moved_m: f64::NAN, ..Thresholds::default() }.validate().is_err());
        assert!(Thresholds { sunk_m: -0.1, ..Thresholds::default() }.validate().is_err());
        assert!(Thresholds { match_radius_rel: 0.0, ..Thresholds::default() }.validate().is_err());
    }

    #[test]
    fn names_round_trip() {
        for s in ChangeStatus::ALL {
            assert_eq!(ChangeStatus::parse(s.name()), Some(s));
            assert_eq!(serde_json::to_string(&s).ok(), Some(format!("\"{}\"", s.name())));
        }
    }
}
