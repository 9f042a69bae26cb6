//! A small sensor simulation for tests and benchmarks: posed blocks are sampled on their
//! surface at a given density, only what a sensor looking along −`view` sees is kept (the
//! surface faces the sensor and the line of sight to it hits no block), and Gaussian noise
//! is added. A stand-in until `blockscan synth` scenes are used.

use super::PoseError;
use super::model::MeshSurface;
use crate::catalog::BlockType;
use crate::catalog::sampling::sample_surface;
use glam::{DMat3, DVec3, Vec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// One block placed in the scene: `point_in_world = rotation · point_in_block + position`.
#[derive(Clone, Copy, Debug)]
pub struct Placed<'a> {
    /// The type.
    pub block: &'a BlockType,
    /// Rotation `world_from_block`.
    pub rotation: DMat3,
    /// Position of the model origin.
    pub position: DVec3,
}

/// Sensor settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorSim {
    /// Surface samples per m² before visibility (UAV 370–600 pts/m² in the paper).
    pub density_per_m2: f64,
    /// Standard deviation of the isotropic Gaussian noise (m).
    pub noise_m: f64,
    /// Unit direction from the scene towards the sensor (+z: from above).
    pub view: DVec3,
}

/// The visible points of the placed blocks with the index of the block each came from.
pub fn simulate(blocks: &[Placed<'_>], sensor: &SensorSim, seed: u64) -> Result<(Vec<Vec3>, Vec<i32>), PoseError> {
    let surfaces = blocks.iter().map(|b| MeshSurface::new(b.block)).collect::<Result<Vec<_>, _>>()?;
    // Bounding spheres about the model origins, for the occlusion test's quick rejection.
    let radii: Vec<f64> = blocks.iter().map(|b| b.block.mesh.radius() + 0.01).collect();
    let view = sensor.view.normalize_or(DVec3::Z);
    let noise = Normal::new(0.0, sensor.noise_m.max(0.0)).map_err(|e| PoseError::InvalidParams { message: e.to_string() })?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut points, mut labels) = (Vec::new(), Vec::new());
    for (bi, b) in blocks.iter().enumerate() {
        let n = (b.block.mesh.surface_area() * sensor.density_per_m2).round() as usize;
        let samples = sample_surface(&b.block.mesh, n, seed.wrapping_add(bi as u64 * 0x9E37_79B9));
        for (s, nrm) in samples {
            let nw = b.rotation * nrm.as_dvec3();
            if nw.dot(view) <= 0.05 {
                continue;
            }
            let w = b.rotation * s.as_dvec3() + b.position;
            let origin = w + nw * 1e-3;
            let occluded = blocks.iter().zip(&surfaces).zip(&radii).any(|((o, surface), &radius)| {
                // Skip blocks the ray cannot reach (sphere test).
                let rel = o.position - origin;
                let along = rel.dot(view);
                if along < -radius || (rel - view * along).length() > radius {
                    return false;
                }
                let local_origin = (o.rotation.transpose() * (origin - o.position)).as_vec3();
                let local_dir = (o.rotation.transpose() * view).as_vec3();
                surface.ray_hits(local_origin, local_dir, 1e4)
            });
            if occluded {
                continue;
            }
            let jitter = DVec3::new(noise.sample(&mut rng), noise.sample(&mut rng), noise.sample(&mut rng));
            points.push((w + jitter).as_vec3());
            labels.push(bi as i32);
        }
    }
    Ok((points, labels))
}

/// A uniformly random rotation (Shoemake's method) from `rng`.
pub fn random_rotation(rng: &mut impl rand::Rng) -> DMat3 {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let t = std::f64::consts::TAU;
    DMat3::from_quat(glam::DQuat::from_xyzw(a * (t * u2).sin(), a * (t * u2).cos(), b * (t * u3).sin(), b * (t * u3).cos()).normalize())
}

/// `count` blocks on a square grid, types taken in turn from `types`, at random rotations,
/// their centres `spacing` apart (bounding spheres do not overlap when `spacing` exceeds
/// the largest diameter) and up to ±`z_jitter` m in height. Deterministic in `seed`.
pub fn grid_region<'a>(types: &[&'a BlockType], count: usize, spacing: f64, z_jitter: f64, seed: u64) -> Vec<Placed<'a>> {
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let side = (count as f64).sqrt().ceil().max(1.0) as usize;
    let mut out = Vec::with_capacity(count);
    if types.is_empty() {
        return out;
    }
    for i in 0..count {
        let block = types[i % types.len()];
        let (gx, gy) = ((i % side) as f64, (i / side) as f64);
        let rotation = random_rotation(&mut rng);
        let z = if z_jitter > 0.0 { rng.random_range(-z_jitter..z_jitter) } else { 0.0 };
        out.push(Placed { block, rotation, position: DVec3::new(gx * spacing, gy * spacing, z) });
    }
    out
}
