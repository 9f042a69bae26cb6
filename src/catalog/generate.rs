//! The built-in catalog: parametric Tetrapods at Japanese standard masses and Dolos-like
//! blocks, written as binary PLY meshes plus a catalog TOML (`blockscan blocks generate`).
//!
//! Each block's size is solved from its mass: mass = volume × [`CONCRETE_DENSITY_T_M3`],
//! using the parametric mesh's actual volume (volume scales with size³), rounded to the
//! millimetre. TP4 and TP8 differ by 26 % in height, DL5 and DL10 likewise: pairs of types
//! one family apart in size, for the type-classification tests.

use super::file::{BlockEntry, CatalogFile};
use super::parametric::{dolos, tetrapod};
use super::{CatalogError, TriMesh, mesh};
use std::path::{Path, PathBuf};

/// Density of the concrete the masses assume (t/m³).
pub const CONCRETE_DENSITY_T_M3: f64 = 2.3;
/// Tetrapod masses in the built-in catalog (t), from the Japanese standard series.
pub const TETRAPOD_MASSES_T: [f64; 5] = [2.0, 4.0, 8.0, 16.0, 25.0];
/// Dolos-like masses in the built-in catalog (t).
pub const DOLOS_MASSES_T: [f64; 2] = [5.0, 10.0];

/// The parametric shape families.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// [`tetrapod`], sized by standing height.
    Tetrapod,
    /// [`dolos`], sized by overall length.
    Dolos,
}

impl Shape {
    /// The mesh of this shape with z-extent `height` metres.
    pub fn mesh(self, height: f64) -> TriMesh {
        match self {
            Shape::Tetrapod => tetrapod(height),
            Shape::Dolos => dolos(height),
        }
    }

    /// Family name in the catalog.
    pub fn family(self) -> &'static str {
        match self {
            Shape::Tetrapod => "tetrapod",
            Shape::Dolos => "dolos",
        }
    }

    /// Nominal packing density of a two-layer armour of this shape (blocks × Dn² per m²):
    /// layer coefficient × 2 layers × (1 − porosity), Shore Protection Manual (1984),
    /// Table 7-13: tetrapods 1.04 × 2 × 0.50, Dolos 0.94 × 2 × 0.56.
    pub fn packing(self) -> f64 {
        match self {
            Shape::Tetrapod => 1.04,
            Shape::Dolos => 0.83,
        }
    }

    /// Symmetry name in the catalog.
    pub fn symmetry(self) -> &'static str {
        match self {
            Shape::Tetrapod => "tetrahedral",
            Shape::Dolos => "d2",
        }
    }

    /// The height (m, rounded to mm) at which this shape weighs `mass_t` tonnes.
    pub fn height_for_mass(self, mass_t: f64) -> f64 {
        let unit_volume = self.mesh(1.0).volume();
        let h = (mass_t / CONCRETE_DENSITY_T_M3 / unit_volume).cbrt();
        (h * 1000.0).round() / 1000.0
    }
}

/// One block of the built-in catalog.
#[derive(Clone, Debug, PartialEq)]
pub struct StandardBlock {
    /// Type name, e.g. "TP8".
    pub name: String,
    /// The shape.
    pub shape: Shape,
    /// Nominal mass (t).
    pub mass_t: f64,
    /// Height solved from the mass (m).
    pub height: f64,
    /// Mesh path relative to the catalog folder.
    pub mesh_file: String,
}

/// The blocks of the built-in catalog.
pub fn standard_blocks() -> Vec<StandardBlock> {
    let make = |prefix: &str, shape: Shape, mass_t: f64| StandardBlock {
        name: format!("{prefix}{mass_t}"),
        shape,
        mass_t,
        height: shape.height_for_mass(mass_t),
        mesh_file: format!("meshes/{}_{mass_t}t.ply", shape.family()),
    };
    let tetrapods = TETRAPOD_MASSES_T
        .iter()
        .map(|&m| make("TP", Shape::Tetrapod, m));
    let dolosse = DOLOS_MASSES_T.iter().map(|&m| make("DL", Shape::Dolos, m));
    tetrapods.chain(dolosse).collect()
}

/// Writes the built-in catalog to `out`: meshes under `out/meshes/` (binary PLY) and
/// `out/catalog.toml`; returns the catalog path. Existing files are replaced atomically.
pub fn write_standard_catalog(out: &Path) -> Result<PathBuf, CatalogError> {
    let meshes = out.join("meshes");
    std::fs::create_dir_all(&meshes).map_err(|error| CatalogError::Write {
        path: meshes.clone(),
        error,
    })?;
    let mut file = CatalogFile::default();
    for b in standard_blocks() {
        let path = out.join(&b.mesh_file);
        mesh::write_ply(&path, &b.shape.mesh(b.height)).map_err(|e| match e {
            mesh::MeshError::Io { path, error } => CatalogError::Write { path, error },
            other => CatalogError::Write {
                path: path.clone(),
                error: std::io::Error::other(other.to_string()),
            },
        })?;
        file.blocks.push(BlockEntry {
            name: b.name,
            mesh: b.mesh_file,
            units: "m".into(),
            family: b.shape.family().into(),
            mass_t: Some(b.mass_t),
            symmetry: Some(b.shape.symmetry().into()),
            packing: Some(b.shape.packing()),
        });
    }
    let catalog = out.join("catalog.toml");
    let header = format!(
        "Block catalog made by `blockscan blocks generate`: parametric Tetrapods (Shore Protection\n\
         Manual proportions) and Dolos-like blocks; masses assume concrete of {CONCRETE_DENSITY_T_M3} t/m³ and each\n\
         size was solved from its mesh's volume. Do not edit by hand; regenerate with\n\
         \n    blockscan blocks generate --out DIR\n\
         \nwhere DIR is this file's folder (assets/blocks for the catalog shipped with blockscan).\n"
    );
    file.write(&catalog, &header)?;
    Ok(catalog)
}
