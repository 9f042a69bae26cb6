//! A survey detected tile by tile: whole, in shares joined by `blockscan merge` (the
//! shares run one after the other through `scripts/slurm/detect_array.sh` as Slurm array
//! tasks would run them), and resumed from a journal cut short by a kill all give the
//! same plan; the tiled plan matches the untiled one within seed noise.

use blockscan::plan::{Plan, read_plan};
use std::path::{Path, PathBuf};
use std::process::Command;

fn blockscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_blockscan"))
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The sample's clouds with their truth segments (no network: quick), cut into tiles of
/// 7 m with 3 m of overlap: three tiles along the sample's 11 m.
const DETECT: [&str; 9] = ["assets/samples/sample_uav.ply", "assets/samples/sample_mbes.xyz", "--types", "TP4,TP8", "--segments-from", "instance", "--tile-size", "7", "--tile-overlap"];

fn detect(extra: &[&str], out: &Path) -> std::process::Output {
    let out = blockscan().current_dir(root()).arg("detect").args(DETECT).arg("3").args(extra).arg("--out").arg(out).output().expect("run blockscan");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out
}

fn same_plan(a: &Plan, b: &Plan) {
    assert_eq!(a.blocks.len(), b.blocks.len());
    for (x, y) in a.blocks.iter().zip(&b.blocks) {
        assert_eq!(x, y, "block {}", x.id);
    }
}

#[test]
fn shares_merged_and_a_resumed_run_give_the_whole_runs_plan() {
    let dir = tempfile::tempdir().expect("temp dir");
    let whole_path = dir.path().join("whole.json");
    let out = detect(&[], &whole_path);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("3 tiles (3 detected, 0 from the journal)"), "{text}");
    let whole = read_plan(&whole_path).expect("whole plan");
    assert!(whole.blocks.len() >= 25, "{} blocks", whole.blocks.len());

    // Two shares as Slurm array tasks 0 and 1 would run them, then the merge step.
    let shares = dir.path().join("shares");
    for k in 0..2 {
        let out = Command::new(root().join("scripts/slurm/detect_array.sh"))
            .current_dir(root())
            .env("BLOCKSCAN", env!("CARGO_BIN_EXE_blockscan"))
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "2")
            .arg(&shares)
            .args(&DETECT[..6])
            .arg("--")
            .args(&DETECT[6..])
            .arg("3")
            .output()
            .expect("run the array script");
        assert!(out.status.success(), "task {k}: {}", String::from_utf8_lossy(&out.stderr));
        // A share is a plan of its own tiles that any plan reader opens.
        assert!(read_plan(&shares.join(format!("share-{k}.json"))).is_ok());
    }
    let out = Command::new(root().join("scripts/slurm/detect_array.sh")).env("BLOCKSCAN", env!("CARGO_BIN_EXE_blockscan")).arg("--merge").arg(&shares).output().expect("run the merge step");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    same_plan(&whole, &read_plan(&shares.join("plan.json")).expect("merged plan"));

    // A share missing is an error naming its tiles; so is a share of other options.
    let merged = dir.path().join("m.json");
    let out = blockscan().arg("merge").arg(shares.join("share-0.json")).arg("--out").arg(&merged).output().expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("tiles are in none of the shares: 1"), "{}", String::from_utf8_lossy(&out.stderr));
    let other = dir.path().join("other.json");
    let mut share: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(shares.join("share-1.json")).expect("share 1")).expect("share JSON");
    share["tiles"]["header"]["fingerprint"] = serde_json::Value::from("0".repeat(64));
    std::fs::write(&other, share.to_string()).expect("write");
    let out = blockscan().arg("merge").arg(shares.join("share-0.json")).arg(&other).arg("--out").arg(&merged).output().expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("another survey or other options"), "{}", String::from_utf8_lossy(&out.stderr));

    // A kill after the first tile, while the second was being written: the journal holds
    // the header, one tile and half a line. --resume detects the rest.
    let journal = dir.path().join("whole.json.tiles.jsonl");
    let full = std::fs::read_to_string(&journal).expect("journal");
    let lines: Vec<&str> = full.lines().collect();
    assert_eq!(lines.len(), 4, "header + 3 tiles");
    let cut = format!("{}\n{}\n{}", lines[0], lines[1], &lines[2][..lines[2].len() / 2]);
    std::fs::write(&journal, cut).expect("cut the journal");
    let resumed_path = dir.path().join("whole.json");
    let out = detect(&["--resume"], &resumed_path);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("3 tiles (2 detected, 1 from the journal)"), "{text}");
    same_plan(&whole, &read_plan(&resumed_path).expect("resumed plan"));
    assert_eq!(std::fs::read_to_string(&journal).expect("journal").lines().count(), 4);
    // Labels need every tile detected here.
    let out = blockscan().current_dir(root()).arg("detect").args(DETECT).arg("3").args(["--resume", "--labels"]).arg(dir.path().join("l.ply")).arg("--out").arg(&resumed_path).output().expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("keeps no point labels"), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_tiled_plan_matches_the_untiled_one_within_seed_noise() {
    let dir = tempfile::tempdir().expect("temp dir");
    let tiled_path = dir.path().join("tiled.json");
    let labels_path = dir.path().join("labels.ply");
    detect(&["--labels", labels_path.to_str().expect("utf-8 path")], &tiled_path);
    let untiled_path: PathBuf = dir.path().join("untiled.json");
    let out = blockscan().current_dir(root()).arg("detect").args(&DETECT[..6]).args(["--tile-size", "0", "--out"]).arg(&untiled_path).output().expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // One tile keeps no journal.
    assert!(!dir.path().join("untiled.json.tiles.jsonl").exists());
    let (tiled, untiled) = (read_plan(&tiled_path).expect("tiled"), read_plan(&untiled_path).expect("untiled"));
    let matched = untiled.blocks.iter().filter(|u| tiled.blocks.iter().any(|t| t.type_name == u.type_name && (t.position_vec() - u.position_vec()).length() < 0.1)).count();
    assert!(tiled.blocks.len().abs_diff(untiled.blocks.len()) <= 2, "{} tiled, {} untiled", tiled.blocks.len(), untiled.blocks.len());
    assert!(matched + 2 >= untiled.blocks.len(), "{matched} of {} untiled blocks found tiled", untiled.blocks.len());
    // The labels name only the plan's blocks, and every block has points.
    let (cloud, _) = blockscan::cloud::read_cloud(&labels_path, None).expect("labels");
    let Some(blockscan::cloud::FieldValues::Int(ids)) = cloud.field("instance").map(|f| f.values.clone()) else { panic!("no instance field") };
    assert!(ids.iter().all(|&l| l == -1 || tiled.block(l as u32).is_some()));
    for b in &tiled.blocks {
        assert!(ids.contains(&(b.id as i32)), "block {} has no labelled points", b.id);
    }
}

#[test]
fn gnu_parallel_runs_the_shares_and_merges_them_into_the_whole_runs_plan() {
    if Command::new("parallel").arg("--version").output().is_err() {
        eprintln!("GNU parallel is not installed: scripts/parallel/detect_shares.sh not run");
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let whole_path = dir.path().join("whole.json");
    detect(&[], &whole_path);
    let shares = dir.path().join("shares");
    let out = Command::new(root().join("scripts/parallel/detect_shares.sh"))
        .current_dir(root())
        .env("BLOCKSCAN", env!("CARGO_BIN_EXE_blockscan"))
        .arg("2")
        .arg(&shares)
        .args(&DETECT[..2])
        .arg("--")
        .args(&DETECT[2..])
        .arg("3")
        .output()
        .expect("run the parallel script");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    same_plan(&read_plan(&whole_path).expect("whole plan"), &read_plan(&shares.join("plan.json")).expect("merged plan"));
}
