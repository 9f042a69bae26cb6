//! `blockscan synth`: synthetic breakwater scenes (physics stacking + UAV/MBES
//! simulation) with truth plans and a manifest, for training and evaluation.

use crate::synth::write::{Manifest, MANIFEST_FORMAT, WriteOptions, write_manifest, write_scene};
use crate::synth::{Layout, Placement, SensorProfile, Sensors, SynthConfig, make_scene};
use anyhow::{Context, Result, bail};
use glam::DVec3;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Arguments of `blockscan synth`.
#[derive(clap::Args, Debug, Clone)]
pub struct SynthArgs {
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Block catalog (TOML); `built-in`: the catalog built into blockscan.
    #[arg(long, default_value = crate::shipped::CATALOG_NAME)]
    pub catalog: PathBuf,
    /// Block types and optional relative frequencies: `TP4,TP8` or `TP4:3,TP8:1`.
    #[arg(long, default_value = "TP4,TP8")]
    pub types: String,
    /// Blocks per scene; the area is sized for a two-layer armour of this many.
    #[arg(long, default_value_t = 50)]
    pub blocks: usize,
    /// Placement: random drops or crane placement on a grid.
    #[arg(long, value_enum, default_value_t = Placement::Random)]
    pub placement: Placement,
    /// Ground: a breakwater section (armour) or flat ground (a loose pile).
    #[arg(long, value_enum, default_value_t = Layout::Armour)]
    pub layout: Layout,
    /// Slope as run per rise, or a range each scene draws from: `1.5`, `1.3..2.0`.
    #[arg(long, default_value = "1.5")]
    pub slope: String,
    /// Toe berm height (m, scene z; the water level is the profile's, default 0).
    #[arg(long, default_value_t = -3.0, allow_hyphen_values = true)]
    pub toe_z: f64,
    /// Under-layer crest height (m, scene z).
    #[arg(long, default_value_t = 1.5, allow_hyphen_values = true)]
    pub crest_z: f64,
    /// Ground height of a loose pile (`--layout pile`; m, scene z).
    #[arg(long, default_value_t = 0.5, allow_hyphen_values = true)]
    pub ground_z: f64,
    /// Sensors measuring each scene.
    #[arg(long, value_enum, default_value_t = Sensors::Both)]
    pub sensor: Sensors,
    /// Water level (m, scene z); overrides the profile's `water_level_m`.
    #[arg(long, allow_hyphen_values = true)]
    pub water_level: Option<f64>,
    /// Sensor profile TOML (keys left out keep the defaults; see --print-profile).
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Variety file (TOML): ranges of bed, block shape and sensor values that each scene
    /// draws from with its seed (see `synth::variety`).
    #[arg(long)]
    pub variety: Option<PathBuf>,
    /// Number of scenes.
    #[arg(long, default_value_t = 1)]
    pub scenes: usize,
    /// Seed of the set; scene i gets its own seed derived from it (in the manifest).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Survey origin added to all written coordinates: `X,Y,Z`.
    #[arg(long, allow_hyphen_values = true)]
    pub origin: Option<String>,
    /// Write each sensor to its own file (`NAME_uav.ply`, `NAME_mbes.xyz`).
    #[arg(long)]
    pub split_sensors: bool,
    /// File name stem of the scenes (`scene` → scene_0000.ply ...; a single scene is just `scene.ply`).
    #[arg(long, default_value = "scene")]
    pub name: String,
    /// Print the sensor profile in use as TOML and exit.
    #[arg(long)]
    pub print_profile: bool,
}

/// The seed of scene `index` of a set made with `seed` (SplitMix64 of both, so that
/// sets with neighbouring seeds share no scene).
pub fn scene_seed(seed: u64, index: u64) -> u64 {
    let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Parses `TP4,TP8` / `TP4:3,TP8:1`.
pub fn parse_types(s: &str) -> Result<Vec<(String, f64)>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (name, w) = match part.split_once(':') {
            Some((n, w)) => (n.trim(), w.trim().parse::<f64>().with_context(|| format!("--types: bad weight in {part:?}"))?),
            None => (part, 1.0),
        };
        out.push((name.to_string(), w));
    }
    if out.is_empty() {
        bail!("--types: no type names in {s:?}");
    }
    Ok(out)
}

/// Parses `1.5` or `1.3..2.0`.
pub fn parse_slope(s: &str) -> Result<(f64, f64)> {
    let parse = |t: &str| t.trim().parse::<f64>().with_context(|| format!("--slope: {t:?} is not a number"));
    let (a, b) = match s.split_once("..") {
        Some((a, b)) => (parse(a)?, parse(b)?),
        None => {
            let a = parse(s)?;
            (a, a)
        }
    };
    if !(a > 0.0 && b >= a && b.is_finite()) {
        bail!("--slope: {s:?} must be a positive run per rise or an increasing range");
    }
    Ok((a, b))
}

/// Parses `X,Y,Z`.
pub fn parse_origin(s: &str) -> Result<DVec3> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>().with_context(|| format!("--origin: {t:?} is not a number")))
        .collect::<Result<_>>()?;
    match v.as_slice() {
        [x, y, z] if x.is_finite() && y.is_finite() && z.is_finite() => Ok(DVec3::new(*x, *y, *z)),
        _ => bail!("--origin wants X,Y,Z, got {s:?}"),
    }
}

/// The configuration the arguments describe.
pub fn config_from(args: &SynthArgs) -> Result<SynthConfig> {
    let mut profile = match &args.profile {
        Some(p) => SensorProfile::read(p)?,
        None => SensorProfile::default(),
    };
    if let Some(w) = args.water_level {
        profile.water_level_m = w;
        profile.validate().map_err(|e| anyhow::anyhow!("--water-level: {e}"))?;
    }
    let origin = match &args.origin {
        Some(s) => parse_origin(s)?,
        None => DVec3::ZERO,
    };
    Ok(SynthConfig {
        types: parse_types(&args.types)?,
        blocks: args.blocks,
        placement: args.placement,
        layout: args.layout,
        slope_run: parse_slope(&args.slope)?,
        toe_z: args.toe_z,
        crest_z: args.crest_z,
        pile_ground_z: args.ground_z,
        sensors: args.sensor,
        profile,
        origin: origin.to_array(),
        variety: match &args.variety {
            Some(p) => crate::synth::Variety::read(p)?,
            None => crate::synth::Variety::default(),
        },
        ..SynthConfig::default()
    })
}

/// The catalog reference written into truth plans: relative to the output folder when
/// both are relative paths of this working directory, else absolute.
fn catalog_ref(catalog: &Path, out: &Path) -> String {
    match (std::fs::canonicalize(catalog), std::fs::canonicalize(out)) {
        (Ok(c), Ok(o)) => relative(&o, &c).unwrap_or(c).display().to_string(),
        _ => catalog.display().to_string(),
    }
}

fn relative(from_dir: &Path, to: &Path) -> Option<PathBuf> {
    let a: Vec<_> = from_dir.components().collect();
    let b: Vec<_> = to.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return None;
    }
    let mut p = PathBuf::new();
    for _ in common..a.len() {
        p.push("..");
    }
    for c in &b[common..] {
        p.push(c.as_os_str());
    }
    Some(p)
}

/// Runs `blockscan synth`.
pub fn run(args: SynthArgs) -> Result<()> {
    let config = config_from(&args)?;
    if args.print_profile {
        print!("{}", config.profile.to_toml());
        return Ok(());
    }
    if args.scenes == 0 {
        bail!("--scenes must be at least 1");
    }
    let catalog = crate::shipped::load_catalog(Some(&args.catalog))?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let cref = catalog_ref(&args.catalog, &args.out);
    let origin = DVec3::from_array(config.origin);
    let digits = (args.scenes.max(2) - 1).to_string().len().max(4);
    let bar = ProgressBar::new(args.scenes as u64);
    bar.set_style(
        ProgressStyle::with_template("synth {bar:40} {pos}/{len} scenes  {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let results: Vec<Result<crate::synth::write::SceneEntry>> = (0..args.scenes)
        .into_par_iter()
        .map(|i| {
            let seed = scene_seed(args.seed, i as u64);
            let scene = make_scene(&catalog, &config, seed)?;
            let name = if args.scenes == 1 { args.name.clone() } else { format!("{}_{:0digits$}", args.name, i) };
            let entry = write_scene(&scene, &catalog, &cref, &args.out, &name, origin, WriteOptions { split_sensors: args.split_sensors })?;
            bar.inc(1);
            Ok(entry)
        })
        .collect();
    bar.finish_and_clear();
    let scenes = results.into_iter().collect::<Result<Vec<_>>>()?;
    let manifest = Manifest {
        format: MANIFEST_FORMAT.to_string(),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        catalog: cref,
        type_names: catalog.blocks.iter().map(|b| b.name.clone()).collect(),
        config,
        scenes,
    };
    let path = args.out.join("manifest.json");
    write_manifest(&path, &manifest)?;
    let blocks: usize = manifest.scenes.iter().map(|s| s.blocks).sum();
    let uav: usize = manifest.scenes.iter().map(|s| s.uav_points).sum();
    let mbes: usize = manifest.scenes.iter().map(|s| s.mbes_points).sum();
    println!(
        "{} scenes, {blocks} blocks, {uav} UAV + {mbes} MBES points → {}",
        manifest.scenes.len(),
        path.display()
    );
    Ok(())
}
