//! Block types: the catalog file, block meshes (PLY / OBJ / STL), parametric shapes,
//! symmetry checks and surface samples.
//!
//! [`Catalog::load`] reads a catalog TOML (see [`file`]) and turns each entry into a
//! [`BlockType`]: the mesh in metres, checked to be closed and outward-facing, with its
//! rotational symmetry (declared and verified, or found numerically), measures and a
//! fixed set of surface samples.

mod error;
pub mod file;
pub mod generate;
pub mod mesh;
pub mod parametric;
pub mod sampling;
pub mod summary;
pub mod symmetry_check;

pub use error::CatalogError;
pub use file::{BlockEntry, CatalogFile, Units};
pub use mesh::TriMesh;

use crate::geom::SymmetryGroup;
use glam::Vec3;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Surface samples kept per block type.
pub const SAMPLE_COUNT: usize = 4096;
/// Seed of those samples (fixed, so every run sees the same model points).
pub const SAMPLE_SEED: u64 = 0x5EED_B10C;

/// One block type, ready for pose fitting.
#[derive(Clone, Debug)]
pub struct BlockType {
    /// Unique name, e.g. "TP2".
    pub name: String,
    /// Family, e.g. "tetrapod" (may be empty).
    pub family: String,
    /// Nominal mass in tonnes, if the catalog gives it.
    pub mass_t: Option<f64>,
    /// The mesh in metres, model frame.
    pub mesh: TriMesh,
    /// Where the mesh came from (empty for in-memory meshes).
    pub mesh_path: PathBuf,
    /// Rotations about the model origin that map the block onto itself.
    pub symmetry: SymmetryGroup,
    /// Whether `symmetry` was declared in the catalog (else found numerically).
    pub symmetry_declared: bool,
    /// [`SAMPLE_COUNT`] area-weighted surface points with outward normals (seed [`SAMPLE_SEED`]).
    pub samples: Vec<(Vec3, Vec3)>,
    /// Largest distance between two vertices (m).
    pub diameter: f64,
    /// Enclosed volume (m³).
    pub volume: f64,
    /// Extent along the model z-axis (m); see [`TriMesh::height`].
    pub height: f64,
    /// blake3 of the mesh file's bytes followed by its units, identifying the model.
    pub mesh_hash: [u8; 32],
    /// What loading repaired in the mesh file (coincident vertices, slivers, ...).
    pub repair: mesh::MeshRepair,
    /// Nominal packing density of a complete armour layer (blocks × Dn² per m² of armour
    /// surface, Dn = volume^(1/3)), if the catalog gives it.
    pub packing: Option<f64>,
}

impl BlockType {
    /// A block type from an in-memory closed mesh (metres). With `symmetry` `None` the group
    /// is found numerically; a given group is used as it is. The hash covers the mesh data.
    pub fn from_mesh(
        name: &str,
        family: &str,
        mass_t: Option<f64>,
        mesh: TriMesh,
        symmetry: Option<SymmetryGroup>,
    ) -> BlockType {
        let mut hasher = blake3::Hasher::new();
        for v in &mesh.vertices {
            for c in v.to_array() {
                hasher.update(&c.to_le_bytes());
            }
        }
        for t in &mesh.triangles {
            for i in t {
                hasher.update(&i.to_le_bytes());
            }
        }
        let declared = symmetry.is_some();
        let symmetry = symmetry.unwrap_or_else(|| {
            symmetry_check::find_symmetry(&mesh, symmetry_check::default_tolerance(&mesh))
        });
        Self::assemble(
            name,
            family,
            mass_t,
            mesh,
            PathBuf::new(),
            symmetry,
            declared,
            *hasher.finalize().as_bytes(),
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn assemble(
        name: &str,
        family: &str,
        mass_t: Option<f64>,
        mesh: TriMesh,
        mesh_path: PathBuf,
        symmetry: SymmetryGroup,
        symmetry_declared: bool,
        mesh_hash: [u8; 32],
    ) -> BlockType {
        BlockType {
            name: name.to_string(),
            family: family.to_string(),
            mass_t,
            samples: sampling::sample_surface(&mesh, SAMPLE_COUNT, SAMPLE_SEED),
            diameter: mesh.diameter(),
            volume: mesh.volume(),
            height: mesh.height(),
            mesh,
            mesh_path,
            symmetry,
            symmetry_declared,
            mesh_hash,
            repair: mesh::MeshRepair::default(),
            packing: None,
        }
    }
}

/// The block types of one catalog file.
#[derive(Clone, Debug)]
pub struct Catalog {
    /// The catalog file.
    pub path: PathBuf,
    /// The block types in file order.
    pub blocks: Vec<BlockType>,
}

impl Catalog {
    /// Reads a catalog file and every mesh it names, checking each (see [`CatalogError`]).
    pub fn load(path: &Path) -> Result<Catalog, CatalogError> {
        let file = CatalogFile::read(path)?;
        Catalog::from_file(path, &file)
    }

    /// Builds the catalog from an already parsed file; relative mesh paths are resolved
    /// against `path`'s folder.
    pub fn from_file(path: &Path, file: &CatalogFile) -> Result<Catalog, CatalogError> {
        Catalog::from_file_with(path, file, &read_mesh_file)
    }

    /// Builds a catalog whose TOML text and meshes are in memory (the one built into the
    /// binary): `meshes` maps each entry's `mesh` string to the file's bytes. `path` names
    /// the catalog in messages and plans.
    pub fn from_memory(path: &Path, toml: &str, meshes: &[(&str, &[u8])]) -> Result<Catalog, CatalogError> {
        let file = CatalogFile::parse(path, toml)?;
        let lookup = |catalog: &Path, entry: &BlockEntry, mesh_path: &Path| -> Result<Vec<u8>, CatalogError> {
            meshes
                .iter()
                .find(|(name, _)| *name == entry.mesh)
                .map(|(_, bytes)| bytes.to_vec())
                .ok_or_else(|| CatalogError::MissingMesh { catalog: catalog.to_path_buf(), block: entry.name.clone(), mesh: mesh_path.to_path_buf() })
        };
        Catalog::from_file_with(path, &file, &lookup)
    }

    fn from_file_with(path: &Path, file: &CatalogFile, mesh_bytes: &MeshBytes) -> Result<Catalog, CatalogError> {
        if file.blocks.is_empty() {
            return Err(CatalogError::Empty {
                path: path.to_path_buf(),
            });
        }
        let mut names = HashSet::new();
        for b in &file.blocks {
            if !names.insert(b.name.as_str()) {
                return Err(CatalogError::DuplicateName {
                    path: path.to_path_buf(),
                    name: b.name.clone(),
                });
            }
        }
        let blocks = file
            .blocks
            .iter()
            .map(|b| load_block(path, b, mesh_bytes))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Catalog {
            path: path.to_path_buf(),
            blocks,
        })
    }

    /// The block type called `name`.
    pub fn get(&self, name: &str) -> Option<&BlockType> {
        self.blocks.iter().find(|b| b.name == name)
    }
}

/// The bytes of a block entry's mesh: (catalog path, entry, resolved mesh path) → bytes.
type MeshBytes<'a> = dyn Fn(&Path, &BlockEntry, &Path) -> Result<Vec<u8>, CatalogError> + 'a;

/// Reads a mesh file from disk for [`Catalog::from_file`].
fn read_mesh_file(catalog: &Path, entry: &BlockEntry, mesh_path: &Path) -> Result<Vec<u8>, CatalogError> {
    let block = entry.name.clone();
    if !mesh_path.is_file() {
        return Err(CatalogError::MissingMesh { catalog: catalog.to_path_buf(), block, mesh: mesh_path.to_path_buf() });
    }
    std::fs::read(mesh_path).map_err(|error| CatalogError::Mesh { catalog: catalog.to_path_buf(), block, error: mesh::MeshError::Io { path: mesh_path.to_path_buf(), error } })
}

fn load_block(catalog: &Path, entry: &BlockEntry, mesh_bytes: &MeshBytes) -> Result<BlockType, CatalogError> {
    let block = entry.name.clone();
    let invalid = |message: &str| CatalogError::InvalidEntry {
        catalog: catalog.to_path_buf(),
        block: block.clone(),
        message: message.to_string(),
    };
    if entry.name.trim().is_empty() {
        return Err(invalid("empty name"));
    }
    if entry.mass_t.is_some_and(|m| !(m.is_finite() && m > 0.0)) {
        return Err(invalid("mass_t must be a positive number"));
    }
    if entry.packing.is_some_and(|p| !(p.is_finite() && p > 0.0)) {
        return Err(invalid("packing must be a positive number (blocks × Dn² per m²)"));
    }
    let units = Units::parse(&entry.units).ok_or_else(|| CatalogError::UnknownUnits {
        catalog: catalog.to_path_buf(),
        block: block.clone(),
        units: entry.units.clone(),
    })?;
    let declared =
        match &entry.symmetry {
            Some(name) => Some(SymmetryGroup::from_name(name).map_err(|error| {
                CatalogError::UnknownSymmetry {
                    catalog: catalog.to_path_buf(),
                    block: block.clone(),
                    error,
                }
            })?),
            None => None,
        };
    let mesh_path = file::resolve_mesh_path(catalog, &entry.mesh);
    let mesh_error = |error| CatalogError::Mesh {
        catalog: catalog.to_path_buf(),
        block: block.clone(),
        error,
    };
    let bytes = mesh_bytes(catalog, entry, &mesh_path)?;
    let mut hasher = blake3::Hasher::new();
    hasher.update(&bytes);
    hasher.update(b"\0units=");
    hasher.update(units.as_str().as_bytes());
    let mesh_hash = *hasher.finalize().as_bytes();
    let mut mesh = mesh::read_mesh_bytes(&mesh_path, &bytes)
        .map_err(mesh_error)?
        .scaled(units.to_metres());
    let repair = mesh.repair();

    mesh.check_watertight()
        .map_err(|defect| CatalogError::NotWatertight {
            catalog: catalog.to_path_buf(),
            block: block.clone(),
            mesh: mesh_path.clone(),
            defect,
        })?;
    let volume = mesh.volume();
    if volume.is_nan() || volume <= 0.0 {
        return Err(CatalogError::NonPositiveVolume {
            catalog: catalog.to_path_buf(),
            block,
            mesh: mesh_path,
            volume_m3: volume,
        });
    }

    let tolerance = symmetry_check::default_tolerance(&mesh);
    let symmetry = match declared {
        None => symmetry_check::find_symmetry(&mesh, tolerance),
        Some(group) => match symmetry_check::verify(&group, &mesh, tolerance) {
            Ok(_) => group,
            Err(mismatch) => {
                // The declared group may hold about other axes than the standard ones.
                let found = symmetry_check::find_symmetry(&mesh, tolerance);
                if found.name == group.name {
                    found
                } else {
                    return Err(CatalogError::SymmetryMismatch {
                        catalog: catalog.to_path_buf(),
                        block,
                        mismatch: Box::new(mismatch),
                        found: format!("{} (order {})", found.name, found.order()),
                    });
                }
            }
        },
    };
    let declared = entry.symmetry.is_some();
    let mut block = BlockType::assemble(
        &entry.name,
        &entry.family,
        entry.mass_t,
        mesh,
        mesh_path,
        symmetry,
        declared,
        mesh_hash,
    );
    block.repair = repair;
    block.packing = entry.packing;
    Ok(block)
}
