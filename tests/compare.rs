//! `blockscan compare`: pairs of plans made from synthetic truth plans with known changes
//! (moved, sunk, turned, turned by a symmetry, removed, added, renumbered) must get every
//! status right; the files and the errors of the command.

use blockscan::catalog::Catalog;
use blockscan::change::{self, BlockChange, CHANGE_FORMAT, ChangeError, ChangeStatus, Thresholds};
use blockscan::plan::{Block, Plan, read_plan, write_plan};
use blockscan::synth::{SynthConfig, make_scene};
use glam::{DMat3, DVec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

const CATALOG: &str = "assets/blocks/catalog.toml";
const SAMPLE_TRUTH: &str = "assets/samples/sample_truth.json";

fn catalog() -> Catalog {
    Catalog::load(Path::new(CATALOG)).expect("shipped catalog")
}

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_blockscan"))
}

/// The block's centre in the world: the mesh centroid carried by the pose.
fn centre_of(b: &Block, catalog: &Catalog) -> DVec3 {
    b.world_from_block(catalog.get(&b.type_name).expect("type").mesh.centroid())
}

/// `b` with the rotation `new_world_from_block`, turned about its own centre (the centre
/// stays where it is).
fn turned_about_centre(b: &Block, catalog: &Catalog, new_world_from_block: DMat3) -> Block {
    let centre_in_block = catalog.get(&b.type_name).expect("type").mesh.centroid();
    let centre = b.world_from_block(centre_in_block);
    let mut c = b.clone();
    c.set_rotation(new_world_from_block);
    c.position = (centre - new_world_from_block * centre_in_block).to_array();
    c
}

fn shifted(b: &Block, by: DVec3) -> Block {
    let mut c = b.clone();
    c.position = (b.position_vec() + by).to_array();
    c
}

/// What the test expects of one before block: its status and its after id.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Expected {
    status: ChangeStatus,
    after: Option<u32>,
}

/// The after plan of known changes to `before`, with what compare must say of each before
/// block and the after ids of the added blocks. Nine kinds of change in turn by position in
/// the plan; everything kept gets a little measurement noise (2 mm, 0.5°); the after plan
/// lists its blocks in another order under new ids.
fn known_changes(before: &Plan, catalog: &Catalog) -> (Plan, HashMap<u32, ChangeStatus>, Vec<Block>) {
    let mut kept: Vec<(u32, Block)> = Vec::new();
    let mut expected = HashMap::new();
    for (k, b) in before.blocks.iter().enumerate() {
        let t = catalog.get(&b.type_name).expect("type");
        let r = b.rotation_matrix();
        let (after, status) = match k % 9 {
            // Moved 0.18 m, mostly sideways.
            0 => (Some(shifted(b, DVec3::new(0.15, -0.10, 0.03))), ChangeStatus::Moved),
            // Sunk 0.20 m with a 3 cm slide.
            1 => (Some(shifted(b, DVec3::new(0.03, 0.0, -0.20))), ChangeStatus::Sunk),
            // Turned 6° about an oblique axis through its centre.
            2 => {
                let turn = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 6f64.to_radians());
                (Some(turned_about_centre(b, catalog, turn * r)), ChangeStatus::Rotated)
            }
            // Turned by one of its type's symmetries (a different one each time): the same block.
            3 => {
                assert!(t.symmetry.order() > 1, "{} has no symmetry to turn it by", t.name);
                let g = t.symmetry.rotations[1 + (k / 9) % (t.symmetry.order() - 1)];
                (Some(turned_about_centre(b, catalog, r * g)), ChangeStatus::Unchanged)
            }
            4 => (None, ChangeStatus::Missing),
            // Moved 0.3 m and turned 20°: moved.
            5 => {
                let turn = DMat3::from_axis_angle(DVec3::Z, 20f64.to_radians());
                (Some(shifted(&turned_about_centre(b, catalog, turn * r), DVec3::new(-0.3, 0.0, 0.0))), ChangeStatus::Moved)
            }
            // Went down 0.12 m but slid 0.2 m: moved, not sunk.
            6 => (Some(shifted(b, DVec3::new(0.0, 0.2, -0.12))), ChangeStatus::Moved),
            // Went down 6 cm: moved (not enough to be sunk).
            7 => (Some(shifted(b, DVec3::new(0.0, 0.0, -0.06))), ChangeStatus::Moved),
            _ => (Some(b.clone()), ChangeStatus::Unchanged),
        };
        expected.insert(b.id, status);
        if let Some(a) = after {
            // Measurement noise on every kept block: 2 mm and 0.5°.
            let noise_turn = DMat3::from_axis_angle(DVec3::new(0.3, -1.0, 0.2).normalize(), 0.5f64.to_radians());
            let a = turned_about_centre(&a, catalog, noise_turn * a.rotation_matrix());
            let a = shifted(&a, DVec3::new(0.002, -0.001, 0.001));
            kept.push((b.id, a));
        }
    }
    // Added: copies of three blocks laid 5 m above the layer, where no block was.
    let added: Vec<Block> = [2usize, 11, 20]
        .iter()
        .filter_map(|&k| before.blocks.get(k))
        .map(|b| shifted(b, DVec3::new(0.5, 0.5, 5.0)))
        .collect();
    // The after plan: another order, other ids.
    let mut after = Plan::new(DVec3::from_array(before.origin), before.catalog.clone());
    let mut order: Vec<Block> = kept.iter().map(|(_, b)| b.clone()).chain(added.iter().cloned()).collect();
    order.reverse();
    let third = order.len() / 3;
    order.rotate_left(third);
    for (k, b) in order.iter_mut().enumerate() {
        b.id = 700 + 3 * k as u32;
    }
    after.blocks = order;
    (after, expected, added)
}

/// Checks every row of `change` against the known changes: statuses, the before → after
/// pairing (found again by pose), and the new blocks.
fn assert_all_right(before: &Plan, after: &Plan, change: &change::Change, expected: &HashMap<u32, ChangeStatus>, added: &[Block], catalog: &Catalog) {
    // The after id of each kept before block: every known change keeps a block's centre
    // within 0.35 m and blocks are more than 1.2 m apart, so the one after centre within
    // 0.45 m is the block itself.
    let after_of = |b: &Block| -> Option<u32> {
        let c = centre_of(b, catalog);
        after.blocks.iter().map(|a| (a.id, centre_of(a, catalog).distance(c))).filter(|(_, d)| *d < 0.45).map(|(id, _)| id).next()
    };
    let rows: HashMap<u32, &BlockChange> = change.blocks.iter().filter_map(|r| r.before.map(|id| (id, r))).collect();
    let mut wrong = Vec::new();
    for b in &before.blocks {
        let want = Expected {
            status: expected[&b.id],
            after: if expected[&b.id] == ChangeStatus::Missing { None } else { after_of(b) },
        };
        let row = rows.get(&b.id).expect("a row for every before block");
        let got = Expected { status: row.status, after: row.after };
        if got != want {
            wrong.push(format!("block {} ({}): expected {want:?}, got {got:?} ({row:?})", b.id, b.type_name));
        }
    }
    assert!(wrong.is_empty(), "{} of {} wrong:\n{}", wrong.len(), before.blocks.len(), wrong.join("\n"));
    let new_rows: Vec<&BlockChange> = change.blocks.iter().filter(|r| r.status == ChangeStatus::New).collect();
    assert_eq!(new_rows.len(), added.len(), "new blocks: {new_rows:?}");
    for r in &new_rows {
        assert!(r.before.is_none() && r.displacement_m.is_none() && r.rotation_deg.is_none());
        let a = after.blocks.iter().find(|a| Some(a.id) == r.after).expect("new block in the after plan");
        assert!(added.iter().any(|x| x.position == a.position), "block {} is not one of the added", a.id);
    }
    // Every block of each plan exactly once.
    assert_eq!(change.blocks.len(), before.blocks.len() + added.len());
    let mut after_ids: Vec<u32> = change.blocks.iter().filter_map(|r| r.after).collect();
    after_ids.sort_unstable();
    let mut want_ids: Vec<u32> = after.blocks.iter().map(|b| b.id).collect();
    want_ids.sort_unstable();
    assert_eq!(after_ids, want_ids);
    // The summary counts the rows.
    for s in ChangeStatus::ALL {
        assert_eq!(change.summary.count(s), change.blocks.iter().filter(|r| r.status == s).count(), "{s:?}");
    }
}

#[test]
fn every_status_right_on_the_sample_truth() {
    let cat = catalog();
    let before = read_plan(Path::new(SAMPLE_TRUTH)).expect("sample truth");
    let (after, expected, added) = known_changes(&before, &cat);
    let change = change::compare(&before, &after, &cat, &Thresholds::default()).expect("compare");
    assert_all_right(&before, &after, &change, &expected, &added, &cat);
    // The figures of a known change.
    let sunk = change.blocks.iter().find(|r| r.before == Some(before.blocks[1].id)).expect("row");
    assert_eq!(sunk.status, ChangeStatus::Sunk);
    let settlement = sunk.settlement_m.expect("settlement");
    assert!((settlement - 0.199).abs() < 0.003, "settlement {settlement}");
    let symmetric = change.blocks.iter().find(|r| r.before == Some(before.blocks[3].id)).expect("row");
    let rot = symmetric.rotation_deg.expect("rotation");
    assert!(rot < 1.0, "a turn by a symmetry (plus 0.5° noise) measured {rot}°");
    let turned = change.blocks.iter().find(|r| r.before == Some(before.blocks[2].id)).expect("row");
    let rot = turned.rotation_deg.expect("rotation");
    assert!((rot - 6.0).abs() < 0.6, "a 6° turn (plus 0.5° noise) measured {rot}°");
}

#[test]
fn every_status_right_on_a_fresh_synthetic_pile() {
    let cat = catalog();
    let config = SynthConfig { blocks: 60, ..SynthConfig::default() };
    let scene = make_scene(&cat, &config, 9101).expect("scene");
    let before = scene.truth_plan(&cat, CATALOG, DVec3::new(30_000.0, -120_000.0, 0.0));
    assert!(before.blocks.len() >= 50, "only {} blocks stayed", before.blocks.len());
    let (after, expected, added) = known_changes(&before, &cat);
    let change = change::compare(&before, &after, &cat, &Thresholds::default()).expect("compare");
    assert_all_right(&before, &after, &change, &expected, &added, &cat);
}

#[test]
fn identical_and_renumbered_plans_are_unchanged() {
    let cat = catalog();
    let before = read_plan(Path::new(SAMPLE_TRUTH)).expect("sample truth");
    let mut after = before.clone();
    after.blocks.reverse();
    for (k, b) in after.blocks.iter_mut().enumerate() {
        b.id = 1000 + k as u32;
    }
    let change = change::compare(&before, &after, &cat, &Thresholds::default()).expect("compare");
    assert_eq!(change.summary.unchanged, before.blocks.len());
    for r in &change.blocks {
        let b = before.block(r.before.expect("matched")).expect("before block");
        let a = after.block(r.after.expect("matched")).expect("after block");
        assert_eq!(a.position, b.position);
        assert_eq!(r.displacement_m, Some(0.0));
        assert_eq!(r.rotation_deg, Some(0.0));
    }
}

#[test]
fn thresholds_are_options() {
    let cat = catalog();
    let before = read_plan(Path::new(SAMPLE_TRUTH)).expect("sample truth");
    let mut after = before.clone();
    after.blocks[0] = shifted(&after.blocks[0], DVec3::new(0.0, 0.0, -0.20));
    let strict = change::compare(&before, &after, &cat, &Thresholds::default()).expect("compare");
    assert_eq!(strict.blocks[0].status, ChangeStatus::Sunk);
    let lenient = Thresholds { sunk_m: 0.3, moved_m: 0.25, ..Thresholds::default() };
    let change = change::compare(&before, &after, &cat, &lenient).expect("compare");
    assert_eq!(change.blocks[0].status, ChangeStatus::Unchanged);
    assert_eq!(change.thresholds, lenient);
    let bad = Thresholds { rotated_deg: f64::NAN, ..Thresholds::default() };
    assert!(matches!(change::compare(&before, &after, &cat, &bad), Err(ChangeError::Thresholds(_))));
}

#[test]
fn a_type_change_within_a_family_is_reported_other_families_are_missing_and_new() {
    let cat = catalog();
    let before = read_plan(Path::new(SAMPLE_TRUTH)).expect("sample truth");
    let mut after = before.clone();
    let tp4 = after.blocks.iter().position(|b| b.type_name == "TP4").expect("a TP4");
    let tp8 = after.blocks.iter().position(|b| b.type_name == "TP8").expect("a TP8");
    after.blocks[tp4].type_name = "TP8".into();
    after.blocks[tp8].type_name = "DL5".into();
    let change = change::compare(&before, &after, &cat, &Thresholds::default()).expect("compare");
    let id4 = before.blocks[tp4].id;
    let id8 = before.blocks[tp8].id;
    let retyped = change.blocks.iter().find(|r| r.before == Some(id4)).expect("row");
    assert_eq!((retyped.after, retyped.type_name.as_str(), retyped.type_after.as_deref()), (Some(id4), "TP4", Some("TP8")));
    assert_eq!(retyped.status, ChangeStatus::Unchanged, "{retyped:?}");
    assert_eq!(change.summary.type_changed, 1);
    let gone = change.blocks.iter().find(|r| r.before == Some(id8)).expect("row");
    assert_eq!((gone.status, gone.after), (ChangeStatus::Missing, None));
    let dolos = change.blocks.iter().find(|r| r.status == ChangeStatus::New).expect("a new row");
    assert_eq!((dolos.after, dolos.type_name.as_str()), (Some(id8), "DL5"));
    assert_eq!(change.summary.unchanged, before.blocks.len() - 1);
}

#[test]
fn a_type_not_in_the_catalog_is_an_error_naming_it() {
    let cat = catalog();
    let before = read_plan(Path::new(SAMPLE_TRUTH)).expect("sample truth");
    let mut after = before.clone();
    after.blocks[4].type_name = "XB9".into();
    let id = after.blocks[4].id;
    let err = change::compare(&before, &after, &cat, &Thresholds::default()).expect_err("unknown type");
    let text = err.to_string();
    assert!(matches!(err, ChangeError::UnknownType { plan: "after", .. }), "{text}");
    assert!(text.contains("XB9") && text.contains(&format!("block {id}")), "{text}");
}

#[test]
fn the_command_writes_json_and_csv() {
    let cat = catalog();
    let dir = tempfile::tempdir().expect("tmp");
    let before = read_plan(Path::new(SAMPLE_TRUTH)).expect("sample truth");
    let (after, _, added) = known_changes(&before, &cat);
    let after_file = dir.path().join("after.json");
    write_plan(&after_file, &after).expect("write after");
    let out = dir.path().join("change.json");
    let csv = dir.path().join("change.csv");
    // No --catalog: the before plan's own (relative to its folder).
    let run = Command::new(bin())
        .args(["compare", SAMPLE_TRUTH])
        .arg(&after_file)
        .arg("--out")
        .arg(&out)
        .arg("--csv")
        .arg(&csv)
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("| sunk |") && stdout.contains("| new | 3 |"), "{stdout}");

    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("json")).expect("valid JSON");
    assert_eq!(json["format"], CHANGE_FORMAT);
    assert_eq!(json["thresholds"]["moved_m"], 0.05);
    assert_eq!(json["thresholds"]["sunk_m"], 0.10);
    assert_eq!(json["thresholds"]["rotated_deg"], 3.0);
    assert_eq!(json["summary"]["new"], added.len());
    let blocks = json["blocks"].as_array().expect("blocks");
    assert_eq!(blocks.len(), before.blocks.len() + added.len());
    let mut keys: Vec<&str> = blocks[0].as_object().expect("object").keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(keys, ["after", "before", "displacement_m", "rotation_deg", "settlement_m", "status", "type"]);
    // The keys in the order in the file itself.
    let text = std::fs::read_to_string(&out).expect("json");
    let first = &text[text.find("\"blocks\"").expect("blocks key")..];
    let first = &first[..first.find('}').expect("end of the first block")];
    let at = |k: &str| first.find(&format!("\"{k}\"")).unwrap_or(usize::MAX);
    let order = ["before", "after", "type", "status", "displacement_m", "settlement_m", "rotation_deg"].map(at);
    assert!(order.windows(2).all(|w| w[0] < w[1]) && order[6] < usize::MAX, "{first}");
    let missing = blocks.iter().find(|b| b["status"] == "missing").expect("a missing row");
    assert!(missing["after"].is_null() && missing["displacement_m"].is_null());
    let read_back = change::read_change(&out).expect("read back");
    assert_eq!(read_back.blocks.len(), blocks.len());

    let text = std::fs::read_to_string(&csv).expect("csv");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("before,after,type,status,displacement_m,settlement_m,rotation_deg,type_after"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), blocks.len());
    for (row, b) in rows.iter().zip(blocks) {
        assert_eq!(row.len(), 8);
        assert_eq!(row[3], b["status"].as_str().expect("status"));
        assert_eq!(row[0], b["before"].as_u64().map(|v| v.to_string()).unwrap_or_default());
    }
    // No temporary files left beside the outputs.
    let names: Vec<String> = std::fs::read_dir(dir.path()).expect("dir").filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

#[test]
fn a_bad_plan_file_is_an_error_naming_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("change.json");
    let compare = |before: &Path, after: &Path| {
        let run = Command::new(bin())
            .arg("compare")
            .arg(before)
            .arg(after)
            .args(["--catalog", CATALOG, "--out"])
            .arg(&out)
            .output()
            .expect("run");
        (run.status.success(), String::from_utf8_lossy(&run.stderr).into_owned())
    };
    let truth = Path::new(SAMPLE_TRUTH);

    let absent = dir.path().join("no_such_plan.json");
    let (ok, err) = compare(&absent, truth);
    assert!(!ok, "a missing file must fail");
    assert!(err.contains("no_such_plan.json") && err.contains("before"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    let corrupt = dir.path().join("corrupt.json");
    std::fs::write(&corrupt, "{\"format\": \"blockscan-plan/1\", \"blocks\": [{\"id\": 1,").expect("write");
    let (ok, err) = compare(truth, &corrupt);
    assert!(!ok, "a corrupt file must fail");
    assert!(err.contains("corrupt.json") && err.contains("line"), "{err}");

    let other = dir.path().join("other.json");
    std::fs::write(&other, "{\"format\": \"something-else/2\", \"origin\": [0, 0, 0], \"blocks\": []}").expect("write");
    let (ok, err) = compare(truth, &other);
    assert!(!ok && err.contains("other.json") && err.contains("format"), "{err}");

    let (ok, err) = {
        let run = Command::new(bin())
            .args(["compare", SAMPLE_TRUTH, SAMPLE_TRUTH, "--catalog", CATALOG, "--moved-m=-1", "--out"])
            .arg(&out)
            .output()
            .expect("run");
        (run.status.success(), String::from_utf8_lossy(&run.stderr).into_owned())
    };
    assert!(!ok && err.contains("moved_m"), "{err}");
    assert!(!out.exists(), "no change file after an error");
}
