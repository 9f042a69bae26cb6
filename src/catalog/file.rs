//! The catalog file (TOML): one `[[block]]` table per block type.
//!
//! ```toml
//! [[block]]
//! name = "TP2"                      # unique
//! mesh = "meshes/tetrapod_2t.ply"   # .ply/.obj/.stl, relative to this file or absolute
//! units = "m"                       # "m" (default) or "mm"
//! family = "tetrapod"               # optional; types of one family differ in size
//! mass_t = 2.0                      # optional, tonnes
//! symmetry = "tetrahedral"          # optional: none, c2.., d2.., tetrahedral, octahedral;
//!                                   # computed from the mesh when absent
//! ```
//! Unknown keys are errors, so that a misspelt key is not silently ignored.

use super::CatalogError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The parsed catalog file, before any mesh is read.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CatalogFile {
    /// The `[[block]]` entries in file order.
    #[serde(default, rename = "block")]
    pub blocks: Vec<BlockEntry>,
}

/// One `[[block]]` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockEntry {
    /// Unique type name, e.g. "TP2".
    pub name: String,
    /// Mesh path as written (relative to the catalog file, or absolute).
    pub mesh: String,
    /// "m" or "mm".
    #[serde(default = "default_units")]
    pub units: String,
    /// Block family, e.g. "tetrapod" (empty when not given).
    #[serde(default)]
    pub family: String,
    /// Nominal mass in tonnes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_t: Option<f64>,
    /// Declared symmetry group name; computed from the mesh when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symmetry: Option<String>,
    /// Nominal packing density of a complete armour layer of this type: blocks × Dn² per m²
    /// of armour surface (Dn = volume^(1/3), m), as the design guidance gives it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub packing: Option<f64>,
}

fn default_units() -> String {
    "m".into()
}

/// Length units of a mesh file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    /// Metres.
    Metres,
    /// Millimetres.
    Millimetres,
}

impl Units {
    /// Parses "m" or "mm" (case-insensitive).
    pub fn parse(s: &str) -> Option<Units> {
        match s.trim().to_ascii_lowercase().as_str() {
            "m" => Some(Units::Metres),
            "mm" => Some(Units::Millimetres),
            _ => None,
        }
    }

    /// Metres per unit.
    pub fn to_metres(self) -> f64 {
        match self {
            Units::Metres => 1.0,
            Units::Millimetres => 1e-3,
        }
    }

    /// The catalog spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Units::Metres => "m",
            Units::Millimetres => "mm",
        }
    }
}

impl CatalogFile {
    /// Reads and parses a catalog file.
    pub fn read(path: &Path) -> Result<CatalogFile, CatalogError> {
        let text = std::fs::read_to_string(path).map_err(|error| CatalogError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        CatalogFile::parse(path, &text)
    }

    /// Parses catalog text; `path` names the file in errors.
    pub fn parse(path: &Path, text: &str) -> Result<CatalogFile, CatalogError> {
        toml::from_str(text).map_err(|e| CatalogError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// The catalog as TOML, each line of `header` written first as a `#` comment.
    pub fn to_toml(&self, header: &str) -> String {
        let mut out = String::new();
        for line in header.lines() {
            out.push_str(if line.is_empty() { "#" } else { "# " });
            out.push_str(line);
            out.push('\n');
        }
        for b in &self.blocks {
            out.push_str("\n[[block]]\n");
            out.push_str(&format!("name = {}\n", quote(&b.name)));
            out.push_str(&format!("mesh = {}\n", quote(&b.mesh)));
            out.push_str(&format!("units = {}\n", quote(&b.units)));
            out.push_str(&format!("family = {}\n", quote(&b.family)));
            if let Some(m) = b.mass_t {
                out.push_str(&format!("mass_t = {}\n", toml::Value::Float(m)));
            }
            if let Some(s) = &b.symmetry {
                out.push_str(&format!("symmetry = {}\n", quote(s)));
            }
            if let Some(p) = b.packing {
                out.push_str(&format!("packing = {}\n", toml::Value::Float(p)));
            }
        }
        out
    }

    /// Writes the catalog atomically (see [`CatalogFile::to_toml`]).
    pub fn write(&self, path: &Path, header: &str) -> Result<(), CatalogError> {
        crate::fs::write_bytes_atomic(path, self.to_toml(header).as_bytes()).map_err(|error| {
            CatalogError::Write {
                path: path.to_path_buf(),
                error,
            }
        })
    }
}

/// `mesh` as written in the catalog at `catalog_path`, resolved: absolute paths as they
/// are, relative ones against the catalog's folder.
pub fn resolve_mesh_path(catalog_path: &Path, mesh: &str) -> PathBuf {
    let mesh = Path::new(mesh);
    if mesh.is_absolute() {
        mesh.to_path_buf()
    } else {
        catalog_path.parent().unwrap_or(Path::new("")).join(mesh)
    }
}

fn quote(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_with_header() {
        let file = CatalogFile {
            blocks: vec![
                BlockEntry {
                    name: "TP \"2\"".into(),
                    mesh: "meshes/a.ply".into(),
                    units: "mm".into(),
                    family: "tetrapod".into(),
                    mass_t: Some(2.0),
                    symmetry: Some("tetrahedral".into()),
                    packing: Some(1.04),
                },
                BlockEntry {
                    name: "X".into(),
                    mesh: "/abs/b.stl".into(),
                    units: "m".into(),
                    family: String::new(),
                    mass_t: None,
                    symmetry: None,
                    packing: None,
                },
            ],
        };
        let text = file.to_toml("made by a test\n\nsecond line");
        assert!(text.starts_with("# made by a test\n#\n# second line\n"));
        assert_eq!(
            CatalogFile::parse(Path::new("c.toml"), &text).unwrap(),
            file
        );
    }

    #[test]
    fn defaults_and_unknown_keys() {
        let f = CatalogFile::parse(
            Path::new("c.toml"),
            "[[block]]\nname = \"A\"\nmesh = \"a.obj\"\n",
        )
        .unwrap();
        assert_eq!(f.blocks[0].units, "m");
        assert_eq!(f.blocks[0].symmetry, None);
        let e = CatalogFile::parse(
            Path::new("c.toml"),
            "[[block]]\nname = \"A\"\nmesh = \"a.obj\"\nsymetry = \"d2\"\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("c.toml") && e.contains("symetry"), "{e}");
    }

    #[test]
    fn mesh_paths() {
        assert_eq!(
            resolve_mesh_path(Path::new("/x/cat.toml"), "m/a.ply"),
            PathBuf::from("/x/m/a.ply")
        );
        assert_eq!(
            resolve_mesh_path(Path::new("cat.toml"), "a.ply"),
            PathBuf::from("a.ply")
        );
        assert_eq!(
            resolve_mesh_path(Path::new("/x/cat.toml"), "/abs/a.ply"),
            PathBuf::from("/abs/a.ply")
        );
    }
}
