//! Writing scenes: the cloud as binary PLY (double x y z; int instance, type, sensor;
//! float beam_x beam_y beam_z where MBES soundings carry their beam),
//! the truth as a `blockscan-plan/1` file, and a manifest listing the scenes.

use super::{SynthConfig, SynthScene};
use crate::catalog::Catalog;
use crate::cloud::{BEAM_FIELDS, Cloud, Field, FieldValues, Sensor, write_ply};
use crate::plan::write_plan;
use glam::DVec3;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Format tag of the manifest.
pub const MANIFEST_FORMAT: &str = "blockscan-synth/1";

/// How to write the clouds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// One file per sensor (`NAME_uav.ply`, `NAME_mbes.xyz`) instead of one PLY.
    pub split_sensors: bool,
}

/// One scene in the manifest.
#[derive(Clone, Debug, Serialize, serde::Deserialize, PartialEq)]
pub struct SceneEntry {
    /// Scene name (file stem).
    pub name: String,
    /// Seed that made it.
    pub seed: u64,
    /// Cloud files, relative to the manifest.
    pub clouds: Vec<String>,
    /// Truth plan, relative to the manifest.
    pub truth: String,
    /// Blocks placed.
    pub blocks: usize,
    /// UAV points.
    pub uav_points: usize,
    /// MBES points.
    pub mbes_points: usize,
    /// Slope run of this scene's section.
    pub slope_run: f64,
    /// What the scene drew from the set's variety, if it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variety: Option<super::VarietyDraw>,
}

/// The manifest of a generated set.
#[derive(Clone, Debug, Serialize, serde::Deserialize, PartialEq)]
pub struct Manifest {
    /// Always [`MANIFEST_FORMAT`].
    pub format: String,
    /// The command line that made the set.
    pub command: String,
    /// Catalog used.
    pub catalog: String,
    /// Type code (the `type` field of the clouds) → catalog type name.
    pub type_names: Vec<String>,
    /// The configuration.
    pub config: SynthConfig,
    /// The scenes.
    pub scenes: Vec<SceneEntry>,
}

/// A cloud of one scene (all its points, or one sensor's) with instance/type/sensor fields.
pub fn scene_cloud(scene: &SynthScene, sensor: Option<Sensor>) -> Cloud {
    let mut cloud = Cloud::new(sensor.unwrap_or(Sensor::Other));
    let (mut inst, mut ty, mut sens) = (Vec::new(), Vec::new(), Vec::new());
    let mut beam = [Vec::new(), Vec::new(), Vec::new()];
    for p in scene.points.iter().filter(|p| sensor.is_none_or(|s| p.sensor == s)) {
        cloud.points.push(p.point);
        for (axis, values) in beam.iter_mut().enumerate() {
            values.push(p.to_sensor[axis]);
        }
        inst.push(p.instance);
        let code = if p.instance > 0 { scene.type_codes.get(p.instance as usize - 1).copied().unwrap_or(-1) } else { -1 };
        ty.push(code);
        sens.push(p.sensor.code());
    }
    cloud.fields = vec![
        Field { name: "instance".into(), values: FieldValues::Int(inst) },
        Field { name: "type".into(), values: FieldValues::Int(ty) },
        Field { name: "sensor".into(), values: FieldValues::Int(sens) },
    ];
    // The beam vector of each sounding (zero for points without one), where there are any.
    if beam[2].iter().any(|&z| z != 0.0) {
        for (name, values) in BEAM_FIELDS.iter().zip(beam) {
            cloud.fields.push(Field { name: (*name).into(), values: FieldValues::Float(values) });
        }
    }
    cloud
}

fn write_xyz(path: &Path, origin: DVec3, cloud: &Cloud) -> std::io::Result<()> {
    let inst = cloud.field("instance").map(|f| &f.values);
    let ty = cloud.field("type").map(|f| &f.values);
    let beams = cloud.field(BEAM_FIELDS[0]).is_some();
    crate::fs::write_atomic(path, |w| {
        writeln!(w, "x y z instance type{}", if beams { " beam_x beam_y beam_z" } else { "" })?;
        for (i, p) in cloud.points.iter().enumerate() {
            let q = origin + p.as_dvec3();
            let a = inst.and_then(|v| v.get_f64(i)).unwrap_or(-1.0);
            let b = ty.and_then(|v| v.get_f64(i)).unwrap_or(-1.0);
            write!(w, "{:.4} {:.4} {:.4} {a} {b}", q.x, q.y, q.z)?;
            if beams {
                let v = cloud.beam(i).unwrap_or(glam::Vec3::ZERO);
                write!(w, " {:.3} {:.3} {:.3}", v.x, v.y, v.z)?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
}

/// Writes one scene into `dir` as `NAME.ply` and `NAME.truth.json`, or per sensor as
/// `NAME_uav.ply`, `NAME_mbes.xyz` and `NAME_truth.json`.
pub fn write_scene(
    scene: &SynthScene,
    catalog: &Catalog,
    catalog_ref: &str,
    dir: &Path,
    name: &str,
    origin: DVec3,
    options: WriteOptions,
) -> anyhow::Result<SceneEntry> {
    use anyhow::Context;
    let mut clouds = Vec::new();
    let (mut uav_points, mut mbes_points) = (0, 0);
    for p in &scene.points {
        match p.sensor {
            Sensor::Uav => uav_points += 1,
            Sensor::Mbes => mbes_points += 1,
            Sensor::Other => {}
        }
    }
    if options.split_sensors {
        for (sensor, ext) in [(Sensor::Uav, "ply"), (Sensor::Mbes, "xyz")] {
            let cloud = scene_cloud(scene, Some(sensor));
            if cloud.is_empty() {
                continue;
            }
            let file = format!("{name}_{}.{ext}", sensor.name());
            let path = dir.join(&file);
            if ext == "ply" {
                write_ply(&path, origin, &cloud)?;
            } else {
                write_xyz(&path, origin, &cloud).with_context(|| format!("writing {}", path.display()))?;
            }
            clouds.push(file);
        }
    } else {
        let file = format!("{name}.ply");
        write_ply(&dir.join(&file), origin, &scene_cloud(scene, None))?;
        clouds.push(file);
    }
    // Split files are all `NAME_*`; a single cloud sits beside `NAME.truth.json`.
    let truth = if options.split_sensors { format!("{name}_truth.json") } else { format!("{name}.truth.json") };
    write_plan(&dir.join(&truth), &scene.truth_plan(catalog, catalog_ref, origin))?;
    Ok(SceneEntry {
        name: name.to_string(),
        seed: scene.seed,
        clouds,
        truth,
        blocks: scene.blocks.len(),
        uav_points,
        mbes_points,
        slope_run: scene.section.slope_run,
        variety: scene.variety.clone(),
    })
}

/// Writes the manifest atomically.
pub fn write_manifest(path: &Path, manifest: &Manifest) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(manifest)?;
    crate::fs::write_bytes_atomic(path, text.as_bytes())?;
    Ok(())
}

/// Reads a manifest; scene file names are relative to its folder.
pub fn read_manifest(path: &Path) -> anyhow::Result<(Manifest, PathBuf)> {
    use anyhow::Context;
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let m: Manifest = serde_json::from_str(&text).with_context(|| format!("{}: not a synth manifest", path.display()))?;
    if m.format != MANIFEST_FORMAT {
        anyhow::bail!("{}: format {:?}, expected {MANIFEST_FORMAT:?}", path.display(), m.format);
    }
    Ok((m, path.parent().map(Path::to_path_buf).unwrap_or_default()))
}
