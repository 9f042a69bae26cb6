//! UAV photogrammetry: camera stations above the area (a nadir grid and an oblique
//! ring); a surface point is reconstructed only where enough stations see it; Gaussian
//! noise, a few mismatches along the viewing ray, nothing below the water level.

use super::profile::UavProfile;
use super::scene_mesh::SceneMesh;
use super::sensor::{Area, SimPoint, cast_until_dense, gaussian, thin_to_density};
use crate::cloud::Sensor;
use glam::Vec3;
use rand::Rng;

/// Camera stations for an area: `nadir_grid`² looking down, `oblique_stations` on a ring
/// looking at the area centre from `oblique_tilt_deg` off the vertical.
pub fn stations(profile: &UavProfile, area: &Area, water_level: f32) -> Vec<Vec3> {
    let z = water_level + profile.altitude_m as f32;
    let g = profile.nadir_grid as usize;
    let mut out = Vec::new();
    for j in 0..g {
        for i in 0..g {
            let x = area.min[0] + (i as f32 + 0.5) / g as f32 * (area.max[0] - area.min[0]);
            let y = area.min[1] + (j as f32 + 0.5) / g as f32 * (area.max[1] - area.min[1]);
            out.push(Vec3::new(x, y, z));
        }
    }
    let k = profile.oblique_stations as usize;
    let r = profile.altitude_m as f32 * (profile.oblique_tilt_deg as f32).to_radians().tan();
    let c = area.centre(z);
    for i in 0..k {
        let a = std::f32::consts::TAU * (i as f32 + 0.25) / k as f32;
        out.push(c + Vec3::new(r * a.cos(), r * a.sin(), 0.0));
    }
    out
}

/// Simulates a UAV survey of `mesh` over `area`. `aim_z(x, y)` gives the height each
/// station aims its rays at (the ground), so that rays spread evenly over the plan.
pub fn simulate(
    mesh: &SceneMesh,
    area: &Area,
    profile: &UavProfile,
    water_level: f32,
    aim_z: &(dyn Fn(f32, f32) -> f32 + Sync),
    seed: u64,
) -> Vec<SimPoint> {
    let stations = stations(profile, area, water_level);
    let holes = stereo_holes(profile, area, seed);
    let min_cos = (profile.min_view_elevation_deg as f32).to_radians().sin();
    let target = profile.density_per_m2;
    let wanted = profile.oversample * target;
    let cast_one = |rng: &mut rand_chacha::ChaCha8Rng| -> Option<SimPoint> {
        let s = rng.random_range(0..stations.len());
        let station = stations[s];
        let x = rng.random_range(area.min[0]..area.max[0]);
        let y = rng.random_range(area.min[1]..area.max[1]);
        let aim = Vec3::new(x, y, aim_z(x, y));
        let dir = (aim - station).normalize();
        let hit = mesh.cast(station, dir, 10.0 * profile.altitude_m as f32)?;
        if hit.point.z <= water_level || !area.contains(hit.point) {
            return None;
        }
        if holes.iter().any(|&(c, r)| (hit.point.x - c[0]).powi(2) + (hit.point.y - c[1]).powi(2) < r * r) {
            return None;
        }
        if hit.normal.dot(-dir) < min_cos {
            return None;
        }
        // Other stations that see the point.
        let mut views = 1;
        let start = rng.random_range(0..stations.len());
        for k in 0..stations.len() {
            if views >= profile.min_views {
                break;
            }
            let o = (start + k) % stations.len();
            if o == s {
                continue;
            }
            let to = stations[o];
            let v = (to - hit.point).normalize();
            if hit.normal.dot(v) >= min_cos && mesh.sees(hit.point, hit.normal, to) {
                views += 1;
            }
        }
        if views < profile.min_views {
            return None;
        }
        let mut p = hit.point
            + Vec3::new(gaussian(rng), gaussian(rng), gaussian(rng)) * profile.noise_sigma_m as f32;
        if rng.random::<f64>() < profile.outlier_fraction {
            let r = profile.outlier_range_m as f32;
            p += dir * rng.random_range(-r..r);
        }
        if profile.floating_fraction > 0.0 && rng.random::<f64>() < profile.floating_fraction {
            p += hit.normal * rng.random_range(0.0..profile.outlier_range_m.max(1e-3) as f32);
        }
        Some(SimPoint { point: p, instance: hit.instance, sensor: Sensor::Uav, to_sensor: Vec3::ZERO })
    };
    let points = cast_until_dense(area, wanted, seed, 1, &cast_one);
    thin_to_density(points, target, seed ^ 0x7A11)
}

/// Round holes in plan where stereo matching fails, covering about `hole_fraction` of the area.
fn stereo_holes(profile: &UavProfile, area: &Area, seed: u64) -> Vec<([f32; 2], f32)> {
    if profile.hole_fraction <= 0.0 {
        return Vec::new();
    }
    let mut rng = super::sensor::rng_for(seed, 0x401E, 0);
    let r = profile.hole_radius_m.max(0.05) as f32;
    let mean_area = std::f32::consts::PI * r * r * 1.083; // E[(0.5..1.5)²] = 1.083
    let n = (profile.hole_fraction as f32 * area.area() / mean_area).round() as usize;
    (0..n)
        .map(|_| {
            let c = [rng.random_range(area.min[0]..area.max[0]), rng.random_range(area.min[1]..area.max[1])];
            (c, r * rng.random_range(0.5..1.5))
        })
        .collect()
}
