//! Pose and type fitting on shipped catalog blocks, posed at random and seen by a simple
//! visibility simulation (surface facing the sensor, not occluded, Gaussian noise).

use blockscan::catalog::{BlockType, Catalog};
use blockscan::geom::rotation::max_abs_diff;
use blockscan::pose::simulate::{Placed, SensorSim, random_rotation, simulate};
use blockscan::pose::{FitParams, ModelParams, PoseError, PoseModel, SegmentFit, fit_segment};
use glam::{DMat3, DVec3, Vec3};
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


const UAV: SensorSim = SensorSim { density_per_m2: 500.0, noise_m: 0.015, view: DVec3::Z };

/// One block of `type_name` at a random pose, seen by `sensor`.
fn posed(type_name: &str, seed: u64, sensor: &SensorSim) -> (&'static BlockType, DMat3, DVec3, Vec<Vec3>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rotation = random_rotation(&mut rng);
    posed_at(type_name, rotation, seed, sensor)
}

/// One block of `type_name` at `rotation` and a random position, seen by `sensor`.
fn posed_at(type_name: &str, rotation: DMat3, seed: u64, sensor: &SensorSim) -> (&'static BlockType, DMat3, DVec3, Vec<Vec3>) {
    let block = catalog().get(type_name).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5151);
    let position = DVec3::new(rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0), rng.random_range(-5.0..5.0));
    let (points, _) = simulate(&[Placed { block, rotation, position }], sensor, seed ^ 0xABCD).unwrap();
    (block, rotation, position, points)
}

fn fit(points: &[Vec3], types: &[&str], seed: u64) -> SegmentFit {
    let candidates: Vec<&PoseModel> = types.iter().map(|t| model(t)).collect();
    fit_segment(points, None, &candidates, &fit_params(), seed).unwrap()
}

/// Errors over many random poses with timings; a tool for parameter sweeps
/// (`PPF_STEP`, `PPF_BINS`, `PPF_REFS`, `PPF_SEEDS`), run with `--ignored --nocapture`.
#[test]
#[ignore]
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

const MBES: SensorSim = SensorSim { density_per_m2: 300.0, noise_m: 0.02, view: DVec3::new(0.371_390_676, 0.0, 0.928_476_691) };

#[test]
fn recovers_pose_and_type_of_single_blocks() {
    for (type_name, seed) in [("TP4", 1), ("TP8", 2), ("DL5", 3), ("TP4", 4)] {
        let (block, r, x, points) = posed(type_name, seed, &UAV);
        assert!(points.len() > 500, "{type_name}: {} points", points.len());
        let f = fit(&points, &["TP4", "TP8", "DL5"], 7);
        let w = f.winner();
        assert_eq!(w.type_name, type_name, "seed {seed}");
        let dt = (w.position - x).length();
        let dr = block.symmetry.rotation_distance_deg(r, w.rotation);
        assert!(dt < 0.015, "{type_name} seed {seed}: translation error {dt} m");
        assert!(dr < 1.0, "{type_name} seed {seed}: rotation error {dr}°");
        assert!(w.scores.fitness > 0.9 && w.scores.rmse < 0.03, "{:?}", w.scores);
        assert_eq!(f.fits.len(), 3, "every type keeps its score");
        assert!(f.fits.iter().all(|t| t.type_name == type_name || t.scores.score < w.scores.score));
    }
}

#[test]
fn recovers_pose_under_mbes_like_view_and_noise() {
    let (block, r, x, points) = posed("TP8", 21, &MBES);
    let f = fit(&points, &["TP4", "TP8"], 1);
    let w = f.winner();
    assert_eq!(w.type_name, "TP8");
    assert!((w.position - x).length() < 0.025);
    assert!(block.symmetry.rotation_distance_deg(r, w.rotation) < 1.5);
}

#[test]
fn same_seed_same_result() {
    let (_, _, _, points) = posed("DL5", 5, &UAV);
    let a = fit(&points, &["TP4", "DL5"], 99);
    let b = fit(&points, &["TP4", "DL5"], 99);
    assert_eq!(a.fits, b.fits);
    assert_eq!(a.best, b.best);
}

#[test]
fn canonical_pose_is_stable_under_symmetry_of_the_truth() {
    let block = catalog().get("TP4").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let r = random_rotation(&mut rng);
    let canonical = block.symmetry.canonical(r);
    // The same block described by two symmetric equivalents of its rotation.
    for (k, &g) in block.symmetry.rotations.iter().enumerate().step_by(5) {
        let (_, _, _, points) = posed_at("TP4", r * g, 8, &UAV);
        let w = fit(&points, &["TP4"], 3).winner().clone();
        let diff = max_abs_diff(w.rotation, canonical);
        assert!(diff < 0.03, "element {k}: fitted rotation differs from the canonical one by {diff}");
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let candidates = [model("TP4")];
    let p = FitParams::default();
    assert!(matches!(fit_segment(&[], None, &candidates, &p, 0), Err(PoseError::TooFewPoints { points: 0, .. })));
    let few: Vec<Vec3> = (0..10).map(|i| Vec3::new(i as f32 * 0.1, 0.0, 0.0)).collect();
    assert!(matches!(fit_segment(&few, None, &candidates, &p, 0), Err(PoseError::TooFewPoints { points: 10, .. })));
    let nan = vec![Vec3::NAN; 100];
    assert!(matches!(fit_segment(&nan, None, &candidates, &p, 0), Err(PoseError::TooFewPoints { points: 0, .. })));
    let (_, _, _, points) = posed("TP4", 1, &UAV);
    assert!(matches!(fit_segment(&points, None, &[], &p, 0), Err(PoseError::NoCandidates)));
    let normals = vec![Vec3::Z; 3];
    assert!(matches!(fit_segment(&points, Some(&normals), &candidates, &p, 0), Err(PoseError::NormalsMismatch { .. })));
    // Degenerate geometry: all points on a line, or all in one spot: no panic.
    let line: Vec<Vec3> = (0..200).map(|i| Vec3::new(i as f32 * 0.01, 0.0, 0.0)).collect();
    let _ = fit_segment(&line, None, &candidates, &p, 0);
    let spot = vec![Vec3::new(1.0, 2.0, 3.0); 200];
    let _ = fit_segment(&spot, None, &candidates, &p, 0);
    let bad = FitParams { noise_m: f32::NAN, ..FitParams::default() };
    assert!(matches!(fit_segment(&points, None, &candidates, &bad, 0), Err(PoseError::InvalidParams { .. })));
}

#[test]
fn model_cache_round_trips_and_survives_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let block = catalog().get("DL5").unwrap();
    let params = ModelParams::default();
    let built = PoseModel::load_or_build(dir.path(), block, &params).unwrap();
    let path = PoseModel::cache_path(dir.path(), block, &params);
    assert!(path.is_file());
    let loaded = PoseModel::load_or_build(dir.path(), block, &params).unwrap();
    assert_eq!(built.points, loaded.points);
    assert_eq!(built.offsets, loaded.offsets);
    assert_eq!(built.entries, loaded.entries);
    // Other parameters, other file.
    let coarse = ModelParams { distance_step_rel: 0.08, ..params };
    assert_ne!(PoseModel::cache_path(dir.path(), block, &coarse), path);
    // A truncated or garbled cache is rebuilt.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let rebuilt = PoseModel::load_or_build(dir.path(), block, &params).unwrap();
    assert_eq!(rebuilt.entries, built.entries);
    std::fs::write(&path, b"not a model").unwrap();
    assert_eq!(PoseModel::load_or_build(dir.path(), block, &params).unwrap().entries, built.entries);
}

#[test]
fn fit_cli_writes_a_plan_with_scores() {
    use blockscan::cloud::{Cloud, Field, FieldValues, Sensor, write_ply};
    use blockscan::plan::read_plan;
    let dir = tempfile::tempdir().unwrap();
    let tp4 = catalog().get("TP4").unwrap();
    let dl5 = catalog().get("DL5").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let placed = [
        Placed { block: tp4, rotation: random_rotation(&mut rng), position: DVec3::new(0.0, 0.0, 0.0) },
        Placed { block: dl5, rotation: random_rotation(&mut rng), position: DVec3::new(4.0, 0.0, 0.2) },
    ];
    let (points, labels) = simulate(&placed, &UAV, 5).unwrap();
    // Survey coordinates: a far origin.
    let origin = DVec3::new(50_000.0, -20_000.0, 10.0);
    let mut cloud = Cloud::new(Sensor::Uav);
    cloud.points = points;
    cloud.recompute_bounds(origin);
    cloud.fields.push(Field { name: "instance".into(), values: FieldValues::Int(labels.iter().map(|&l| l + 10).collect()) });
    let scene = dir.path().join("scene_uav.ply");
    write_ply(&scene, origin, &cloud).unwrap();
    let out = dir.path().join("plan.json");
    let catalog_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/blocks/catalog.toml");
    let cache = dir.path().join("cache");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_blockscan"))
        .args(["fit", scene.to_str().unwrap(), "--types", "TP4,DL5", "--out", out.to_str().unwrap()])
        .arg("--catalog")
        .arg(&catalog_path)
        .arg("--cache")
        .arg(&cache)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let plan = read_plan(&out).unwrap();
    assert_eq!(plan.blocks.len(), 2);
    for (b, p) in plan.blocks.iter().zip(&placed) {
        assert_eq!(b.type_name, p.block.name);
        assert!(b.id == 10 || b.id == 11);
        assert!((b.position_vec() - (origin + p.position)).length() < 0.015, "{:?}", b.position);
        assert!(p.block.symmetry.rotation_distance_deg(b.rotation_matrix(), p.rotation) < 1.0);
        assert!(b.fitness > 0.9 && b.rmse > 0.0 && b.points > 100);
        assert_eq!(b.scores.len(), 2);
    }
    // The model cache was written, and a second run gives the same plan.
    assert!(std::fs::read_dir(&cache).unwrap().count() >= 2);
    let out2 = dir.path().join("plan2.json");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_blockscan"))
        .args(["fit", scene.to_str().unwrap(), "--types", "TP4,DL5", "--out", out2.to_str().unwrap()])
        .arg("--catalog")
        .arg(&catalog_path)
        .arg("--cache")
        .arg(&cache)
        .output()
        .unwrap();
    assert!(run.status.success());
    assert_eq!(read_plan(&out2).unwrap(), plan);
    // Missing labels: a clear error.
    let bare = dir.path().join("bare.ply");
    let mut c2 = cloud.clone();
    c2.fields.clear();
    write_ply(&bare, origin, &c2).unwrap();
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_blockscan"))
        .args(["fit", bare.to_str().unwrap(), "--out", dir.path().join("p3.json").to_str().unwrap()])
        .arg("--catalog")
        .arg(&catalog_path)
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("instance"));
}

/// The alternatives of a fit: per type up to the number asked, the winner's type first among
/// its own, one of them the block's pose, and the same for the same seed.
#[test]
fn alternatives_hold_the_pose_and_are_deterministic() {
    use blockscan::pose::fit_segment_alternatives;
    let (block, r, x, points) = posed("TP8", 3, &UAV);
    let candidates: Vec<&PoseModel> = ["TP4", "TP8"].iter().map(|t| model(t)).collect();
    let alternatives = fit_segment_alternatives(&points, None, &candidates, &fit_params(), 7, 3).unwrap();
    assert!(!alternatives.is_empty());
    for type_name in ["TP4", "TP8"] {
        let n = alternatives.iter().filter(|a| a.winner().type_name == type_name).count();
        assert!((1..=3).contains(&n), "{type_name}: {n} alternatives");
    }
    let right = alternatives
        .iter()
        .filter(|a| a.winner().type_name == "TP8")
        .any(|a| (a.winner().position - x).length() < 0.05 * block.height && block.symmetry.rotation_distance_deg(r, a.winner().rotation) < 5.0);
    assert!(right, "no alternative holds the block's pose");
    // Every alternative keeps the other type's best pose in its slot.
    for a in &alternatives {
        assert_eq!(a.fits.len(), 2);
        assert_eq!(a.fits[a.best].type_name, a.winner().type_name);
    }
    let again = fit_segment_alternatives(&points, None, &candidates, &fit_params(), 7, 3).unwrap();
    let poses = |v: &[SegmentFit]| v.iter().map(|a| (a.best, a.fits.clone())).collect::<Vec<_>>();
    assert_eq!(poses(&alternatives), poses(&again));
}

/// The surface's grid answers (ICP, scores, refinement) agree with a full BVH search on the
/// shipped meshes, near the surface (exact) and far from it (the BVH fallback), and its
/// inside/outside calls agree with the closest triangle's normal.
#[test]
fn mesh_surface_grid_matches_a_full_search() {
    use blockscan::catalog::symmetry_check::SurfaceDistance;
    use blockscan::pose::model::Side;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for name in ["TP4", "DL5"] {
        let block = catalog().get(name).unwrap();
        let surface = &model(name).surface;
        let full = SurfaceDistance::new(&block.mesh).unwrap();
        let r = block.diameter as f32;
        let (mut within, mut inside) = (0, 0);
        for _ in 0..4000 {
            let (s, n) = block.samples[rng.random_range(0..block.samples.len())];
            let p = s + n * rng.random_range(-0.3 * r..0.4 * r) + Vec3::new(rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02), 0.0);
            let exact = full.distance(p) as f32;
            assert!((surface.distance(p) - exact).abs() < 1e-5, "{name} {p}: {} vs {exact}", surface.distance(p));
            match surface.closest(p, 0.1 * r) {
                Some((c, normal)) => {
                    assert!((c.distance(p) - exact).abs() < 1e-5 && exact <= 0.1 * r + 1e-5, "{name} {p}");
                    assert!((normal.length() - 1.0).abs() < 1e-4);
                }
                None => assert!(exact > 0.1 * r - 1e-5, "{name} {p}: none but {exact}"),
            }
            match surface.side(p, 0.05) {
                Side::Within(d) => {
                    within += 1;
                    assert!((d - exact).abs() < 1e-5);
                }
                Side::Inside => inside += 1,
                Side::Outside => {}
            }
        }
        assert!(within > 200 && inside > 200, "{name}: within {within}, inside {inside}");
    }
}

/// The clearance a beam march skips by is safe: `None` exactly where `side` says inside,
/// and no point closer than the clearance lies inside deeper than the depth asked — but
/// for the few the closest triangle's normal calls outside where an edge or corner of a
/// concave part is closest (the same sign `side` gives them).
#[test]
fn mesh_surface_clearance_never_skips_into_the_solid() {
    use blockscan::pose::model::Side;
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for name in ["TP4", "DL5"] {
        let block = catalog().get(name).unwrap();
        let surface = &model(name).surface;
        let r = block.diameter as f32;
        let (mut clear, mut deep, mut probes, mut skipped_in) = (0, 0, 0, 0);
        for _ in 0..2000 {
            let (s, n) = block.samples[rng.random_range(0..block.samples.len())];
            let p = s + n * rng.random_range(-0.2 * r..0.4 * r);
            let depth = rng.random_range(0.01..0.1f32);
            match surface.clearance(p, depth) {
                None => {
                    deep += 1;
                    assert_eq!(surface.side(p, depth), Side::Inside, "{name} {p}");
                }
                Some(c) => {
                    clear += 1;
                    assert!(c > 0.0 && surface.side(p, depth) != Side::Inside, "{name} {p}");
                    for _ in 0..8 {
                        let dir = Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0f32)).normalize_or_zero();
                        let q = p + dir * c * rng.random_range(0.0..0.999f32);
                        probes += 1;
                        if surface.side(q, depth) == Side::Inside {
                            skipped_in += 1;
                        }
                    }
                }
            }
        }
        println!("{name}: clear {clear}, deep {deep}, {skipped_in} of {probes} probes inside");
        assert!(clear > 200 && deep > 200, "{name}: clear {clear}, deep {deep}");
        assert!(skipped_in * 200 <= probes, "{name}: {skipped_in} of {probes} probes within the clearance are inside");
    }
}
