//! Multibeam echo-sounder: swaths of beams within ±60° of the vertical from ship tracks
//! along the breakwater; soundings only below the water level; footprint blur (each
//! sounding is the centroid of the returns within its beam) and position noise that grows with depth.
//! The noise is isotropic with σ(d) = σ0 + k·d, a simplification of the total propagated
//! uncertainty sonar surveys are specified by; it is what `blockscan bench synth` measures back
//! from the written clouds (as the scatter normal to the block surfaces).

use super::profile::MbesProfile;
use super::scene_mesh::SceneMesh;
use super::sensor::{Area, SimPoint, cast_until_dense, gaussian, jitter_direction, thin_to_density};
use crate::cloud::Sensor;
use glam::Vec3;
use rand::Rng;

/// Track positions across the breakwater (y): the first where the ground is
/// `min_track_depth_m` deep, the others seawards of it at `track_spacing_m`.
/// `depth_at(y)` is the water depth over the ground at y.
pub fn tracks(profile: &MbesProfile, area: &Area, depth_at: &dyn Fn(f32) -> f32) -> Vec<f32> {
    let steps = 400;
    let mut shallowest_ok = area.min[1];
    for i in 0..=steps {
        let y = area.min[1] + (area.max[1] - area.min[1]) * i as f32 / steps as f32;
        if depth_at(y) >= profile.min_track_depth_m as f32 {
            shallowest_ok = y;
        }
    }
    (0..profile.tracks).map(|k| shallowest_ok - k as f32 * profile.track_spacing_m as f32).collect()
}

/// Simulates an MBES survey of `mesh` over `area` from ships on the given tracks.
pub fn simulate(
    mesh: &SceneMesh,
    area: &Area,
    profile: &MbesProfile,
    water_level: f32,
    track_y: &[f32],
    seed: u64,
) -> Vec<SimPoint> {
    if track_y.is_empty() {
        return Vec::new();
    }
    let target = profile.density_per_m2;
    let wanted = profile.oversample * target;
    let half = (profile.swath_half_angle_deg as f32).to_radians();
    let tilt = (profile.head_tilt_deg as f32).to_radians();
    let beam_half = 0.5 * (profile.beam_width_deg as f32).to_radians();
    let transducer_z = water_level - profile.draft_m as f32;
    let margin = 2.0;
    let mut misalign = super::sensor::rng_for(seed, 0x7EAC, 0);
    let sd = profile.track_offset_m as f32;
    let drawn: Vec<Vec3> =
        track_y.iter().map(|_| Vec3::new(gaussian(&mut misalign), gaussian(&mut misalign), gaussian(&mut misalign)) * sd).collect();
    // The swaths are misaligned against each other; the survey as a whole is georeferenced
    // (its mean offset is zero), so the blocks' true positions stay the survey's datum.
    let mean = drawn.iter().copied().sum::<Vec3>() / drawn.len() as f32;
    let offsets: Vec<Vec3> = drawn.iter().map(|o| *o - mean).collect();
    let cast_one = |rng: &mut rand_chacha::ChaCha8Rng| -> Option<SimPoint> {
        let track = rng.random_range(0..track_y.len());
        let ty = track_y[track];
        let x = rng.random_range(area.min[0] - margin..area.max[0] + margin);
        let ship = Vec3::new(x, ty, transducer_z);
        // Beams fan out across the track, in the y–z plane.
        let a = tilt + rng.random_range(-half..half);
        let dir = Vec3::new(0.0, a.sin(), -a.cos());
        let centre = mesh.cast(ship, dir, 200.0)?;
        // A surface met from behind: the transducer is inside a block standing up to the
        // track (the tracks follow the ground's depth, not the blocks'); a ship there sees nothing.
        if centre.normal.dot(dir) > 0.0 || centre.point.z >= water_level || !area.contains(centre.point) {
            return None;
        }
        // Footprint: the sounding is the centroid of the returns within the beam,
        // exact on flat faces, blurred over edges and between blocks.
        let mut sum = centre.point;
        let mut n = 1.0;
        for _ in 1..profile.footprint_rays {
            let d = jitter_direction(rng, dir, beam_half);
            if let Some(h) = mesh.cast(ship, d, 200.0) {
                sum += h.point;
                n += 1.0;
            }
        }
        let mut p = sum / n;
        let depth = (water_level - centre.point.z) as f64;
        if rng.random::<f64>() < profile.outlier_fraction {
            let r = profile.outlier_range_m as f32;
            p += dir * rng.random_range(-r..r);
        }
        let sigma = profile.sigma_at_depth(depth) as f32;
        p += Vec3::new(gaussian(rng), gaussian(rng), gaussian(rng)) * sigma + offsets[track];
        if p.z >= water_level {
            return None;
        }
        Some(SimPoint { point: p, instance: centre.instance, sensor: Sensor::Mbes, to_sensor: ship - p })
    };
    let points = cast_until_dense(area, wanted, seed, 101, &cast_one);
    thin_to_density(points, target, seed ^ 0x3BE5)
}
