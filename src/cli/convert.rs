//! `blockscan convert IN... --out OUT`: merge clouds into one scene and write PLY, LAS or LAZ.

use super::sensor_arg;
use crate::cloud::parse_inputs;
use crate::cloud::{write_las, write_ply, Cloud, Field, FieldValues, Format, Scene, Sensor, SensorSource};
use anyhow::{bail, Result};
use std::path::PathBuf;

/// Arguments of `blockscan convert`.
#[derive(clap::Args, Debug)]
pub struct ConvertArgs {
    /// Input clouds; prefix `uav:` or `mbes:` to tag a file's sensor.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output file: .ply (binary, double coordinates), .las or .laz.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Sensor of every input not tagged otherwise (default: guessed from the file name).
    #[arg(long, value_parser = sensor_arg)]
    pub sensor: Option<Sensor>,
}

/// Concatenates the scene's clouds into one, adding an int `sensor` field.
/// Fields present in only some clouds are filled with 0.
pub fn merge(scene: &Scene) -> Cloud {
    let mut out = Cloud::new(scene.clouds.first().map_or(Sensor::Other, |c| c.sensor));
    let n = scene.len();
    let all_normals = scene.clouds.iter().all(|c| c.normals.is_some());
    let all_colors = scene.clouds.iter().all(|c| c.colors.is_some());
    let mut names: Vec<(String, FieldValues)> = Vec::new();
    for c in &scene.clouds {
        for f in &c.fields {
            if f.name != "sensor" && !names.iter().any(|(n, _)| n == &f.name) {
                let empty = match f.values {
                    FieldValues::Int(_) => FieldValues::Int(Vec::with_capacity(n)),
                    FieldValues::Float(_) => FieldValues::Float(Vec::with_capacity(n)),
                    FieldValues::Double(_) => FieldValues::Double(Vec::with_capacity(n)),
                };
                names.push((f.name.clone(), empty));
            }
        }
    }
    let mut sensor = Vec::with_capacity(n);
    for c in &scene.clouds {
        out.points.extend_from_slice(&c.points);
        if all_normals {
            out.normals.get_or_insert_with(Vec::new).extend(c.normals.iter().flatten());
        }
        if all_colors {
            out.colors.get_or_insert_with(Vec::new).extend(c.colors.iter().flatten());
        }
        sensor.extend(std::iter::repeat_n(c.sensor.code(), c.len()));
        for (name, values) in names.iter_mut() {
            let src = c.field(name).map(|f| &f.values);
            for i in 0..c.len() {
                let v = src.and_then(|s| s.get_f64(i)).unwrap_or(0.0);
                match values {
                    FieldValues::Int(vs) => vs.push(v as i32),
                    FieldValues::Float(vs) => vs.push(v as f32),
                    FieldValues::Double(vs) => vs.push(v),
                }
            }
        }
    }
    out.fields = names.into_iter().map(|(name, values)| Field { name, values }).collect();
    out.fields.push(Field { name: "sensor".into(), values: FieldValues::Int(sensor) });
    out.bounds = scene.bounds();
    out
}

/// Tells the user which sensor each file was taken as, and why.
pub fn report_sensors(scene: &Scene, sources: &[SensorSource]) {
    for (cloud, source) in scene.clouds.iter().zip(sources) {
        eprintln!("{}: {} points, sensor {} ({})", cloud.path.display(), cloud.len(), cloud.sensor, source.describe());
    }
}

/// Runs `blockscan convert`.
pub fn run(args: ConvertArgs) -> Result<()> {
    let (scene, sources) = Scene::read(&parse_inputs(&args.files, args.sensor))?;
    report_sensors(&scene, &sources);
    let merged = merge(&scene);
    match Format::from_path(&args.out) {
        Some(Format::Ply) => write_ply(&args.out, scene.origin, &merged)?,
        Some(Format::Las) | Some(Format::Laz) => write_las(&args.out, scene.origin, &merged)?,
        _ => bail!("{}: output must end in .ply, .las or .laz", args.out.display()),
    }
    eprintln!("wrote {} points to {}", merged.len(), args.out.display());
    Ok(())
}
