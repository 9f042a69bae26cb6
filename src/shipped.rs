//! The block catalog and the segmentation network built into the binary, so that an
//! installed `blockscan` works from any folder; `--catalog` and `--model` replace them.
//! Both are identified by name and hash in plans, closing tables and `blockscan info`.

use crate::catalog::{Catalog, CatalogError};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The built-in catalog's name: its `path` in messages and the `catalog` of the plans made
/// with it. Giving this name as a catalog path loads the built-in catalog.
pub const CATALOG_NAME: &str = "built-in";
/// The built-in network's name in messages.
pub const MODEL_NAME: &str = "built-in";

const CATALOG_TOML: &str = include_str!("../assets/blocks/catalog.toml");
/// The built-in catalog's meshes, by the `mesh` string of their entries.
const MESHES: &[(&str, &[u8])] = &[
    ("meshes/tetrapod_2t.ply", include_bytes!("../assets/blocks/meshes/tetrapod_2t.ply")),
    ("meshes/tetrapod_4t.ply", include_bytes!("../assets/blocks/meshes/tetrapod_4t.ply")),
    ("meshes/tetrapod_8t.ply", include_bytes!("../assets/blocks/meshes/tetrapod_8t.ply")),
    ("meshes/tetrapod_16t.ply", include_bytes!("../assets/blocks/meshes/tetrapod_16t.ply")),
    ("meshes/tetrapod_25t.ply", include_bytes!("../assets/blocks/meshes/tetrapod_25t.ply")),
    ("meshes/dolos_5t.ply", include_bytes!("../assets/blocks/meshes/dolos_5t.ply")),
    ("meshes/dolos_10t.ply", include_bytes!("../assets/blocks/meshes/dolos_10t.ply")),
];
const MODEL_CONFIG: &str = include_str!("../assets/models/segment/config.json");
const MODEL_WEIGHTS: &[u8] = include_bytes!("../assets/models/segment/model.bpk");

/// The built-in block catalog (the one in `assets/blocks` when this binary was built).
pub fn catalog() -> Result<Catalog, CatalogError> {
    Catalog::from_memory(Path::new(CATALOG_NAME), CATALOG_TOML, MESHES)
}

/// Whether `path` names the built-in catalog rather than a file.
pub fn is_builtin_catalog(path: &Path) -> bool {
    path.as_os_str() == CATALOG_NAME
}

/// The catalog file at `path`, or the built-in one for `None` or [`CATALOG_NAME`].
pub fn load_catalog(path: Option<&Path>) -> Result<Catalog, CatalogError> {
    match path {
        Some(p) if !is_builtin_catalog(p) => Catalog::load(p),
        _ => catalog(),
    }
}

/// Where a segmentation network comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelSource {
    /// The network built into the binary (trained by `blockscan train`, see
    /// `assets/models/segment/README.md`).
    BuiltIn,
    /// A model folder (`config.json` + `model.bpk`, `train`'s output).
    Dir(PathBuf),
}

impl ModelSource {
    /// The model folder `dir`, or the built-in network for `None`.
    pub fn from_option(dir: Option<&Path>) -> ModelSource {
        dir.map_or(ModelSource::BuiltIn, |d| ModelSource::Dir(d.to_path_buf()))
    }

    /// Its name in messages: [`MODEL_NAME`] or the folder.
    pub fn name(&self) -> String {
        match self {
            ModelSource::BuiltIn => MODEL_NAME.to_string(),
            ModelSource::Dir(d) => d.display().to_string(),
        }
    }

    /// blake3 of the config text and the weights (16 hex digits), identifying the network.
    /// A model folder without them is an error naming the missing file.
    pub fn hash(&self) -> anyhow::Result<String> {
        let read = |path: PathBuf| std::fs::read(&path).map_err(|e| anyhow::anyhow!("{}: {e} (a model folder holds config.json and model.bpk, `train`'s output)", path.display()));
        let (config, weights) = match self {
            ModelSource::BuiltIn => (MODEL_CONFIG.as_bytes().to_vec(), MODEL_WEIGHTS.to_vec()),
            ModelSource::Dir(d) => (read(d.join("config.json"))?, read(d.join("model.bpk"))?),
        };
        let mut hasher = blake3::Hasher::new();
        hasher.update(&config);
        hasher.update(b"\0weights=");
        hasher.update(&weights);
        Ok(short_hex(hasher.finalize().as_bytes()))
    }

    /// The network, ready for inference.
    #[cfg(feature = "learn")]
    pub fn load(&self) -> anyhow::Result<crate::segment::infer::Segmenter> {
        use crate::segment::infer::Segmenter;
        match self {
            ModelSource::BuiltIn => Segmenter::from_bytes(
                MODEL_CONFIG,
                Path::new("built-in config.json"),
                MODEL_WEIGHTS.to_vec(),
                Path::new("built-in model.bpk"),
            ),
            ModelSource::Dir(d) => Segmenter::load(d),
        }
    }
}

/// blake3 over the catalog's block names, masses and mesh hashes (16 hex digits).
pub fn catalog_hash(catalog: &Catalog) -> String {
    let mut hasher = blake3::Hasher::new();
    for b in &catalog.blocks {
        hasher.update(b.name.as_bytes());
        hasher.update(b"\0");
        hasher.update(&b.mass_t.unwrap_or(0.0).to_le_bytes());
        hasher.update(&b.mesh_hash);
    }
    short_hex(hasher.finalize().as_bytes())
}

fn short_hex(bytes: &[u8]) -> String {
    bytes.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// What a run used, by name and hash (for closing tables and `blockscan info --json`).
#[derive(Clone, Debug, Serialize)]
pub struct Provenance {
    /// The catalog: [`CATALOG_NAME`] or its file.
    pub catalog: String,
    /// [`catalog_hash`] of it.
    pub catalog_hash: String,
    /// Block types in the catalog.
    pub catalog_types: Vec<String>,
    /// The segmentation network ([`ModelSource::name`]), or `None` where none was used.
    pub model: Option<String>,
    /// [`ModelSource::hash`] of it.
    pub model_hash: Option<String>,
}

impl Provenance {
    /// The provenance of `catalog` and `model` (`None`: no network used).
    pub fn of(catalog: &Catalog, model: Option<&ModelSource>) -> anyhow::Result<Provenance> {
        Ok(Provenance {
            catalog: catalog.path.display().to_string(),
            catalog_hash: catalog_hash(catalog),
            catalog_types: catalog.blocks.iter().map(|b| b.name.clone()).collect(),
            model: model.map(ModelSource::name),
            model_hash: model.map(ModelSource::hash).transpose()?,
        })
    }

    /// One line for a closing table.
    pub fn line(&self) -> String {
        let model = match (&self.model, &self.model_hash) {
            (Some(m), Some(h)) => format!("network {m} ({h})"),
            _ => "no network".to_string(),
        };
        format!("catalog {} ({}), {model}", self.catalog, self.catalog_hash)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_catalog_matches_the_assets_folder() {
        let built_in = catalog().expect("built-in catalog");
        let on_disk = Catalog::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/blocks/catalog.toml")).expect("assets catalog");
        assert_eq!(catalog_hash(&built_in), catalog_hash(&on_disk));
        assert_eq!(built_in.blocks.len(), on_disk.blocks.len());
    }

    #[test]
    fn builtin_model_hash_matches_the_assets_folder() {
        let dir = ModelSource::Dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/segment"));
        assert_eq!(ModelSource::BuiltIn.hash().expect("hash"), dir.hash().expect("hash"));
    }
}
