//! The `blockscan` binary end to end: `info --json`, `convert`, and errors on bad files.

use std::path::Path;
use std::process::Command;

fn blockscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_blockscan"))
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn info_json_reports_count_bounds_fields_and_density_for_files_of_other_tools() {
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("tests/fixtures/expected.json")).unwrap()).unwrap();
    let files: Vec<&str> = expected["files"].as_array().unwrap().iter().map(|f| f["path"].as_str().unwrap()).collect();
    let out = blockscan().current_dir(root()).arg("info").arg("--json").args(&files).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let got = got["files"].as_array().unwrap();
    assert_eq!(got.len(), files.len());
    for (g, e) in got.iter().zip(expected["files"].as_array().unwrap()) {
        assert_eq!(g["path"], e["path"]);
        assert_eq!(g["format"], e["format"]);
        assert_eq!(g["points"], e["points"]);
        for k in 0..3 {
            for corner in ["min", "max"] {
                let (a, b) = (g[corner][k].as_f64().unwrap(), e[corner][k].as_f64().unwrap());
                assert!((a - b).abs() < 5e-4, "{} {corner}[{k}]: {a} vs {b}", e["path"]);
            }
        }
        let fields: Vec<&str> = g["fields"].as_array().unwrap().iter().map(|f| f.as_str().unwrap()).collect();
        assert_eq!(&fields[..3], ["x", "y", "z"]);
        assert!(g["density_per_m2"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn convert_merges_tagged_inputs_into_las_and_ply_in_survey_coordinates() {
    let dir = tempfile::tempdir().unwrap();
    let las = dir.path().join("merged.laz");
    let out = blockscan()
        .current_dir(root())
        .args(["convert", "uav:tests/fixtures/laspy_v12.las", "mbes:tests/fixtures/numpy_semicolon.txt", "--out"])
        .arg(&las)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("2000 points, sensor uav (given)") && err.contains("800 points, sensor mbes (given)"), "{err}");
    let ply = dir.path().join("merged.ply");
    let out = blockscan().arg("convert").arg(&las).arg("--out").arg(&ply).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = blockscan().arg("info").arg("--json").arg(&ply).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = &v["files"][0];
    assert_eq!(f["points"], 2800);
    assert!((f["min"][0].as_f64().unwrap() - 531250.04).abs() < 1e-3);
    assert!((f["max"][1].as_f64().unwrap() - 3912559.835_f64.max(3912559.821)).abs() < 1e-3);
    let fields = f["fields"].to_string();
    assert!(fields.contains("\"sensor\"") && fields.contains("\"intensity\""), "{fields}");
}

#[test]
fn a_bad_file_gives_a_clear_error_and_a_failing_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken_survey.csv");
    std::fs::write(&bad, "x,y,z\n1,2,3\n1,2,three\n").unwrap();
    let out = blockscan().arg("info").arg(&bad).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("broken_survey.csv") && err.contains("line 3, column 3") && !err.contains("panicked"), "{err}");
}

#[test]
fn detect_without_types_screens_the_catalog_on_the_largest_segments() {
    let dir = tempfile::tempdir().expect("tmp");
    let plan_path = dir.path().join("plan.json");
    let out = blockscan()
        .current_dir(root())
        .args(["detect", "assets/samples/sample_uav.ply", "assets/samples/sample_mbes.xyz", "--out"])
        .arg(&plan_path)
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The sample holds TP4 and TP8 only; the catalog has seven types. Screening keeps the
    // tetrapod sizes from one below the smallest voted (a stray vote for a larger size keeps
    // that too), leaves out the Dolos family and says so.
    assert!(stdout.contains("types screened on the") && stdout.contains("TP4, TP8") && stdout.contains("left out:") && stdout.contains("DL5, DL10"), "{stdout}");
    let plan = blockscan::plan::read_plan(&plan_path).expect("plan");
    assert!(plan.blocks.len() >= 25, "{} blocks", plan.blocks.len());
    assert!(plan.blocks.iter().all(|b| b.type_name == "TP4" || b.type_name == "TP8"));
    // Screening is for when no types are named: both at once is refused.
    let out = blockscan()
        .current_dir(root())
        .args(["detect", "assets/samples/sample_uav.ply", "--types", "TP4", "--all-types", "--out"])
        .arg(&plan_path)
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--all-types"));
}

#[test]
fn detect_takes_segments_from_a_field_of_the_inputs() {
    let dir = tempfile::tempdir().expect("tmp");
    let plan_path = dir.path().join("plan.json");
    // The sample carries its truth labels (`instance`): pose and refinement on them find
    // every block.
    let out = blockscan()
        .current_dir(root())
        .args(["detect", "assets/samples/sample_uav.ply", "assets/samples/sample_mbes.xyz", "--types", "TP4,TP8", "--segments-from", "instance", "--out"])
        .arg(&plan_path)
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan = blockscan::plan::read_plan(&plan_path).expect("plan");
    let truth = blockscan::plan::read_plan(&root().join("assets/samples/sample_truth.json")).expect("truth");
    assert!(plan.blocks.len() >= truth.blocks.len() - 1 && plan.blocks.len() <= truth.blocks.len(), "{} blocks of {}", plan.blocks.len(), truth.blocks.len());
    // A field the inputs lack is an error naming the file and the fields it has.
    let out = blockscan()
        .current_dir(root())
        .args(["detect", "assets/samples/sample_uav.ply", "--types", "TP4,TP8", "--segments-from", "segment_id", "--out"])
        .arg(&plan_path)
        .output()
        .expect("run");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("sample_uav.ply") && stderr.contains("\"segment_id\"") && stderr.contains("instance"), "{stderr}");
    // It replaces the network: asking for both is refused.
    let out = blockscan().current_dir(root()).args(["detect", "assets/samples/sample_uav.ply", "--segments-from", "instance", "--classical", "--out"]).arg(&plan_path).output().expect("run");
    assert!(!out.status.success());
}

/// Every point of a labels cloud written by `detect --labels` is −1 or a block of the plan.
fn assert_labels_name_blocks(labels: &blockscan::cloud::Cloud, plan: &blockscan::plan::Plan) {
    let inst = labels.field("instance").expect("instance field");
    for i in 0..labels.len() {
        let id = inst.values.get_f64(i).unwrap_or(-2.0) as i64;
        assert!(id == -1 || plan.block(id as u32).is_some(), "label {id} has no block");
    }
}

/// `--runs 2`: pose and refinement twice with different seeds, the blocks merged; as many
/// blocks as one run finds, every label naming a plan block, the same plan every time.
#[test]
fn detect_merges_seeded_runs() {
    let dir = tempfile::tempdir().expect("tmp");
    let run = |name: &str| {
        let plan_path = dir.path().join(name);
        let labels_path = dir.path().join(format!("{name}.ply"));
        let out = blockscan()
            .current_dir(root())
            .args(["detect", "assets/samples/sample_uav.ply", "assets/samples/sample_mbes.xyz", "--types", "TP4,TP8", "--segments-from", "instance", "--runs", "2", "--out"])
            .arg(&plan_path)
            .arg("--labels")
            .arg(&labels_path)
            .output()
            .expect("run");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let plan = blockscan::plan::read_plan(&plan_path).expect("plan");
        let (labels, _) = blockscan::cloud::read_cloud(&labels_path, None).expect("labels");
        assert_labels_name_blocks(&labels, &plan);
        plan
    };
    let plan = run("a.json");
    let truth = blockscan::plan::read_plan(&root().join("assets/samples/sample_truth.json")).expect("truth");
    assert!(plan.blocks.len() >= truth.blocks.len() - 1 && plan.blocks.len() <= truth.blocks.len(), "{} blocks of {}", plan.blocks.len(), truth.blocks.len());
    let again = run("b.json");
    let poses = |p: &blockscan::plan::Plan| p.blocks.iter().map(|b| (b.type_name.clone(), b.position)).collect::<Vec<_>>();
    assert_eq!(poses(&plan), poses(&again));
    // Zero runs is refused.
    let out = blockscan().current_dir(root()).args(["detect", "assets/samples/sample_uav.ply", "--runs", "0", "--out"]).arg(dir.path().join("c.json")).output().expect("run");
    assert!(!out.status.success());
}

#[test]
fn detect_runs_the_whole_job_on_the_sample() {
    let dir = tempfile::tempdir().expect("tmp");
    let plan_path = dir.path().join("plan.json");
    let labels_path = dir.path().join("labels.ply");
    let out = blockscan()
        .current_dir(root())
        .args(["detect", "assets/samples/sample_uav.ply", "assets/samples/sample_mbes.xyz", "--classical", "--types", "TP4,TP8", "--out"])
        .arg(&plan_path)
        .arg("--labels")
        .arg(&labels_path)
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| TP4 |") && stdout.contains("time: read"), "{stdout}");
    let plan = blockscan::plan::read_plan(&plan_path).expect("plan");
    plan.validate().expect("valid plan");
    assert!(!plan.blocks.is_empty());
    assert!(plan.blocks.iter().all(|b| b.fitness >= blockscan::pipeline::MIN_FITNESS && !b.scores.is_empty()));
    let (labels, origin) = blockscan::cloud::read_cloud(&labels_path, None).expect("labels");
    let (uav, _) = blockscan::cloud::read_cloud(&root().join("assets/samples/sample_uav.ply"), None).expect("uav");
    let (mbes, _) = blockscan::cloud::read_cloud(&root().join("assets/samples/sample_mbes.xyz"), Some(origin)).expect("mbes");
    assert_eq!(labels.len(), uav.len() + mbes.len());
    assert_labels_name_blocks(&labels, &plan);
    // The soundings were smoothed for detection, and the labelled cloud holds them as read.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("smoothing:") && stderr.contains("--no-smoothing"), "{stderr}");
    let off = labels.points[uav.len()..].iter().zip(&mbes.points).map(|(a, b)| a.distance(*b)).fold(0.0f32, f32::max);
    assert!(off < 1e-3, "a labelled sounding lies {off} m from where it was read");
    // A model folder that does not exist is an error naming it.
    let out = blockscan()
        .current_dir(root())
        .args(["detect", "assets/samples/sample_uav.ply", "--model", "/nonexistent/model", "--out"])
        .arg(&plan_path)
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/model"));
}

/// Blocks matched at IoU 0.5 by `segment` with `--clustering`, from its report, and the
/// labelled cloud it wrote.
#[cfg(feature = "learn")]
fn matched_by(clustering: &str) -> (usize, Vec<u8>) {
    let dir = tempfile::tempdir().expect("tmp");
    let labels = dir.path().join("labels.ply");
    let out = blockscan()
        .current_dir(root())
        .args(["segment", "assets/samples/sample_uav.ply", "--clustering", clustering, "--out"])
        .arg(&labels)
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().find(|l| l.starts_with("segmentation at IoU 0.5")).unwrap_or_else(|| panic!("no report: {stdout}"));
    let (_, rest) = line.split_once('(').unwrap_or_else(|| panic!("{line}"));
    let matched = rest.split_whitespace().next().and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{line}"));
    (matched, std::fs::read(&labels).expect("labels written"))
}

#[cfg(feature = "learn")]
#[test]
fn segment_forms_instances_the_way_asked() {
    // Density peaks of the votes and regions merged by their mean votes are two ways of
    // forming instances: each finds blocks of the sample (a third of its 30 at least), they
    // label the points differently, and each is deterministic.
    let ((offset, offset_labels), (regions, region_labels)) = (matched_by("offset"), matched_by("regions"));
    assert!(offset >= 10 && regions >= 10, "regions {regions}, offset {offset}");
    assert_ne!(offset_labels, region_labels, "--clustering made no difference");
    assert_eq!(matched_by("regions"), (regions, region_labels), "deterministic");
}
