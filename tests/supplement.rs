//! Supplemental works (issue 45, part 2): on synthetic two-layer armour with blocks taken
//! out of the top layer, `supplement` places about as many new blocks as were taken out
//! (against the same scene untouched), none inside another, each resting on two blocks or
//! the ground, the same for the same seed; bad inputs name the file and the field.

use blockscan::catalog::{BlockType, Catalog};
use blockscan::cloud::Scene;
use blockscan::design::Design;
use blockscan::plan::{Plan, Status, read_plan, write_plan};
use blockscan::supplement::synth_case;
use blockscan::supplement::{Supplement, SupplementParams, supplement};
use blockscan::synth::check::max_interpenetration;
use blockscan::synth::{Placement, PlacedBlock, Sensors, SynthConfig, SynthScene, make_scene};
use glam::{DVec3, Quat};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The survey origin of the scenes: survey coordinates far from zero, as on site.
const ORIGIN: DVec3 = DVec3::new(52_000.0, 118_000.0, 0.0);
/// The type of the armour and of the new blocks.
const TYPE: &str = "TP2";
/// Blocks taken out of the top layer.
const REMOVED: usize = 12;

fn catalog() -> &'static Catalog {
    static CATALOG: OnceLock<Catalog> = OnceLock::new();
    CATALOG.get_or_init(|| Catalog::load(Path::new("assets/blocks/catalog.toml")).expect("shipped catalog"))
}

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_blockscan"))
}

fn config() -> SynthConfig {
    let mut cfg = SynthConfig { types: vec![(TYPE.into(), 1.0)], blocks: 110, placement: Placement::Random, sensors: Sensors::Uav, ..SynthConfig::default() };
    // The UAV sees the whole slope (no water), thinly: the clouds test needs the ground, not detail.
    cfg.profile.water_level_m = -20.0;
    cfg.profile.uav.density_per_m2 = 150.0;
    cfg
}

/// One synthetic armour scene, made once for all tests.
fn scene() -> &'static SynthScene {
    static SCENE: OnceLock<SynthScene> = OnceLock::new();
    SCENE.get_or_init(|| make_scene(catalog(), &config(), 21).expect("scene"))
}

fn block_type() -> &'static BlockType {
    catalog().get(TYPE).expect("type")
}

/// The design at the top of the untouched armour (its section raised by the armour's
/// thickness), specified at the untouched armour's packing.
fn design() -> Design {
    static DESIGN: OnceLock<Design> = OnceLock::new();
    DESIGN
        .get_or_init(|| {
            let design = synth_case::design_at_armour_top(&scene().section, &truth(), catalog(), TYPE, ORIGIN).expect("design").0;
            let packing = synth_case::armour_packing(&design, &truth(), catalog(), TYPE).expect("packing");
            design.with_packing(packing).expect("a positive packing")
        })
        .clone()
}

/// The thickness the fallback ground lies below the design (the default of `supplement`).
fn thickness() -> f64 {
    2.0 * blockscan::supplement::LAYER_COEFFICIENT * block_type().volume.cbrt()
}

fn top_layer_patch(scene: &SynthScene, design: &Design, n: usize) -> Vec<usize> {
    let patch = synth_case::top_layer_patch(scene, design, ORIGIN, n);
    assert_eq!(patch.len(), n, "not enough top-layer blocks in the stretch");
    patch
}

fn truth() -> Plan {
    scene().truth_plan(catalog(), "assets/blocks/catalog.toml", ORIGIN)
}

/// The truth plan without the blocks at `removed` (scene indices).
fn without(plan: &Plan, removed: &[usize]) -> Plan {
    let mut p = plan.clone();
    p.blocks.retain(|b| !removed.contains(&(b.id as usize - 1)));
    p
}

fn params(seed: u64) -> SupplementParams {
    SupplementParams::new(TYPE, seed)
}

fn run(plan: &Plan, survey: Option<&Scene>, seed: u64) -> Supplement {
    supplement(plan, &design(), catalog(), survey, &params(seed)).expect("supplement")
}

/// As-built and new blocks in the scene frame, for the synth checks.
fn placed(plan: &Plan, new: &Plan) -> Vec<PlacedBlock> {
    plan.blocks
        .iter()
        .chain(&new.blocks)
        .map(|b| PlacedBlock { type_index: 0, rotation: b.quaternion().as_quat(), translation: (b.position_vec() - ORIGIN).as_vec3() })
        .collect()
}

/// Independent check of support: blocks whose meshes come within 5 cm of a new block's
/// mesh (the convex parts rapier touches with stand a little off the mesh), and whether its
/// lowest vertex is within 5 cm of the fallback ground.
fn support(plan: &Plan, new: &Plan, k: usize) -> (usize, bool) {
    use parry3d::shape::TriMesh;
    let t = block_type();
    let mesh = TriMesh::new(t.mesh.vertices.clone(), t.mesh.triangles.clone()).expect("mesh");
    let all = placed(plan, new);
    let me = all[plan.blocks.len() + k];
    // Two blocks can touch while their centres are up to two bounding radii apart.
    let reach = blockscan::supplement::ground::bounding_radius(t) as f32;
    let pose = |b: &PlacedBlock| parry3d::math::Pose::from_parts(b.translation, b.rotation);
    let touching = all
        .iter()
        .enumerate()
        .filter(|&(i, b)| i != plan.blocks.len() + k && b.translation.distance(me.translation) < 2.0 * reach)
        .filter(|(_, b)| parry3d::query::distance(&pose(&me), &mesh, &pose(b), &mesh).expect("distance").distance <= 0.05)
        .count();
    let d = design();
    let ground_gap = t
        .mesh
        .vertices
        .iter()
        .map(|v| {
            let w = ORIGIN + me.world_from_block(*v).as_dvec3();
            let (_, o) = d.chainage_offset(w.truncate());
            let (lo, hi) = d.offset_range();
            w.z - (d.level_at(o.clamp(lo, hi)).expect("level") - thickness())
        })
        .fold(f64::INFINITY, f64::min);
    (touching, ground_gap <= 0.05)
}

#[test]
fn blocks_taken_out_are_put_back_about_one_for_one() {
    let design = design();
    let truth = truth();
    let removed = top_layer_patch(scene(), &design, REMOVED);
    let holed = without(&truth, &removed);

    let untouched = run(&truth, None, 5);
    let filled = run(&holed, None, 5);
    let (nu, nf) = (untouched.plan.blocks.len(), filled.plan.blocks.len());
    eprintln!("untouched: {nu} new blocks, {:?}", untouched.summary.deficit_before);
    eprintln!("holed: {nf} new blocks for {REMOVED} taken out; before {:?}, after {:?}; {:?}", filled.summary.deficit_before, filled.summary.remaining_deficit, filled.summary.placement);
    // The synthetic layer is uneven: a few thin spots of the untouched armour lie beyond the
    // tolerance below the design (its lower quartile) and get blocks too.
    assert!(nu * 2 <= REMOVED, "the untouched scene needed {nu} new blocks");
    let net = nf as f64 - nu as f64;
    assert!((net - REMOVED as f64).abs() <= 0.25 * REMOVED as f64, "{nf} new blocks ({nu} on the untouched scene) for {REMOVED} taken out");
    assert!(filled.summary.deficit_before.cells_short > untouched.summary.deficit_before.cells_short, "the hole is short");
    assert!(filled.summary.remaining_deficit.volume_m3 < filled.summary.deficit_before.volume_m3);
    // Filled by packing: the hole's windows were short and are no longer.
    assert_eq!(filled.summary.fill, "packing");
    let (p0, p1) = (
        filled.summary.packing_before.as_ref().expect("packing"),
        filled.summary.packing_after.as_ref().expect("packing"),
    );
    let pu = untouched.summary.packing_before.as_ref().expect("packing");
    assert!(
        p0.cells_short > pu.cells_short && p1.cells_short < p0.cells_short,
        "short windows: untouched {pu:?}, holed {p0:?} → {p1:?}"
    );
    assert!(p1.lowest_share > p0.lowest_share, "{p0:?} → {p1:?}");

    // The plan: new blocks only, supplemental, ids after the as-built's largest, in the stretch.
    let largest = holed.blocks.iter().map(|b| b.id).max().expect("blocks");
    for (k, b) in filled.plan.blocks.iter().enumerate() {
        assert_eq!(b.status, Status::Supplemental);
        assert_eq!(b.type_name, TYPE);
        assert_eq!(b.id, largest + 1 + k as u32);
        assert!(design.contains_xy(b.position_vec().truncate()), "block {} outside the stretch", b.id);
    }
    assert_eq!(filled.summary.count, nf);
    assert_eq!(filled.summary.per_5m.iter().map(|b| b.count).sum::<usize>(), nf);
    // Each bin's packing with the new blocks, and what it still lacks.
    for b in &filled.summary.per_5m {
        let (p0, p1, lacking) = (b.packing_before.expect("packing"), b.packing_after.expect("packing"), b.still_lacking.expect("lacking"));
        assert!(p1 >= p0 && lacking >= 0.0, "{b:?}");
    }
    assert!(filled.summary.per_5m.iter().any(|b| b.packing_after > b.packing_before), "no bin's packing rose");
    if filled.summary.placement.stopped == "filled" {
        assert!(filled.summary.per_5m.iter().all(|b| b.still_lacking.is_some_and(|l| l < 0.5)), "filled, yet a bin lacks blocks");
    }
    // Each connected part of the works on its own (`section_m` None) still puts a hole back.
    let mut by_parts = params(5);
    by_parts.section_m = None;
    let parts = supplement(&holed, &design, catalog(), None, &by_parts).expect("supplement by parts");
    assert!(parts.summary.count * 2 >= REMOVED && parts.summary.count <= 2 * REMOVED, "{} new blocks by parts", parts.summary.count);
    let mass = block_type().mass_t.expect("mass") * nf as f64;
    assert!((filled.summary.total_mass_t.expect("mass") - mass).abs() < 1e-9);

    // None inside another block by more than 2 cm (surface samples against the meshes).
    let t = block_type();
    let (depth, pair) = max_interpenetration(&[t], &placed(&holed, &filled.plan)).expect("check");
    let new_ids = holed.blocks.len() + 1..;
    let worst_new = pair.is_some_and(|(a, b)| new_ids.contains(&a) || new_ids.contains(&b));
    assert!(!worst_new || depth <= 0.02, "new blocks {pair:?} interpenetrate by {:.1} mm", depth * 1e3);
    for nb in &filled.blocks {
        assert!(nb.penetration_m <= 0.02);
    }
    // Each resting on two blocks or the ground, by rapier's contacts and by the meshes.
    for (k, nb) in filled.blocks.iter().enumerate() {
        assert!(nb.on_ground || nb.contacts >= 2, "block {k}: {} contacts", nb.contacts);
        let (touching, on_ground) = support(&holed, &filled.plan, k);
        assert!(on_ground || touching >= 2, "new block {k}: meshes touch {touching} blocks, ground {on_ground}");
    }

    // Same seed, same plan; another seed, another.
    let again = run(&holed, None, 5);
    assert_eq!(again.plan, filled.plan);
    let other = run(&holed, None, 6);
    assert_ne!(other.plan, filled.plan);
}

/// The UAV survey of the scene with only `keep` of its blocks.
fn survey_of(scene: &SynthScene, keep: &[usize]) -> Scene {
    let holed = synth_case::measured_without(scene, &config(), &[&block_type().mesh], keep, 99).expect("measure");
    synth_case::survey_of(&holed, ORIGIN)
}

#[test]
fn survey_points_no_block_explains_are_the_ground() {
    let design = design();
    let truth = truth();
    let removed = top_layer_patch(scene(), &design, REMOVED);
    let holed = without(&truth, &removed);
    let keep: Vec<usize> = (0..scene().blocks.len()).filter(|i| !removed.contains(i)).collect();
    let survey = survey_of(scene(), &keep);
    let survey_all = survey_of(scene(), &(0..scene().blocks.len()).collect::<Vec<_>>());
    let untouched = run(&truth, Some(&survey_all), 5);
    let filled = run(&holed, Some(&survey), 5);
    let s = &filled.summary;
    let figures = s.survey.as_ref().expect("survey figures");
    let nu = untouched.summary.count;
    eprintln!("with clouds: {} new blocks ({nu} untouched); {figures:?}; before {:?} after {:?}", s.count, s.deficit_before, s.remaining_deficit);
    assert!(figures.unexplained > 0 && figures.unexplained < figures.points_near / 2, "{figures:?}");
    assert_eq!(s.ground, "survey points");
    let net = s.count as f64 - nu as f64;
    assert!((net - REMOVED as f64).abs() <= 0.25 * REMOVED as f64, "{} new blocks ({nu} untouched) for {REMOVED} taken out", s.count);

    // Blocks left out of the plan but still on site are seen in the points: nothing to add there.
    let unplanned = run(&holed, Some(&survey_all), 5);
    assert!(
        unplanned.summary.count as f64 <= nu as f64 + 0.25 * REMOVED as f64,
        "{} new blocks where the points show the {REMOVED} blocks still there ({nu} untouched)",
        unplanned.summary.count
    );
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

fn cli(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(bin()).args(args).output().expect("run blockscan");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn cli_writes_a_plan_with_a_summary_and_names_bad_inputs() {
    let dir = tempfile::tempdir().expect("tmp");
    let design = design();
    let truth = truth();
    let removed = top_layer_patch(scene(), &design, REMOVED);
    let holed = without(&truth, &removed);
    let plan_path = dir.path().join("as_built.json");
    write_plan(&plan_path, &holed).expect("plan");
    let design_path = write(dir.path(), "design.toml", &design.to_toml());
    let out = dir.path().join("supplement.json");
    let (p, d, o) = (plan_path.to_str().expect("utf8"), design_path.to_str().expect("utf8"), out.to_str().expect("utf8"));

    let (ok, stdout, stderr) = cli(&["supplement", "--plan", p, "--design", d, "--type", TYPE, "--seed", "5", "--out", o]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("| new blocks (TP2) |") && stdout.contains("| time |"), "{stdout}");
    // The file is a plan any reader takes, with the summary beside it.
    let plan = read_plan(&out).expect("reads as a plan");
    let library = run(&holed, None, 5);
    assert_eq!(plan.blocks.len(), library.plan.blocks.len());
    for (a, b) in plan.blocks.iter().zip(&library.plan.blocks) {
        assert_eq!((a.id, a.status), (b.id, b.status));
        assert!(a.position_vec().distance(b.position_vec()) < 1e-9, "CLI and library differ");
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("read")).expect("json");
    let summary = &json["summary"];
    assert_eq!(summary["count"].as_u64(), Some(plan.blocks.len() as u64));
    for key in ["total_mass_t", "per_5m", "remaining_deficit", "deficit_before", "cells_still_short"] {
        assert!(!summary[key].is_null(), "summary has no {key}");
    }

    // A type not in the catalog: named with the option.
    let (ok, _, stderr) = cli(&["supplement", "--plan", p, "--design", d, "--type", "TP9", "--out", o]);
    assert!(!ok && stderr.contains("--type TP9") && stderr.contains("not in the catalog"), "{stderr}");
    // An as-built plan outside the stretch: the plan file and its blocks are named.
    let mut far = holed.clone();
    for b in &mut far.blocks {
        b.position[0] += 500.0;
    }
    let far_path = dir.path().join("far.json");
    write_plan(&far_path, &far).expect("plan");
    let (ok, _, stderr) = cli(&["supplement", "--plan", far_path.to_str().expect("utf8"), "--design", d, "--type", TYPE, "--out", o]);
    assert!(!ok && stderr.contains("far.json: blocks: none of the") && stderr.contains("design.toml"), "{stderr}");
    // A bad design: the design file and the field.
    let bad = write(dir.path(), "bad.toml", &design.to_toml().replace("seaward = \"right\"", "seaward = \"right\"\nslope = 2"));
    let (ok, _, stderr) = cli(&["supplement", "--plan", p, "--design", bad.to_str().expect("utf8"), "--type", TYPE, "--out", o]);
    assert!(!ok && stderr.contains("bad.toml") && stderr.contains("unknown field `slope`"), "{stderr}");
    let flat = write(dir.path(), "flat.toml", "format = \"blockscan-design/1\"\naxis = [[1.0, 2.0], [1.0, 2.0]]\nseaward = \"left\"\nprofile = [[0.0, 1.0], [1.0, 1.0]]\n");
    let (ok, _, stderr) = cli(&["supplement", "--plan", p, "--design", flat.to_str().expect("utf8"), "--type", TYPE, "--out", o]);
    assert!(!ok && stderr.contains("flat.toml: axis:"), "{stderr}");
    // A negative section length is refused, not taken as 0 (each part of the works).
    let (ok, _, stderr) = cli(&["supplement", "--plan", p, "--design", d, "--type", TYPE, "--section-m=-5", "--out", o]);
    assert!(!ok && stderr.contains("section_m must be a positive number"), "{stderr}");
}

#[test]
fn a_supplemental_plan_round_trips_through_csv() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut plan = Plan::new(ORIGIN, "catalog.toml");
    let mut b = blockscan::plan::Block::new(7, TYPE, ORIGIN + DVec3::new(1.0, 2.0, 3.0), glam::DMat3::from_quat(Quat::from_rotation_z(0.3).as_dquat()));
    b.status = Status::Supplemental;
    plan.blocks.push(b);
    let csv = dir.path().join("p.csv");
    blockscan::plan::write_plan_csv(&csv, &plan).expect("csv");
    assert!(std::fs::read_to_string(&csv).expect("read").contains(",supplemental"));
    let back = blockscan::plan::read_plan_csv(&csv).expect("read csv");
    assert_eq!(back.blocks[0].status, Status::Supplemental);
    assert_eq!(Status::parse("supplemental"), Some(Status::Supplemental));
}
