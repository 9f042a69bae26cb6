use super::mesh::{MeshDefect, MeshError};
use super::symmetry_check::SymmetryMismatch;
use crate::geom::UnknownSymmetry;
use std::path::PathBuf;

/// Why a catalog could not be loaded or written. Every variant names the catalog file,
/// and those about one block name the block (and its mesh file where it matters).
#[derive(Debug, thiserror::Error)]
pub enum CatalogError {
    /// The catalog file could not be read (missing, unreadable).
    #[error("{}: {error}", path.display())]
    Read {
        /// The catalog file.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// The catalog is not valid TOML or does not follow the schema (unknown or missing keys,
    /// wrong types); the message has the line and column.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The catalog file.
        path: PathBuf,
        /// The TOML parser's message.
        message: String,
    },
    /// The catalog has no `[[block]]` entry.
    #[error("{}: no [[block]] entries", path.display())]
    Empty {
        /// The catalog file.
        path: PathBuf,
    },
    /// A block entry has an invalid value (empty name, non-positive or non-finite mass).
    #[error("{}: block {block:?}: {message}", catalog.display())]
    InvalidEntry {
        /// The catalog file.
        catalog: PathBuf,
        /// The block's name (may be empty).
        block: String,
        /// What is wrong.
        message: String,
    },
    /// Two blocks have the same name.
    #[error("{}: block name {name:?} is used more than once", path.display())]
    DuplicateName {
        /// The catalog file.
        path: PathBuf,
        /// The repeated name.
        name: String,
    },
    /// `units` is neither "m" nor "mm".
    #[error("{}: block {block:?}: unknown units {units:?} (expected \"m\" or \"mm\")", catalog.display())]
    UnknownUnits {
        /// The catalog file.
        catalog: PathBuf,
        /// The block.
        block: String,
        /// The units as written.
        units: String,
    },
    /// `symmetry` names no known group.
    #[error("{}: block {block:?}: {error}", catalog.display())]
    UnknownSymmetry {
        /// The catalog file.
        catalog: PathBuf,
        /// The block.
        block: String,
        /// The unknown name.
        error: UnknownSymmetry,
    },
    /// The mesh file named by a block does not exist (relative paths are resolved against
    /// the catalog's folder).
    #[error("{}: block {block:?}: mesh file {} does not exist", catalog.display(), mesh.display())]
    MissingMesh {
        /// The catalog file.
        catalog: PathBuf,
        /// The block.
        block: String,
        /// The resolved mesh path.
        mesh: PathBuf,
    },
    /// The mesh file exists but could not be read or parsed (the source names the file and place).
    #[error("{}: block {block:?}: {error}", catalog.display())]
    Mesh {
        /// The catalog file.
        catalog: PathBuf,
        /// The block.
        block: String,
        /// What went wrong in the mesh file.
        error: MeshError,
    },
    /// The mesh is not a closed, consistently oriented surface (holes, flipped or degenerate
    /// triangles) even after the repairs that keep its shape (see [`super::mesh::MeshRepair`]).
    /// Pose fitting and volume need a closed mesh.
    #[error("{}: block {block:?}: mesh {}: {defect} (after merging coincident vertices and removing slivers; close the surface in a mesh editor)", catalog.display(), mesh.display())]
    NotWatertight {
        /// The catalog file.
        catalog: PathBuf,
        /// The block.
        block: String,
        /// The mesh file.
        mesh: PathBuf,
        /// The first defect found.
        defect: MeshDefect,
    },
    /// The mesh encloses zero or negative volume: its triangles face inward (flip them).
    #[error("{}: block {block:?}: mesh {} encloses {volume_m3:.6} m³; triangles must face outward", catalog.display(), mesh.display())]
    NonPositiveVolume {
        /// The catalog file.
        catalog: PathBuf,
        /// The block.
        block: String,
        /// The mesh file.
        mesh: PathBuf,
        /// The signed volume.
        volume_m3: f64,
    },
    /// The declared symmetry does not map the mesh onto itself (in the standard orientation,
    /// nor in any orientation found numerically); `found` names the group the mesh has.
    #[error("{}: block {block:?}: declared {mismatch}; the mesh's own symmetry is {found}", catalog.display())]
    SymmetryMismatch {
        /// The catalog file.
        catalog: PathBuf,
        /// The block.
        block: String,
        /// The worst deviation of the declared group.
        mismatch: Box<SymmetryMismatch>,
        /// The group found numerically, e.g. "tetrahedral (order 12)".
        found: String,
    },
    /// A catalog or mesh file could not be written.
    #[error("{}: {error}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
}
