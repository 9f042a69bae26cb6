//! Pose and type fitting on shipped catalog blocks, posed at random and seen by a simple
//! visibility simulation (surface facing the sensor, not occluded, Gaussian noise).

use blockscan::catalog::{BlockType, Catalog};
use blockscan::geom::rotation::rotation_about;
use blockscan::pose::simulate::{Placed, SensorSim, simulate};
use blockscan::pose::{FitParams, ModelParams, PoseError, PoseModel, SegmentFit, fit_segment};
use glam::{DMat3, DQuat, DVec3, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::OnceLock;

fn catalog() -> &'static Catalog {
    static CATALOG: OnceLock<Catalog> = OnceLock::new();
    CATALOG.get_or_init(|| Catalog::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/blocks/catalog.toml")).unwrap())
}

fn models() -> &'static Vec<PoseModel> {
    static MODELS: OnceLock<Vec<PoseModel>> = OnceLock::new();
    MODELS.get_or_init(|| {
        ["TP4", "TP8", "DL5"]
            .iter()
            .map(|n| PoseModel::build(catalog().get(n).unwrap(), &model_params()).unwrap())
            .collect()
    })
}

fn env_f32(name: &str) -> Option<f32> {
    std::env::var(name).ok()?.parse().ok()
}

/// Defaults, or the diagnostic's overrides from the environment (for parameter sweeps).
fn model_params() -> ModelParams {
    let mut p = ModelParams::default();
    if let Some(v) = env_f32("PPF_STEP") {
        p.distance_step_rel = v;
    }
    if let Some(v) = env_f32("PPF_BINS") {
        p.angle_bins = v as u32;
    }
    p
}

fn fit_params() -> FitParams {
    let mut p = FitParams { model: model_params(), ..FitParams::default() };
    if let Some(v) = env_f32("PPF_REFS") {
        p.max_references = v as usize;
        p.min_references = p.min_references.min(p.max_references);
    }
    p
}

fn model(name: &str) -> &'static PoseModel {
    models().iter().find(|m| m.type_name == name).unwrap()
}

/// A uniformly random rotation (Shoemake).
fn random_rotation(rng: &mut ChaCha8Rng) -> DMat3 {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let t = std::f64::consts::TAU;
    DMat3::from_quat(DQuat::from_xyzw(a * (t * u2).sin(), a * (t * u2).cos(), b * (t * u3).sin(), b * (t * u3).cos()).normalize())
}

const UAV: SensorSim = SensorSim { density_per_m2: 500.0, noise_m: 0.015, view: DVec3::Z };

/// One block of `type_name` at a random pose, seen by `sensor`.
fn posed(type_name: &str, seed: u64, sensor: &SensorSim) -> (&'static BlockType, DMat3, DVec3, Vec<Vec3>) {
    let block = catalog().get(type_name).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rotation = random_rotation(&mut rng);
    let position = DVec3::new(rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0), rng.random_range(-5.0..5.0));
    let (points, _) = simulate(&[Placed { block, rotation, position }], sensor, seed ^ 0xABCD).unwrap();
    (block, rotation, position, points)
}

fn fit(points: &[Vec3], types: &[&str], seed: u64) -> SegmentFit {
    let candidates: Vec<&PoseModel> = types.iter().map(|t| model(t)).collect();
    fit_segment(points, None, &candidates, &fit_params(), seed).unwrap()
}

#[test]
fn diagnostic_errors_over_random_poses() {
    for m in models() {
        println!("{}: {} model points, {} pairs, {} keys", m.type_name, m.points.len(), m.entries.len(), m.quantizer.key_count());
    }
    let (mut n, mut wrong, mut far, mut sum_t, mut sum_r, mut votes, mut ms) = (0, 0, 0, 0.0, 0.0, 0u64, 0.0);
    let seeds: u64 = std::env::var("PPF_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(4);
    for type_name in ["TP4", "TP8", "DL5"] {
        for seed in 0..seeds {
            let (block, r, x, points) = posed(type_name, seed, &UAV);
            let t = std::time::Instant::now();
            let f = fit(&points, &["TP4", "TP8", "DL5"], 7);
            let w = f.winner();
            let dt = (w.position - x).length() * 1000.0;
            let dr = block.symmetry.rotation_distance_deg(r, w.rotation);
            n += 1;
            wrong += usize::from(w.type_name != type_name);
            far += usize::from(dt > 0.05 * block.height * 1000.0 || dr > 5.0);
            sum_t += dt;
            sum_r += dr;
            votes += f.times.votes;
            ms += t.elapsed().as_secs_f64() * 1000.0;
            let scores: Vec<String> = f.fits.iter().map(|t| format!("{}:{:.3}/{:.3}/{:.3}", t.type_name, t.scores.fitness, t.scores.visibility, t.scores.score)).collect();
            println!("{type_name} seed {seed}: {} pts -> {} dt {dt:.1} mm dr {dr:.2}° rmse {:.4} [{}] {:.0} ms {:?}", points.len(), w.type_name, w.scores.rmse, scores.join(" "), t.elapsed().as_secs_f64() * 1000.0, f.times);
        }
    }
    println!("SUMMARY {n} fits: {wrong} wrong type, {far} not strictly correct, mean {:.1} mm {:.2}°, {:.1} M votes/fit, {:.0} ms/fit", sum_t / n as f64, sum_r / n as f64, votes as f64 / n as f64 / 1e6, ms / n as f64);
}
