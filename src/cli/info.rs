//! `blockscan info [FILE...]`: format, point count, bounds, fields and density per file,
//! and which block catalog and segmentation network `detect` would use (name and hash).

use crate::cloud::{plan_density, read_cloud, Sensor};
use anyhow::Result;
use serde::Serialize;
use std::path::PathBuf;

/// Arguments of `blockscan info`.
#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    /// Point-cloud files (PLY, LAS, LAZ, XYZ/TXT/CSV).
    pub files: Vec<PathBuf>,
    /// Block catalog to describe (default: the built-in one).
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// Segmentation model folder to describe (default: the built-in network).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// What `info` reports for one file.
#[derive(Debug, Serialize)]
pub struct FileInfo {
    /// The file as given.
    pub path: String,
    /// ply, las, laz or xyz.
    pub format: String,
    /// Points read (non-finite ones excluded).
    pub points: usize,
    /// Points skipped for NaN/infinite coordinates.
    pub skipped_non_finite: usize,
    /// Lower corner, survey frame.
    pub min: [f64; 3],
    /// Upper corner, survey frame.
    pub max: [f64; 3],
    /// Per-point properties.
    pub fields: Vec<String>,
    /// Mean points per m² of occupied plan area.
    pub density_per_m2: f64,
    /// Occupied plan area (m²).
    pub plan_area_m2: f64,
    /// Sensor guessed from the file name, if any.
    pub sensor_guess: Option<Sensor>,
}

/// Reads each file and describes it.
pub fn describe(files: &[PathBuf]) -> Result<Vec<FileInfo>> {
    files
        .iter()
        .map(|path| {
            let (cloud, _origin) = read_cloud(path, None)?;
            let density = plan_density(&cloud);
            Ok(FileInfo {
                path: path.display().to_string(),
                format: cloud.format.name().to_string(),
                points: cloud.len(),
                skipped_non_finite: cloud.skipped_non_finite,
                min: cloud.bounds.min.to_array(),
                max: cloud.bounds.max.to_array(),
                fields: cloud.field_names(),
                density_per_m2: density.per_m2,
                plan_area_m2: density.area_m2,
                sensor_guess: Sensor::guess_from_path(path),
            })
        })
        .collect()
}

/// Runs `blockscan info`.
pub fn run(args: InfoArgs) -> Result<()> {
    let infos = describe(&args.files)?;
    let catalog = crate::shipped::load_catalog(args.catalog.as_deref())?;
    let model = crate::shipped::ModelSource::from_option(args.model.as_deref());
    let provenance = crate::shipped::Provenance::of(&catalog, Some(&model))?;
    if args.json {
        let json = serde_json::json!({ "version": env!("CARGO_PKG_VERSION"), "defaults": provenance, "files": infos });
        println!("{}", serde_json::to_string_pretty(&json)?);
        return Ok(());
    }
    println!("blockscan {}: {}", env!("CARGO_PKG_VERSION"), provenance.line());
    println!("  types    {}", provenance.catalog_types.join(" "));
    for i in &infos {
        println!("{}", i.path);
        println!("  format   {}", i.format);
        println!("  points   {}{}", i.points, if i.skipped_non_finite > 0 { format!(" ({} skipped: NaN/inf coordinates)", i.skipped_non_finite) } else { String::new() });
        println!("  min      {:.3} {:.3} {:.3}", i.min[0], i.min[1], i.min[2]);
        println!("  max      {:.3} {:.3} {:.3}", i.max[0], i.max[1], i.max[2]);
        println!("  fields   {}", i.fields.join(" "));
        println!("  density  {:.1} points/m² over {:.0} m² of plan area", i.density_per_m2, i.plan_area_m2);
        if let Some(s) = i.sensor_guess {
            println!("  sensor   {s} (guessed from the file name)");
        }
    }
    Ok(())
}
