//! The stacking plan: every block's type and pose in the survey frame
//! (`blockscan-plan/1` JSON, and a CSV for spreadsheets and CAD).

mod csv;
mod json;

pub use self::csv::{read_plan_csv, write_plan_csv};
pub use self::json::{read_plan, write_plan};

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The format tag of plan files this version reads and writes.
pub const PLAN_FORMAT: &str = "blockscan-plan/1";

/// How a block got into the plan.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Found by the pipeline.
    #[default]
    Detected,
    /// Type or pose changed by a user.
    Edited,
    /// Checked and accepted by a user.
    Confirmed,
    /// Added by a user.
    Added,
    /// A new block of supplemental works, placed by `blockscan supplement`.
    Supplemental,
}

impl Status {
    /// Lower-case name as in the files.
    pub fn name(self) -> &'static str {
        match self {
            Status::Detected => "detected",
            Status::Edited => "edited",
            Status::Confirmed => "confirmed",
            Status::Added => "added",
            Status::Supplemental => "supplemental",
        }
    }

    /// Parses a lower-case name.
    pub fn parse(s: &str) -> Option<Status> {
        match s {
            "detected" => Some(Status::Detected),
            "edited" => Some(Status::Edited),
            "confirmed" => Some(Status::Confirmed),
            "added" => Some(Status::Added),
            "supplemental" => Some(Status::Supplemental),
            _ => None,
        }
    }
}

/// One block: its type and its pose `world_from_block` (survey frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Block {
    /// Identifier, unique within the plan (also the `instance` id in labelled clouds).
    pub id: u32,
    /// Catalog type name.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Position of the model origin, survey frame (absolute, f64).
    pub position: [f64; 3],
    /// Rotation, rows of the matrix: `point_in_world = rotation · point_in_model + position`.
    pub rotation: [[f64; 3]; 3],
    /// Share of the block's points within the fit tolerance of the posed mesh.
    #[serde(default)]
    pub fitness: f64,
    /// Root-mean-square distance of the block's points to the posed mesh (m).
    #[serde(default)]
    pub rmse: f64,
    /// Number of cloud points assigned to the block.
    #[serde(default)]
    pub points: u64,
    /// Review status.
    #[serde(default)]
    pub status: Status,
    /// Fit score of every candidate type tried.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub scores: BTreeMap<String, f64>,
}

impl Block {
    /// A block at a pose, with no fit figures yet.
    pub fn new(id: u32, type_name: impl Into<String>, position: DVec3, rotation: DMat3) -> Block {
        let mut b = Block {
            id,
            type_name: type_name.into(),
            position: position.to_array(),
            rotation: [[0.0; 3]; 3],
            fitness: 0.0,
            rmse: 0.0,
            points: 0,
            status: Status::Detected,
            scores: BTreeMap::new(),
        };
        b.set_rotation(rotation);
        b
    }

    /// The rotation as a matrix.
    pub fn rotation_matrix(&self) -> DMat3 {
        let r = &self.rotation;
        // Rows in the file; glam stores columns.
        DMat3::from_cols(
            DVec3::new(r[0][0], r[1][0], r[2][0]),
            DVec3::new(r[0][1], r[1][1], r[2][1]),
            DVec3::new(r[0][2], r[1][2], r[2][2]),
        )
    }

    /// Sets the rotation from a matrix.
    pub fn set_rotation(&mut self, m: DMat3) {
        for (i, row) in self.rotation.iter_mut().enumerate() {
            *row = m.row(i).to_array();
        }
    }

    /// The position as a vector.
    pub fn position_vec(&self) -> DVec3 {
        DVec3::from_array(self.position)
    }

    /// The rotation as a unit quaternion.
    pub fn quaternion(&self) -> DQuat {
        DQuat::from_mat3(&self.rotation_matrix()).normalize()
    }

    /// `point_in_world = world_from_block(point_in_block)`.
    pub fn world_from_block(&self, point_in_block: DVec3) -> DVec3 {
        self.rotation_matrix() * point_in_block + self.position_vec()
    }
}

/// Roll, pitch, yaw in degrees of `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (aerospace ZYX).
pub fn roll_pitch_yaw_deg(r: DMat3) -> [f64; 3] {
    let (yaw, pitch, roll) = DQuat::from_mat3(&r).normalize().to_euler(glam::EulerRot::ZYX);
    [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()]
}

/// A stacking plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Always [`PLAN_FORMAT`].
    pub format: String,
    /// The survey origin of the scene the plan was made from (informative: block
    /// positions are absolute).
    pub origin: [f64; 3],
    /// The catalog the type names refer to (path as given).
    #[serde(default)]
    pub catalog: String,
    /// The blocks.
    pub blocks: Vec<Block>,
}

impl Plan {
    /// An empty plan.
    pub fn new(origin: DVec3, catalog: impl Into<String>) -> Plan {
        Plan { format: PLAN_FORMAT.to_string(), origin: origin.to_array(), catalog: catalog.into(), blocks: Vec::new() }
    }

    /// The block with this id.
    pub fn block(&self, id: u32) -> Option<&Block> {
        self.blocks.iter().find(|b| b.id == id)
    }

    /// Checks ids are unique, numbers finite and rotations proper; `Err` says which block.
    pub fn validate(&self) -> Result<(), String> {
        let mut seen = std::collections::HashSet::new();
        for (i, b) in self.blocks.iter().enumerate() {
            let who = format!("block {} (entry {})", b.id, i + 1);
            if !seen.insert(b.id) {
                return Err(format!("{who}: duplicate id"));
            }
            if b.type_name.is_empty() {
                return Err(format!("{who}: empty type"));
            }
            if !b.position.iter().all(|v| v.is_finite()) {
                return Err(format!("{who}: position is not finite"));
            }
            let r = b.rotation_matrix();
            if !r.to_cols_array().iter().all(|v| v.is_finite()) {
                return Err(format!("{who}: rotation is not finite"));
            }
            let err = (r.transpose() * r - DMat3::IDENTITY).to_cols_array().iter().fold(0f64, |m, v| m.max(v.abs()));
            if err > 1e-4 || (r.determinant() - 1.0).abs() > 1e-4 {
                return Err(format!("{who}: rotation is not a proper rotation matrix (orthogonality error {err:.2e}, det {:.4})", r.determinant()));
            }
            if !(b.fitness.is_finite() && b.rmse.is_finite()) {
                return Err(format!("{who}: fitness or rmse is not finite"));
            }
        }
        Ok(())
    }
}

/// Why a plan could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The operating system refused to read or write the file.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// The file is not valid plan JSON/CSV; `place` says where.
    #[error("{}: {place}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Line and column, or the block.
        place: String,
        /// What is wrong.
        message: String,
    },
}
