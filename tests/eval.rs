//! The evaluator on a synthetic pile of shipped catalog blocks at survey coordinates:
//! perfect plans, plans with known pose errors, symmetric equivalents, segmentation merges,
//! splits and small instances, wrong types, missed blocks, and `blockscan eval` end to end.

use blockscan::catalog::Catalog;
use blockscan::cloud::{Cloud, Field, FieldValues, Sensor, write_ply};
use blockscan::eval::{EvalOptions, LabelledPoints, Matching, Report, SegmentationReport, evaluate, evaluate_segmentation};
use blockscan::geom::rotation::rotation_about;
use blockscan::plan::{Block, Plan, write_plan};
use glam::{DMat3, DQuat, DVec3, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

const TYPES: [&str; 3] = ["TP4", "TP8", "DL5"];
const BLOCKS: u32 = 20;
/// Every this-many-th catalog sample becomes a cloud point (512 per block).
const SAMPLE_STRIDE: usize = 8;

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/blocks/catalog.toml")
}

fn catalog() -> &'static Catalog {
    static CATALOG: OnceLock<Catalog> = OnceLock::new();
    CATALOG.get_or_init(|| Catalog::load(&shipped()).unwrap())
}

/// A truth plan, its labelled cloud (points relative to `origin`) and the labels.
struct Pile {
    truth: Plan,
    origin: DVec3,
    points: Vec<Vec3>,
    labels: Vec<i32>,
}

/// A uniformly random rotation (Shoemake).
fn random_rotation(rng: &mut ChaCha8Rng) -> DMat3 {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    let q = DQuat::from_xyzw(
        (1.0 - u1).sqrt() * (tau * u2).sin(),
        (1.0 - u1).sqrt() * (tau * u2).cos(),
        u1.sqrt() * (tau * u3).sin(),
        u1.sqrt() * (tau * u3).cos(),
    )
    .normalize();
    DMat3::from_quat(q)
}

fn random_axis(rng: &mut ChaCha8Rng) -> DVec3 {
    random_rotation(rng) * DVec3::Z
}

/// 20 blocks (TP4, TP8, DL5 in turn) 6 m apart at x≈531250, y≈3912480, random rotations;
/// each block's points are every 8th of its type's surface samples, posed; plus ground
/// points labelled -1.
fn pile() -> Pile {
    let mut rng = ChaCha8Rng::seed_from_u64(20261213);
    let origin = DVec3::new(531_250.0, 3_912_480.0, 0.0);
    let mut truth = Plan::new(origin, shipped().display().to_string());
    let mut points = Vec::new();
    let mut labels = Vec::new();
    for k in 0..BLOCKS {
        let ty = TYPES[k as usize % TYPES.len()];
        let position = origin
            + DVec3::new(
                f64::from(k % 5) * 6.0 + rng.random_range(-0.5..0.5),
                f64::from(k / 5) * 6.0 + rng.random_range(-0.5..0.5),
                1.5 + rng.random_range(0.0..0.5),
            );
        let block = Block::new(k + 1, ty, position, random_rotation(&mut rng));
        for (s, _) in catalog().get(ty).unwrap().samples.iter().step_by(SAMPLE_STRIDE) {
            points.push((block.world_from_block(s.as_dvec3()) - origin).as_vec3());
            labels.push((k + 1) as i32);
        }
        truth.blocks.push(block);
    }
    for i in 0..300 {
        let p = DVec3::new(f64::from(i % 30) - 2.0, f64::from(i / 30) * 2.5 - 2.0, -0.5);
        points.push(p.as_vec3());
        labels.push(-1);
    }
    Pile { truth, origin, points, labels }
}

fn run(truth: &Plan, plan: &Plan, labels: Option<&LabelledPoints>) -> Report {
    evaluate(truth, plan, catalog(), labels, &EvalOptions::default()).unwrap()
}

/// The plan with every block's rotation replaced by `f(block index, rotation)`.
fn rotated(plan: &Plan, mut f: impl FnMut(usize, &Block) -> DMat3) -> Plan {
    let mut out = plan.clone();
    for (i, b) in out.blocks.iter_mut().enumerate() {
        let r = f(i, b);
        b.set_rotation(r);
    }
    out
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn a_plan_against_itself_is_perfect() {
    let p = pile();
    let labels = LabelledPoints { origin: p.origin, points: &p.points, predicted: &p.labels, truth: Some(&p.labels) };
    let r = run(&p.truth, &p.truth, Some(&labels));
    let s = r.segmentation.as_ref().unwrap();
    assert_eq!((s.truth_instances, s.small_truth_instances, s.predicted_instances, s.true_positives), (20, 0, 20, 20));
    assert_eq!((s.precision, s.recall, s.mean_iou), (Some(1.0), Some(1.0), Some(1.0)));
    for r in [r.clone(), run(&p.truth, &p.truth, None)] {
        let pose = &r.pose;
        assert_eq!(pose.matched, 20);
        assert_eq!((pose.correct.precision, pose.correct.recall), (Some(1.0), Some(1.0)));
        assert_eq!((pose.strictly_correct.precision, pose.strictly_correct.recall), (Some(1.0), Some(1.0)));
        assert_eq!(pose.type_accuracy, Some(1.0));
        assert_eq!(pose.translation_mm.as_ref().unwrap().max, 0.0);
        assert!(pose.rotation_deg.as_ref().unwrap().max < 1e-6);
        assert!(pose.add_s_mm.as_ref().unwrap().max < 1e-6);
        assert!(pose.missed.is_empty() && pose.unmatched_predicted.is_empty());
    }
    assert_eq!(r.pose.matching, Matching::Labels);
    assert_eq!(run(&p.truth, &p.truth, None).pose.matching, Matching::Centres);
    let fit = r.fit.as_ref().unwrap();
    assert_eq!((fit.blocks_fitted, fit.blocks_without_points, fit.points_of_unknown_ids), (20, 0, 0));
    assert_eq!(fit.points, 20 * 4096 / SAMPLE_STRIDE);
    assert!(fit.rmse_m.unwrap() < 1e-4, "{:?}", fit.rmse_m);
    assert_eq!(fit.matching_rate, Some(1.0));
}

#[test]
fn a_shift_of_30_mm_is_measured_as_30_mm_and_no_rotation() {
    let p = pile();
    let mut plan = p.truth.clone();
    let dir = DVec3::new(0.6, 0.8, 0.0);
    for b in &mut plan.blocks {
        b.position = (b.position_vec() + 0.03 * dir).to_array();
    }
    let r = run(&p.truth, &plan, None);
    let t = r.pose.translation_mm.as_ref().unwrap();
    assert!(close(t.median, 30.0, 0.1) && close(t.max, 30.0, 0.1), "{t:?}");
    assert!(r.pose.rotation_deg.as_ref().unwrap().max < 1e-6);
    assert_eq!(r.pose.strictly_correct.recall, Some(1.0));
    assert_eq!(r.pose.correct.recall, Some(1.0));
    // ADD-S of a pure shift is at most the shift.
    assert!(r.pose.add_s_mm.as_ref().unwrap().max <= 30.0 + 1e-6);

    // The fit sees the shift: points are up to 30 mm off the shifted surfaces.
    let labels = LabelledPoints { origin: p.origin, points: &p.points, predicted: &p.labels, truth: Some(&p.labels) };
    let fit = run(&p.truth, &plan, Some(&labels)).fit.unwrap();
    let rmse = fit.rmse_m.unwrap();
    assert!(rmse > 1e-3 && rmse <= 0.030 + 1e-6, "{rmse}");
    assert_eq!(fit.matching_rate, Some(1.0));
    let tight = evaluate(&p.truth, &plan, catalog(), Some(&labels), &EvalOptions { fit_tolerance_m: 0.001 }).unwrap();
    assert!(tight.fit.unwrap().matching_rate.unwrap() < 0.5);
}

#[test]
fn a_3_degree_turn_is_measured_as_3_degrees() {
    let p = pile();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let plan = rotated(&p.truth, |_, b| rotation_about(random_axis(&mut rng), 3f64.to_radians()) * b.rotation_matrix());
    let r = run(&p.truth, &plan, None);
    let rot = r.pose.rotation_deg.as_ref().unwrap();
    assert!(close(rot.median, 3.0, 0.01) && close(rot.max, 3.0, 0.01), "{rot:?}");
    assert_eq!(r.pose.translation_mm.as_ref().unwrap().max, 0.0);
    assert_eq!(r.pose.strictly_correct.recall, Some(1.0));
    assert_eq!(r.pose.correct.recall, Some(1.0));
}

#[test]
fn symmetric_equivalent_poses_have_no_error() {
    let p = pile();
    let plan = rotated(&p.truth, |i, b| {
        let group = &catalog().get(&b.type_name).unwrap().symmetry;
        assert!(group.order() >= 4, "{}: {}", b.type_name, group.name);
        b.rotation_matrix() * group.rotations[1 + i % (group.order() - 1)]
    });
    let r = run(&p.truth, &plan, None);
    assert!(r.pose.rotation_deg.as_ref().unwrap().max < 1e-6);
    for pair in &r.pose.pairs {
        // Within the design's bound, and in fact exactly (the samples are taken symmetrically).
        assert!(pair.add_s_m < 0.01 * pair.height_m, "block {} ({}): ADD-S {} m", pair.truth_id, pair.truth_type, pair.add_s_m);
        assert!(pair.add_s_m < 1e-5, "block {} ({}): ADD-S {} m", pair.truth_id, pair.truth_type, pair.add_s_m);
    }
    assert_eq!(r.pose.strictly_correct.recall, Some(1.0));
    assert_eq!(r.pose.correct.recall, Some(1.0));
}

#[test]
fn a_30_degree_error_is_not_strictly_correct() {
    let p = pile();
    let mut rng = ChaCha8Rng::seed_from_u64(30);
    let plan = rotated(&p.truth, |_, b| rotation_about(random_axis(&mut rng), 30f64.to_radians()) * b.rotation_matrix());
    let r = run(&p.truth, &plan, None);
    let rot = r.pose.rotation_deg.as_ref().unwrap();
    assert!(close(rot.median, 30.0, 0.01), "{rot:?}");
    assert_eq!(r.pose.strictly_correct.true_positives, 0);
    assert_eq!(r.pose.strictly_correct.recall, Some(0.0));
    for pair in &r.pose.pairs {
        assert!(!pair.strictly_correct);
        assert_eq!(pair.correct, pair.add_s_m < 0.1 * pair.height_m);
        assert!(pair.add_s_m > 0.0);
    }
}

#[test]
fn merged_split_and_small_instances_count_as_defined() {
    let p = pile();
    fn seg(pred: &[i32], truth: &[i32]) -> SegmentationReport {
        evaluate_segmentation(truth, pred).unwrap()
    }

    // Two equal instances merged: the merge has IoU exactly 0.5 with each and matches one.
    let merged: Vec<i32> = p.labels.iter().map(|&l| if l == 2 { 1 } else { l }).collect();
    let s = seg(&merged, &p.labels);
    assert_eq!((s.truth_instances, s.predicted_instances, s.true_positives), (20, 19, 19));
    assert_eq!((s.precision, s.recall), (Some(1.0), Some(19.0 / 20.0)));
    // Three merged: IoU 1/3 with each, none matches.
    let merged3: Vec<i32> = p.labels.iter().map(|&l| if l == 2 || l == 3 { 1 } else { l }).collect();
    let s = seg(&merged3, &p.labels);
    assert_eq!((s.predicted_instances, s.true_positives), (18, 17));
    assert_eq!((s.precision, s.recall), (Some(17.0 / 18.0), Some(17.0 / 20.0)));
    // Through `evaluate`, the pose pairs follow the segmentation: block 2 has no points.
    let labels = LabelledPoints { origin: p.origin, points: &[], predicted: &merged, truth: Some(&p.labels) };
    let r = run(&p.truth, &p.truth, Some(&labels));
    assert_eq!(r.pose.matching, Matching::Labels);
    assert_eq!(r.pose.matched, 19);
    assert_eq!((r.pose.correct.precision, r.pose.correct.recall), (Some(19.0 / 20.0), Some(19.0 / 20.0)));
    assert!(r.fit.is_none());

    // One instance split in halves (IoU 0.5 each): one half matches, the other is a false positive.
    let mut half = 0;
    let split: Vec<i32> = p
        .labels
        .iter()
        .map(|&l| {
            if l != 5 {
                return l;
            }
            half += 1;
            if half <= 4096 / SAMPLE_STRIDE / 2 { 5 } else { 1000 }
        })
        .collect();
    let s = seg(&split, &p.labels);
    assert_eq!((s.predicted_instances, s.true_positives), (21, 20));
    assert_eq!((s.precision, s.recall), (Some(20.0 / 21.0), Some(1.0)));
    assert!(s.matches.iter().any(|m| m.truth == 5 && m.iou == 0.5));

    // Block 7 keeps only 40 visible points: left out and counted; its prediction too.
    let mut seen = 0;
    let keep: Vec<bool> = p
        .labels
        .iter()
        .map(|&l| {
            if l != 7 {
                return true;
            }
            seen += 1;
            seen <= 40
        })
        .collect();
    let small: Vec<i32> = p.labels.iter().zip(&keep).map(|(&l, &k)| if k { l } else { -1 }).collect();
    let s = seg(&small, &small);
    assert_eq!((s.truth_instances, s.small_truth_instances, s.predicted_instances, s.predicted_on_small), (19, 1, 20, 1));
    assert_eq!((s.true_positives, s.precision, s.recall), (19, Some(1.0), Some(1.0)));
    // Not predicted at all: still left out of the recall.
    let unpredicted: Vec<i32> = small.iter().map(|&l| if l == 7 { -1 } else { l }).collect();
    let s = seg(&unpredicted, &small);
    assert_eq!((s.truth_instances, s.small_truth_instances, s.predicted_instances, s.predicted_on_small), (19, 1, 19, 0));
    assert_eq!((s.precision, s.recall), (Some(1.0), Some(1.0)));

    assert!(evaluate_segmentation(&p.labels, &p.labels[1..]).is_err());
}

#[test]
fn one_wrong_type_gives_type_accuracy_19_of_20() {
    let p = pile();
    let mut plan = p.truth.clone();
    let b = plan.blocks.iter_mut().find(|b| b.type_name == "TP4").unwrap();
    b.type_name = "TP8".into();
    let r = run(&p.truth, &plan, None);
    assert_eq!(r.pose.matched, 20);
    assert_eq!(r.pose.type_accuracy, Some(19.0 / 20.0));
    assert_eq!(r.pose.pairs.iter().filter(|p| !p.type_correct).count(), 1);
}

#[test]
fn a_missed_block_and_a_false_positive_lower_precision_and_recall() {
    let p = pile();
    let mut plan = p.truth.clone();
    plan.blocks.retain(|b| b.id != 3);
    let far = p.origin + DVec3::new(100.0, 100.0, 2.0);
    plan.blocks.push(Block::new(99, "TP4", far, DMat3::IDENTITY));
    let r = run(&p.truth, &plan, None);
    assert_eq!((r.pose.truth_blocks, r.pose.predicted_blocks, r.pose.matched), (20, 20, 19));
    assert_eq!((r.pose.correct.precision, r.pose.correct.recall), (Some(19.0 / 20.0), Some(19.0 / 20.0)));
    assert_eq!(r.pose.missed, vec![3]);
    assert_eq!(r.pose.unmatched_predicted, vec![99]);

    // A plan with a block far off has precision 0 and recall 0.
    let mut lone = Plan::new(p.origin, "");
    lone.blocks.push(Block::new(1, "DL5", far, DMat3::IDENTITY));
    let r = run(&p.truth, &lone, None);
    assert_eq!((r.pose.correct.precision, r.pose.correct.recall, r.pose.type_accuracy), (Some(0.0), Some(0.0), None));
}

#[test]
fn an_unknown_type_is_named() {
    let p = pile();
    let mut plan = p.truth.clone();
    plan.blocks[4].type_name = "TP99".into();
    let e = evaluate(&p.truth, &plan, catalog(), None, &EvalOptions::default()).unwrap_err().to_string();
    assert!(e.contains("TP99") && e.contains("block 5"), "{e}");
}

fn blockscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_blockscan"))
}

/// Writes a catalog of the three test types (meshes by absolute path) into `dir`.
fn write_small_catalog(dir: &Path) -> PathBuf {
    let meshes = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/blocks/meshes");
    let text = format!(
        "[[block]]\nname = \"TP4\"\nmesh = {:?}\nunits = \"m\"\nfamily = \"tetrapod\"\nsymmetry = \"tetrahedral\"\n\n\
         [[block]]\nname = \"TP8\"\nmesh = {:?}\nunits = \"m\"\nfamily = \"tetrapod\"\nsymmetry = \"tetrahedral\"\n\n\
         [[block]]\nname = \"DL5\"\nmesh = {:?}\nunits = \"m\"\nfamily = \"dolos\"\nsymmetry = \"d2\"\n",
        meshes.join("tetrapod_4t.ply").display().to_string(),
        meshes.join("tetrapod_8t.ply").display().to_string(),
        meshes.join("dolos_5t.ply").display().to_string(),
    );
    let path = dir.join("catalog.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_eval_command_reports_json_and_tables_and_names_unknown_types() {
    let p = pile();
    let dir = tempfile::tempdir().unwrap();
    write_small_catalog(dir.path());
    // The truth plan names its catalog relative to its own folder.
    let mut truth = p.truth.clone();
    truth.catalog = "catalog.toml".into();
    let truth_path = dir.path().join("truth.json");
    write_plan(&truth_path, &truth).unwrap();
    let mut plan = truth.clone();
    for b in &mut plan.blocks {
        b.position[0] += 0.03;
    }
    let plan_path = dir.path().join("plan.json");
    write_plan(&plan_path, &plan).unwrap();
    let mut cloud = Cloud::new(Sensor::Uav);
    cloud.points = p.points.clone();
    cloud.fields.push(Field { name: "instance".into(), values: FieldValues::Int(p.labels.clone()) });
    cloud.fields.push(Field { name: "truth_instance".into(), values: FieldValues::Int(p.labels.clone()) });
    cloud.recompute_bounds(p.origin);
    let labels_path = dir.path().join("labels.ply");
    write_ply(&labels_path, p.origin, &cloud).unwrap();

    let out = blockscan()
        .args(["eval", "--json", "--truth"])
        .arg(&truth_path)
        .arg("--plan")
        .arg(&plan_path)
        .arg("--labels")
        .arg(&labels_path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["format"], "blockscan-eval/1");
    assert_eq!(v["segmentation"]["precision"], 1.0);
    assert_eq!(v["segmentation"]["recall"], 1.0);
    assert_eq!(v["pose"]["matching"], "labels");
    let median = v["pose"]["translation_mm"]["median"].as_f64().unwrap();
    assert!(close(median, 30.0, 0.1), "{median}");
    assert_eq!(v["pose"]["strictly_correct"]["recall"], 1.0);
    assert_eq!(v["pose"]["type_accuracy"], 1.0);
    let rmse = v["fit"]["rmse_m"].as_f64().unwrap();
    assert!(rmse > 1e-3 && rmse <= 0.030 + 1e-5, "{rmse}");

    // Without labels, as a table.
    let out = blockscan().arg("eval").arg("--truth").arg(&truth_path).arg("--plan").arg(&plan_path).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = String::from_utf8_lossy(&out.stdout);
    for section in ["segmentation", "detection", "pose errors", "type", "fit", "nearest centre"] {
        assert!(table.contains(section), "{section} missing:\n{table}");
    }

    // A truth plan naming a type missing from the catalog.
    truth.blocks[2].type_name = "TP99".into();
    let bad = dir.path().join("bad.json");
    write_plan(&bad, &truth).unwrap();
    let out = blockscan().arg("eval").arg("--truth").arg(&bad).arg("--plan").arg(&plan_path).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("TP99") && err.contains("truth plan"), "{err}");
}
