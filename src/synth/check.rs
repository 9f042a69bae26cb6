//! Measuring written scenes back: density per sensor (as `blockscan info` counts it) and
//! noise (the scatter of points normal to their block's posed mesh surface), to compare
//! with the profile that made them.

use super::profile::SensorProfile;
use crate::catalog::Catalog;
use crate::catalog::symmetry_check::SurfaceDistance;
use crate::cloud::{Cloud, Input, Scene, Sensor, plan_density};
use crate::plan::read_plan;
use anyhow::{Context, Result};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;

/// Noise measured over one group of points.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct NoiseBin {
    /// Depth range below the water level (m); UAV points have one bin (0, 0).
    pub depth_m: (f64, f64),
    /// Block points measured.
    pub points: usize,
    /// Robust σ of the distance to the surface: median |d| / 0.6745 (m).
    pub measured_sigma_m: f64,
    /// σ the profile asks for at the mean depth of the bin's points (m).
    pub profile_sigma_m: f64,
}

/// One sensor's figures.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SensorCheck {
    /// Sensor name.
    pub sensor: String,
    /// Points.
    pub points: usize,
    /// Points per m² of occupied plan area, as `blockscan info` reports it.
    pub density_per_m2: f64,
    /// The profile's density.
    pub profile_density_per_m2: f64,
    /// Noise, by depth for MBES.
    pub noise: Vec<NoiseBin>,
}

/// Measures the clouds of one scene against its truth plan.
pub fn check_scene(catalog: &Catalog, clouds: &[&Path], truth: &Path, profile: &SensorProfile) -> Result<Vec<SensorCheck>> {
    let plan = read_plan(truth)?;
    let inputs: Vec<Input> = clouds.iter().map(|p| Input { path: p.to_path_buf(), sensor: None }).collect();
    let (scene, _) = Scene::read(&inputs)?;
    // Split by the per-point sensor field.
    let mut by_sensor: HashMap<Sensor, (Vec<Vec3>, Vec<i32>)> = HashMap::new();
    for cloud in &scene.clouds {
        let inst = int_field(cloud, "instance").with_context(|| format!("{}: no instance field", cloud.path.display()))?;
        let sens = int_field(cloud, "sensor");
        for (i, p) in cloud.points.iter().enumerate() {
            let s = sens.as_ref().and_then(|v| Sensor::from_code(v[i])).unwrap_or(cloud.sensor);
            let e = by_sensor.entry(s).or_default();
            e.0.push(*p);
            e.1.push(inst[i]);
        }
    }
    let distances: Vec<Option<SurfaceDistance>> = catalog.blocks.iter().map(|b| SurfaceDistance::new(&b.mesh)).collect();
    let blocks: HashMap<u32, (usize, glam::DMat3, DVec3)> = plan
        .blocks
        .iter()
        .filter_map(|b| {
            let t = catalog.blocks.iter().position(|c| c.name == b.type_name)?;
            Some((b.id, (t, b.rotation_matrix(), b.position_vec())))
        })
        .collect();
    let water = profile.water_level_m;
    let mut out = Vec::new();
    let mut sensors: Vec<_> = by_sensor.into_iter().collect();
    sensors.sort_by_key(|(s, _)| s.code());
    for (sensor, (points, inst)) in sensors {
        let mut cloud = Cloud::new(sensor);
        cloud.points = points.clone();
        let density = plan_density(&cloud).per_m2;
        // Distance of each block point to its block's surface, with its depth.
        let measured: Vec<(f64, f64)> = points
            .par_iter()
            .zip(inst.par_iter())
            .filter_map(|(p, &id)| {
                let (t, r, pos) = blocks.get(&u32::try_from(id).ok()?)?;
                let world = scene.origin + p.as_dvec3();
                let in_block = r.transpose() * (world - *pos);
                let d = distances.get(*t)?.as_ref()?.distance(in_block.as_vec3());
                Some((d, water - world.z))
            })
            .collect();
        let (profile_density, noise) = match sensor {
            Sensor::Mbes => {
                let m = &profile.mbes;
                let mut bins = Vec::new();
                let max_depth = measured.iter().map(|x| x.1).fold(0.0, f64::max);
                let mut lo = 0.0;
                while lo < max_depth {
                    let hi = lo + 2.0;
                    let sel: Vec<(f64, f64)> = measured.iter().copied().filter(|x| x.1 >= lo && x.1 < hi).collect();
                    if sel.len() >= 200 {
                        let mean_depth = sel.iter().map(|x| x.1).sum::<f64>() / sel.len() as f64;
                        bins.push(NoiseBin {
                            depth_m: (lo, hi),
                            points: sel.len(),
                            measured_sigma_m: robust_sigma(sel.iter().map(|x| x.0).collect()),
                            profile_sigma_m: m.sigma_at_depth(mean_depth),
                        });
                    }
                    lo = hi;
                }
                (m.density_per_m2, bins)
            }
            _ => {
                let u = &profile.uav;
                let bin = NoiseBin {
                    depth_m: (0.0, 0.0),
                    points: measured.len(),
                    measured_sigma_m: robust_sigma(measured.iter().map(|x| x.0).collect()),
                    profile_sigma_m: u.noise_sigma_m,
                };
                (u.density_per_m2, vec![bin])
            }
        };
        out.push(SensorCheck {
            sensor: sensor.name().to_string(),
            points: points.len(),
            density_per_m2: density,
            profile_density_per_m2: profile_density,
            noise,
        });
    }
    Ok(out)
}

fn int_field(cloud: &Cloud, name: &str) -> Option<Vec<i32>> {
    let f = cloud.field(name)?;
    Some((0..cloud.len()).map(|i| f.values.get_f64(i).unwrap_or(-1.0) as i32).collect())
}

/// σ of a zero-mean Gaussian from unsigned samples: median / 0.6745 (robust to outliers).
fn robust_sigma(mut d: Vec<f64>) -> f64 {
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2] / 0.674_49
}

/// The deepest interpenetration between two placed blocks: the largest depth of a
/// surface sample of one block inside the mesh of another (m), and the pair (instance
/// ids). Pairs farther apart than their half diameters are skipped.
pub fn max_interpenetration(types: &[&crate::catalog::BlockType], blocks: &[super::PlacedBlock]) -> Result<(f64, Option<(usize, usize)>)> {
    use crate::geom::overlap::{penetration_depth, solid};
    let meshes: Vec<parry3d::shape::TriMesh> = types
        .iter()
        .map(|t| solid(&t.mesh.vertices, &t.mesh.triangles).ok_or_else(|| anyhow::anyhow!("block {}: not a valid mesh", t.name)))
        .collect::<Result<_>>()?;
    let pairs: Vec<(usize, usize)> = (0..blocks.len())
        .flat_map(|i| (0..blocks.len()).filter(move |&j| j != i).map(move |j| (i, j)))
        .filter(|&(i, j)| {
            let (a, b) = (&blocks[i], &blocks[j]);
            let reach = 0.5 * (types[a.type_index].diameter + types[b.type_index].diameter) as f32;
            a.translation.distance(b.translation) < reach
        })
        .collect();
    let worst = pairs
        .par_iter()
        .map(|&(i, j)| {
            let (a, b) = (&blocks[i], &blocks[j]);
            let inverse = b.rotation.inverse();
            let deepest = penetration_depth(&types[a.type_index].samples, |p| inverse * (a.world_from_block(p) - b.translation), &meshes[b.type_index]) as f64;
            (deepest, (i + 1, j + 1))
        })
        .reduce(|| (0.0, (0, 0)), |x, y| if y.0 > x.0 { y } else { x });
    Ok(if worst.1 == (0, 0) { (0.0, None) } else { (worst.0, Some(worst.1)) })
}
