//! Synthetic breakwater scenes: blocks of the catalog stacked by physics (rapier) on a
//! breakwater section, measured by simulated UAV photogrammetry and multibeam sonar, with
//! exact truth. The segmentation network learns from these, and every accuracy figure is
//! measured on them.
//!
//! Flow: [`section`] (ground mesh) → [`stack`] (rapier, compound colliders from
//! [`collider`]) → [`scene_mesh`] (posed meshes + ground, one BVH) → [`uav`] / [`mbes`]
//! (ray casting, noise, thinning to density, per [`profile`]) → [`write`] (PLY + truth
//! plan + manifest).

pub mod casting;
pub mod check;
pub mod collider;
pub mod mbes;
pub mod profile;
pub mod scene_mesh;
pub mod section;
pub mod sensor;
pub mod stack;
pub mod uav;
pub mod variety;
pub mod write;

use crate::catalog::{BlockType, Catalog};
use crate::cloud::Sensor;
use crate::plan::{Block, Plan};
use glam::{DMat3, DVec3};
pub use profile::{MbesProfile, SensorProfile, UavProfile};
use scene_mesh::SceneMesh;
pub use section::Section;
use sensor::{Area, SimPoint};
pub use stack::{PlacedBlock, Placement, StackParams, StackReport};
use std::time::Instant;
pub use variety::{Variety, VarietyDraw};

/// Which sensors measure a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sensors {
    /// UAV photogrammetry only (above the water level).
    Uav,
    /// Multibeam only (below the water level).
    Mbes,
    /// Both, split at the water level, as real surveys are merged.
    Both,
}

impl Sensors {
    /// True when the UAV flies.
    pub fn uav(self) -> bool {
        matches!(self, Sensors::Uav | Sensors::Both)
    }
    /// True when the ship sails.
    pub fn mbes(self) -> bool {
        matches!(self, Sensors::Mbes | Sensors::Both)
    }
}

/// What the blocks lie on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// A breakwater section: toe berm, armour slope, crest; a two-layer armour.
    Armour,
    /// A loose pile on flat ground.
    Pile,
}

/// Everything that defines a family of scenes (the seed picks one).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SynthConfig {
    /// Catalog type names used, with their relative frequency.
    pub types: Vec<(String, f64)>,
    /// Blocks per scene.
    pub blocks: usize,
    /// Placement mode.
    pub placement: Placement,
    /// Ground layout.
    pub layout: Layout,
    /// Slope run per unit rise; each scene draws one from this range (1.3–2 on site).
    pub slope_run: (f64, f64),
    /// Toe berm height (m, scene z).
    pub toe_z: f64,
    /// Crest height of the under-layer (m, scene z).
    pub crest_z: f64,
    /// Under-layer roughness amplitude (m).
    pub roughness_m: f64,
    /// Ground height of a loose pile (m, scene z).
    pub pile_ground_z: f64,
    /// Sensors.
    pub sensors: Sensors,
    /// Sensor parameters.
    pub profile: SensorProfile,
    /// Survey origin added to every written coordinate.
    pub origin: [f64; 3],
    /// Ranges of ground, shape and sensor variation each scene draws from.
    #[serde(default)]
    pub variety: Variety,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            types: vec![("TP4".into(), 1.0), ("TP8".into(), 1.0)],
            blocks: 50,
            placement: Placement::Random,
            layout: Layout::Armour,
            slope_run: (1.5, 1.5),
            toe_z: -3.0,
            crest_z: 1.5,
            roughness_m: 0.12,
            pile_ground_z: 0.5,
            sensors: Sensors::Both,
            profile: SensorProfile::default(),
            origin: [0.0; 3],
            variety: Variety::default(),
        }
    }
}

/// A scene that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A type named in the configuration is not in the catalog.
    #[error("type {name:?} is not in the catalog {catalog} (it has: {known})")]
    UnknownType {
        /// The name asked for.
        name: String,
        /// The catalog file.
        catalog: String,
        /// The names it has.
        known: String,
    },
    /// A value of the configuration out of range.
    #[error("{0}")]
    Config(String),
    /// The ray-casting structure could not be built.
    #[error("{0}")]
    Mesh(String),
}

/// Seconds spent in each stage of one scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Ground mesh, colliders and rapier stacking.
    pub stack_s: f64,
    /// Ray casting, noise, thinning (both sensors).
    pub measure_s: f64,
    /// Writing the cloud and the truth.
    pub write_s: f64,
}

/// One generated scene.
pub struct SynthScene {
    /// The seed that made it.
    pub seed: u64,
    /// The ground it was built on.
    pub section: Section,
    /// Catalog index of each placed block's type (parallel to `blocks`).
    pub type_codes: Vec<i32>,
    /// The settled blocks; block `i` has instance id `i + 1`.
    pub blocks: Vec<PlacedBlock>,
    /// Simulated measurements, UAV first.
    pub points: Vec<SimPoint>,
    /// What the stacking did.
    pub stack: StackReport,
    /// Time per stage.
    pub times: StageTimes,
    /// What this scene drew from the configuration's variety (`None` when nothing varies).
    pub variety: Option<VarietyDraw>,
}

impl SynthScene {
    /// The truth plan: exact poses, survey frame, `points` = measured points per block.
    pub fn truth_plan(&self, catalog: &Catalog, catalog_ref: &str, origin: DVec3) -> Plan {
        let mut plan = Plan::new(origin, catalog_ref);
        let mut counts = vec![0u64; self.blocks.len() + 1];
        for p in &self.points {
            if p.instance > 0 && (p.instance as usize) < counts.len() {
                counts[p.instance as usize] += 1;
            }
        }
        for (i, (b, &code)) in self.blocks.iter().zip(&self.type_codes).enumerate() {
            let name = catalog.blocks.get(code as usize).map(|t| t.name.clone()).unwrap_or_default();
            let rotation = DMat3::from_quat(b.rotation.as_dquat().normalize());
            let position = origin + b.translation.as_dvec3();
            let mut block = Block::new(i as u32 + 1, name, position, rotation);
            block.points = counts[i + 1];
            block.fitness = 1.0;
            plan.blocks.push(block);
        }
        plan
    }
}

/// The configured types: the catalog entries, their catalog indices and their weights.
type ResolvedTypes<'c> = (Vec<&'c BlockType>, Vec<i32>, Vec<f64>);

fn resolve_types<'c>(catalog: &'c Catalog, config: &SynthConfig) -> Result<ResolvedTypes<'c>, SynthError> {
    let mut types = Vec::new();
    let mut codes = Vec::new();
    let mut weights = Vec::new();
    for (name, w) in &config.types {
        let Some(i) = catalog.blocks.iter().position(|b| &b.name == name) else {
            return Err(SynthError::UnknownType {
                name: name.clone(),
                catalog: catalog.path.display().to_string(),
                known: catalog.blocks.iter().map(|b| b.name.as_str()).collect::<Vec<_>>().join(", "),
            });
        };
        if !(w.is_finite() && *w > 0.0) {
            return Err(SynthError::Config(format!("type {name}: weight must be positive, not {w}")));
        }
        types.push(&catalog.blocks[i]);
        codes.push(i as i32);
        weights.push(*w);
    }
    if types.is_empty() {
        return Err(SynthError::Config("no block types given".into()));
    }
    Ok((types, codes, weights))
}

/// The ground for a scene of this configuration and seed, sized so that `blocks` blocks
/// make a two-layer armour (a loose layer over its lower part, or a pile) on it; `draw`
/// gives its bed, cap and berm.
pub fn section_for(config: &SynthConfig, types: &[&BlockType], weights: &[f64], seed: u64, draw: Option<&VarietyDraw>) -> Section {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5EC7_1011);
    let (a, b) = config.slope_run;
    let slope_run = if b > a { rng.random_range(a..b) } else { a };
    let h = types.iter().map(|t| t.height).fold(0.0, f64::max);
    let dn = stack::mean_nominal_diameter(types, weights);
    let slope_area = config.blocks as f64 * dn * dn / stack::TWO_LAYER_PACKING;
    let mut s = Section {
        length_m: 1.0,
        toe_z: config.toe_z,
        toe_width_m: 1.5 * h,
        crest_z: config.crest_z,
        crest_width_m: 1.0 * h,
        slope_run,
        roughness_m: config.roughness_m,
        flat: config.layout == Layout::Pile,
        seed,
        stone_size_m: 0.0,
        crest_cap_m: 0.0,
        berm_width_m: 0.0,
        berm_z: 0.5 * (config.toe_z + config.crest_z),
    };
    if let Some(d) = draw {
        if d.bed == variety::BedKind::Rubble {
            s.stone_size_m = d.stone_size_h * h;
        }
        s.crest_cap_m = d.crest_cap_m;
        s.berm_width_m = d.berm_width_h * h;
    }
    if s.flat {
        s.toe_z = config.pile_ground_z;
        s.crest_z = config.pile_ground_z;
        // A heap spreads over roughly twice the area of a two-layer carpet.
        s.length_m = (2.0 * slope_area).sqrt().max(3.0 * h);
    } else if config.placement == Placement::Loose {
        // One sparse layer over the toe and the lower slope; the rest stays bare.
        let covered = s.toe_width_m + stack::LOOSE_SLOPE_SHARE * s.slope_width_m();
        let area = config.blocks as f64 * dn * dn / stack::LOOSE_PACKING;
        s.length_m = (area / covered).max(1.8 * h);
    } else {
        s.length_m = (slope_area / s.surface_width_m()).max(1.8 * h);
    }
    s
}

/// The configured types as cast in this scene: varied moulds and worn edges (the catalog's
/// own types where the draw leaves shapes nominal).
fn cast_types(types: &[&BlockType], draw: Option<&VarietyDraw>) -> Vec<BlockType> {
    types
        .iter()
        .enumerate()
        .map(|(i, t)| match draw {
            Some(d) if !d.shapes_nominal() => {
                let factors = d.proportions.get(i).map(Vec::as_slice).unwrap_or(&[]);
                let wear = d.wear_h.get(i).copied().unwrap_or(0.0) * t.height;
                let mesh = casting::mould(t, factors, wear);
                let mut cast = BlockType::from_mesh(&t.name, &t.family, t.mass_t, mesh, Some(t.symmetry.clone()));
                cast.packing = t.packing;
                cast
            }
            _ => (*t).clone(),
        })
        .collect()
}

/// Makes one scene: stacking and measurement (writing is [`write::write_scene`]).
pub fn make_scene(catalog: &Catalog, config: &SynthConfig, seed: u64) -> Result<SynthScene, SynthError> {
    config.profile.validate().map_err(SynthError::Config)?;
    if config.blocks == 0 {
        return Err(SynthError::Config("--blocks must be at least 1".into()));
    }
    let (a, b) = config.slope_run;
    if !(a.is_finite() && b.is_finite() && a > 0.0 && b >= a) {
        return Err(SynthError::Config(format!("slope run {a}..{b} must be positive and increasing")));
    }
    let (catalog_types, codes, weights) = resolve_types(catalog, config)?;
    let t0 = Instant::now();
    let mut profile = config.profile.clone();
    let draw = if config.variety.is_none() {
        None
    } else {
        Some(config.variety.draw(seed, catalog_types.len(), &mut profile).map_err(SynthError::Config)?)
    };
    let cast = cast_types(&catalog_types, draw.as_ref());
    let types: Vec<&BlockType> = cast.iter().collect();
    let section = section_for(config, &types, &weights, seed, draw.as_ref());
    let ground = section.mesh(0.25, 1.0);
    let params = StackParams {
        placement: config.placement,
        blocks: config.blocks,
        settle_speed: 0.05,
        settle_spin: 0.1,
        max_batch_time_s: 6.0,
        seed,
    };
    let (blocks, report) = stack::stack(&types, &weights, &section, &ground, &params);
    let stack_s = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let defects = draw.as_ref().map(|d| (d.defects, d.defect_depth_h)).filter(|(n, _)| n[1] > 0);
    let dented: Vec<crate::catalog::TriMesh> = match defects {
        Some((count, depth_h)) => blocks
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let t = types[b.type_index];
                let depth = [depth_h[0] * t.height, depth_h[1] * t.height];
                casting::with_defects(&t.mesh, count, depth, seed ^ (i as u64).wrapping_mul(0x9E37_79B9))
            })
            .collect(),
        None => Vec::new(),
    };
    let posed: Vec<(i32, &crate::catalog::TriMesh, PlacedBlock)> = blocks
        .iter()
        .enumerate()
        .map(|(i, b)| (i as i32 + 1, dented.get(i).unwrap_or(&types[b.type_index].mesh), *b))
        .collect();
    let mesh = SceneMesh::new(&ground.mesh, &posed).map_err(SynthError::Mesh)?;
    let area = Area { min: [0.0, 0.0], max: [section.length_m as f32, section.width_m() as f32] };
    let water = profile.water_level_m as f32;
    let mut points = Vec::new();
    if config.sensors.uav() {
        let aim = |x: f32, y: f32| ground.height(x as f64, y as f64) as f32;
        points.extend(uav::simulate(&mesh, &area, &profile.uav, water, &aim, seed ^ 0x0A0A));
    }
    if config.sensors.mbes() {
        let depth = |y: f32| water - section.profile_z(y as f64) as f32;
        let tracks = mbes::tracks(&profile.mbes, &area, &depth);
        points.extend(mbes::simulate(&mesh, &area, &profile.mbes, water, &tracks, seed ^ 0x0B0B));
    }
    let measure_s = t1.elapsed().as_secs_f64();
    let type_codes = blocks.iter().map(|b| codes[b.type_index]).collect();
    Ok(SynthScene {
        seed,
        section,
        type_codes,
        blocks,
        points,
        stack: report,
        times: StageTimes { stack_s, measure_s, write_s: 0.0 },
        variety: draw,
    })
}

/// The sensor of a simulated point as a cloud sensor code.
pub fn sensor_code(s: Sensor) -> i32 {
    s.code()
}
