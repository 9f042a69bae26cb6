//! Synthetic scenes: physics stacking, sensor simulation, output files.

use blockscan::catalog::Catalog;
use blockscan::cloud::{Input, Scene};
use blockscan::plan::read_plan;
use blockscan::synth::check::{check_scene, max_interpenetration};
use blockscan::synth::write::{WriteOptions, read_manifest, write_scene};
use blockscan::synth::{Layout, Placement, Sensors, SynthConfig, make_scene};
use std::path::{Path, PathBuf};
use std::process::Command;

fn catalog() -> Catalog {
    Catalog::load(Path::new("assets/blocks/catalog.toml")).expect("shipped catalog")
}

fn config(blocks: usize, placement: Placement) -> SynthConfig {
    SynthConfig { blocks, placement, ..SynthConfig::default() }
}

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_blockscan"))
}

#[test]
fn settled_blocks_do_not_interpenetrate() {
    let cat = catalog();
    for placement in [Placement::Random, Placement::Crane] {
        let cfg = config(24, placement);
        let scene = make_scene(&cat, &cfg, 7).expect("scene");
        assert!(scene.blocks.len() >= 20, "{placement:?}: only {} of 24 blocks stayed", scene.blocks.len());
        let types: Vec<_> = cfg.types.iter().map(|(n, _)| cat.get(n).expect("type")).collect();
        let (depth, pair) = max_interpenetration(&types, &scene.blocks).expect("check");
        assert!(depth <= 0.01, "{placement:?}: blocks {pair:?} interpenetrate by {:.1} mm", depth * 1e3);
        // The blocks rest on each other: a pile, not a scatter.
        let mean_z = scene.blocks.iter().map(|b| b.translation.z).sum::<f32>() / scene.blocks.len() as f32;
        assert!(mean_z > cfg.toe_z as f32, "{placement:?}: blocks sank below the toe");
    }
}

#[test]
fn same_seed_same_scene_other_seed_other_scene() {
    let cat = catalog();
    let cfg = config(10, Placement::Random);
    let a = make_scene(&cat, &cfg, 3).expect("scene");
    let b = make_scene(&cat, &cfg, 3).expect("scene");
    assert_eq!(a.blocks, b.blocks);
    assert_eq!(a.points, b.points);
    let c = make_scene(&cat, &cfg, 4).expect("scene");
    assert_ne!(a.blocks, c.blocks);
}

#[test]
fn density_and_noise_match_the_profile() {
    let cat = catalog();
    let mut cfg = config(20, Placement::Random);
    // The random noise model alone: footprint blur (the centroid of several returns per
    // beam) adds a systematic scatter over edges on top of it; `bench synth` reports both.
    cfg.profile.mbes.footprint_rays = 1;
    let scene = make_scene(&cat, &cfg, 11).expect("scene");
    let dir = tempfile::tempdir().expect("tmp");
    let entry = write_scene(&scene, &cat, "catalog.toml", dir.path(), "s", glam::DVec3::ZERO, WriteOptions::default())
        .expect("write");
    let cloud = dir.path().join(&entry.clouds[0]);
    let checks = check_scene(&cat, &[cloud.as_path()], &dir.path().join(&entry.truth), &cfg.profile).expect("check");
    assert_eq!(checks.len(), 2, "both sensors");
    for c in &checks {
        let rel = c.density_per_m2 / c.profile_density_per_m2 - 1.0;
        assert!(rel.abs() <= 0.10, "{}: density {:.0} vs {:.0}", c.sensor, c.density_per_m2, c.profile_density_per_m2);
        assert!(!c.noise.is_empty(), "{}: no noise figures", c.sensor);
        for n in &c.noise {
            let rel = n.measured_sigma_m / n.profile_sigma_m - 1.0;
            assert!(rel.abs() <= 0.10, "{} at {:?} m: σ {:.4} vs {:.4}", c.sensor, n.depth_m, n.measured_sigma_m, n.profile_sigma_m);
        }
    }
    // UAV points lie above the water, MBES points below (up to noise and spikes).
    let (s, _) = Scene::read(&[Input { path: cloud, sensor: None }]).expect("read back");
    let sensor = s.clouds[0].field("sensor").expect("sensor field");
    let mut wrong = 0;
    for (i, p) in s.clouds[0].points.iter().enumerate() {
        let z = s.origin.z + p.z as f64;
        let code = sensor.values.get_f64(i).unwrap_or(-1.0) as i32;
        if (code == 0 && z < -0.1) || (code == 1 && z > 0.1) {
            wrong += 1;
        }
    }
    assert!(wrong * 100 < s.clouds[0].len(), "{wrong} points on the wrong side of the water level");
}

#[test]
fn pile_and_single_sensor_scenes() {
    let cat = catalog();
    let cfg = SynthConfig {
        blocks: 12,
        layout: Layout::Pile,
        sensors: Sensors::Uav,
        types: vec![("DL5".into(), 1.0), ("TP4".into(), 1.0)],
        ..SynthConfig::default()
    };
    let scene = make_scene(&cat, &cfg, 5).expect("pile");
    assert!(scene.points.iter().all(|p| p.sensor == blockscan::cloud::Sensor::Uav));
    assert!(scene.blocks.len() >= 10);
    let visible = (1..=scene.blocks.len() as i32).filter(|id| scene.points.iter().any(|p| p.instance == *id)).count();
    assert!(visible * 10 >= scene.blocks.len() * 7, "only {visible} blocks seen from the air");
}

#[test]
fn synth_command_writes_scenes_truth_and_manifest() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("set");
    let status = Command::new(bin())
        .args(["synth", "--blocks", "8", "--scenes", "2", "--seed", "9", "--origin", "531250,3912480,0", "--out"])
        .arg(&out)
        .status()
        .expect("run");
    assert!(status.success());
    let (manifest, base) = read_manifest(&out.join("manifest.json")).expect("manifest");
    assert_eq!(manifest.scenes.len(), 2);
    assert_ne!(manifest.scenes[0].seed, manifest.scenes[1].seed);
    for s in &manifest.scenes {
        let plan = read_plan(&base.join(&s.truth)).expect("truth");
        plan.validate().expect("valid truth");
        assert_eq!(plan.blocks.len(), s.blocks);
        assert!(plan.blocks.iter().all(|b| b.position[0] > 531000.0), "survey coordinates");
        let (scene, _) = Scene::read(&[Input { path: base.join(&s.clouds[0]), sensor: None }]).expect("cloud");
        let cloud = &scene.clouds[0];
        assert_eq!(cloud.len(), s.uav_points + s.mbes_points);
        let inst = cloud.field("instance").expect("instance");
        for i in 0..cloud.len() {
            let id = inst.values.get_f64(i).unwrap_or(-2.0) as i64;
            assert!(id == -1 || plan.block(id as u32).is_some(), "label {id} not in the truth");
        }
        assert!((scene.origin.x - 531250.0).abs() < 100.0);
    }
}

#[test]
fn synth_command_reports_bad_arguments() {
    let dir = tempfile::tempdir().expect("tmp");
    let run = |args: &[&str]| {
        let o = Command::new(bin()).arg("synth").args(args).arg("--out").arg(dir.path().join("x")).output().expect("run");
        assert!(!o.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let e = run(&["--types", "TP4,XX9"]);
    assert!(e.contains("XX9") && e.contains("catalog built-in"), "{e}");
    let profile = dir.path().join("p.toml");
    std::fs::write(&profile, "[uav]\ndensity_per_m2 = -5\n").expect("write");
    let e = run(&["--profile", profile.to_str().expect("utf8")]);
    assert!(e.contains("p.toml") && e.contains("density_per_m2"), "{e}");
    std::fs::write(&profile, "[uav]\ndensty = 5\n").expect("write");
    let e = run(&["--profile", profile.to_str().expect("utf8")]);
    assert!(e.contains("p.toml") && e.contains("densty"), "{e}");
    let variety = dir.path().join("v.toml");
    std::fs::write(&variety, "[sensor]\n\"uav.noise\" = [0.0, 0.01]\n").expect("write");
    let e = run(&["--variety", variety.to_str().expect("utf8")]);
    assert!(e.contains("v.toml") && e.contains("uav.noise"), "{e}");
    std::fs::write(&variety, "[bed]\nkind = \"gravel\"\n").expect("write");
    let e = run(&["--variety", variety.to_str().expect("utf8")]);
    assert!(e.contains("v.toml") && e.contains("gravel"), "{e}");
    let e = run(&["--slope", "steep"]);
    assert!(e.contains("--slope"), "{e}");
    let e = run(&["--origin", "1,2"]);
    assert!(e.contains("--origin"), "{e}");
}

/// Byte-exact reproduction needs the same floating-point results as the machine that made
/// the sample (rapier's settling is chaotic), so it is not part of the default run:
/// `cargo test --test synth -- --ignored` after changing synth, then scripts/make_sample.sh.
#[test]
#[ignore = "byte-exact across machines is not guaranteed; run after changing synth"]
fn the_bundled_sample_is_what_its_command_makes() {
    // The command of assets/samples/README.md (and scripts/make_sample.sh).
    let dir = tempfile::tempdir().expect("tmp");
    let status = Command::new(bin())
        .args([
            "synth", "--catalog", "assets/blocks/catalog.toml", "--types", "TP4,TP8", "--blocks", "30", "--toe-z", "-2.5",
            "--crest-z", "1.0", "--sensor", "both", "--seed", "1", "--split-sensors", "--name", "sample", "--origin",
            "531250,3912480,0", "--out",
        ])
        .arg(dir.path())
        .status()
        .expect("run");
    assert!(status.success());
    for f in ["sample_uav.ply", "sample_mbes.xyz"] {
        let made = std::fs::read(dir.path().join(f)).expect("made");
        let shipped = std::fs::read(Path::new("assets/samples").join(f)).expect("shipped");
        assert!(made == shipped, "{f} differs from what its command makes: regenerate with scripts/make_sample.sh");
    }
}

/// MBES soundings carry the vector to their transducer (the water level less the draft),
/// UAV points none, and no sounding's beam runs through a block of the scene: what
/// refinement's beam test assumes holds for the simulated surveys.
#[test]
fn mbes_beams_run_from_the_transducer_through_water() {
    use blockscan::cloud::Sensor;
    use blockscan::pipeline::refine::{RefineParams, Survey};
    use blockscan::pose::{ModelParams, PoseModel};
    let cat = catalog();
    let cfg = config(20, Placement::Random);
    let scene = make_scene(&cat, &cfg, 11).expect("scene");
    let transducer_z = (cfg.profile.water_level_m - cfg.profile.mbes.draft_m) as f32;
    let mbes: Vec<_> = scene.points.iter().filter(|p| p.sensor == Sensor::Mbes).collect();
    assert!(mbes.len() > 1000, "{} soundings", mbes.len());
    for p in &mbes {
        assert!(((p.point + p.to_sensor).z - transducer_z).abs() < 1e-3, "a beam ends at {:?}", p.point + p.to_sensor);
    }
    assert!(scene.points.iter().filter(|p| p.sensor == Sensor::Uav).all(|p| p.to_sensor == glam::Vec3::ZERO));

    let points: Vec<glam::Vec3> = scene.points.iter().map(|p| p.point).collect();
    let sensor: Vec<i32> = scene.points.iter().map(|p| p.sensor.code()).collect();
    let beams: Vec<glam::Vec3> = scene.points.iter().map(|p| p.to_sensor).collect();
    let survey = Survey::new(&points, &sensor).expect("survey").with_beams(&beams);
    let plan = scene.truth_plan(&cat, "catalog.toml", glam::DVec3::ZERO);
    let mut models = std::collections::HashMap::new();
    let (mut seen, mut crossed) = (0, 0);
    for b in &plan.blocks {
        let model = models
            .entry(b.type_name.clone())
            .or_insert_with(|| PoseModel::build(cat.get(&b.type_name).expect("type"), &ModelParams::default()).expect("model"));
        let (explained, _, c) = survey.explained_inside_crossed(model, b.rotation_matrix(), b.position_vec(), &RefineParams::default());
        seen += explained.iter().filter(|(i, _)| sensor[*i as usize] == 1).count();
        crossed += c;
    }
    assert!(seen > 500, "{seen} soundings on the blocks");
    // Spikes (1 %) pushed along the beam behind a surface are the only ones crossing.
    assert!(crossed * 50 <= seen, "{crossed} soundings seen through a block (of {seen} on blocks)");
}

#[test]
fn a_varied_world_is_seeded_and_shows_its_variety() {
    use blockscan::synth::Variety;
    let cat = catalog();
    let variety: Variety = toml::from_str(
        "[bed]\nkind = \"rubble\"\nstone_size_h = [0.2, 0.3]\ncrest_cap_m = [0.3, 0.4]\n[shape]\nproportion_jitter = 0.1\nwear_h = [0.01, 0.02]\ndefects = [1, 2]\ndefect_depth_h = [0.01, 0.02]\n[sensor]\n\"uav.hole_fraction\" = [0.05, 0.1]\n\"uav.noise_sigma_m\" = [0.02, 0.03]\n",
    )
    .expect("variety");
    let cfg = SynthConfig { blocks: 12, placement: Placement::Loose, sensors: Sensors::Uav, variety, ..SynthConfig::default() };
    let mut cfg = cfg;
    cfg.profile.water_level_m = -10.0;
    let a = make_scene(&cat, &cfg, 5).expect("scene");
    let b = make_scene(&cat, &cfg, 5).expect("scene");
    assert_eq!(a.blocks, b.blocks);
    assert_eq!(a.points, b.points);
    let draw = a.variety.as_ref().expect("a draw");
    assert!((0.02..0.03).contains(draw.sensor.get("uav.noise_sigma_m").expect("drawn")));
    assert!(a.section.stone_size_m > 0.0 && a.section.crest_cap_m >= 0.3);
    // A loose layer leaves the upper slope bare: no block centre above the covered share.
    let top = a.section.toe_width_m + blockscan::synth::stack::LOOSE_SLOPE_SHARE * a.section.slope_width_m();
    let h = cat.get("TP8").expect("TP8").height as f32;
    assert!(a.blocks.iter().all(|b| b.translation.y < top as f32 + h), "a block above the loose layer's reach");
    let ground = a.points.iter().filter(|p| p.instance < 1).count();
    assert!(ground * 3 > a.points.len(), "bed shows between the blocks: {ground} of {}", a.points.len());
}

#[test]
fn every_cast_shape_gets_a_collider() {
    // Two Dolos as cast in the dev family's scenes 1 and 2 of `--seed 4955`: parry's V-HACD
    // panics at its default resolution on one of them; stacking must still get colliders.
    use blockscan::catalog::BlockType;
    use blockscan::synth::collider::{block_collider, part_count};
    use blockscan::synth::{SensorProfile, Variety, casting};
    let cat = catalog();
    let variety = Variety::read(Path::new("scripts/families/dev.toml")).expect("dev families");
    let types = [cat.get("DL5").expect("DL5"), cat.get("DL10").expect("DL10")];
    for index in [1, 2] {
        let seed = blockscan::cli::synth::scene_seed(4955, index);
        let draw = variety.draw(seed, types.len(), &mut SensorProfile::default()).expect("draw");
        for (i, t) in types.iter().enumerate() {
            let mesh = casting::mould(t, &draw.proportions[i], draw.wear_h[i] * t.height);
            let cast = BlockType::from_mesh(&t.name, &t.family, t.mass_t, mesh, Some(t.symmetry.clone()));
            let shape = block_collider(&cast);
            assert!(part_count(&shape) >= 2, "{} of scene {index}: one convex part only", t.name);
        }
    }
}
