//! Plan JSON/CSV round trips at survey-size coordinates, atomic writes, bad plans.

use blockscan::plan::{read_plan, read_plan_csv, write_plan, write_plan_csv, Block, Plan, Status};
use glam::{DMat3, DQuat, DVec3};

fn sample_plan() -> Plan {
    let origin = DVec3::new(9_876_543.0, 3_912_480.0, 0.0);
    let mut plan = Plan::new(origin, "assets/blocks/catalog.toml");
    for i in 0..20u32 {
        let q = DQuat::from_euler(glam::EulerRot::ZYX, 0.3 * i as f64, 0.7 - 0.05 * i as f64, -1.1 + 0.11 * i as f64);
        let p = origin + DVec3::new(1.234_5 * i as f64, 20.0 - 0.987_6 * i as f64, -3.0 + 0.1 * i as f64);
        let mut b = Block::new(i + 1, if i % 3 == 0 { "TP8" } else { "TP4" }, p, DMat3::from_quat(q));
        b.fitness = 0.5 + 0.02 * i as f64;
        b.rmse = 0.01 + 0.001 * i as f64;
        b.points = 1000 + i as u64;
        b.status = [Status::Detected, Status::Edited, Status::Confirmed, Status::Added][i as usize % 4];
        b.scores.insert("TP4".into(), 0.7);
        b.scores.insert("TP8".into(), 0.6);
        plan.blocks.push(b);
    }
    plan
}

#[test]
fn json_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plan.json");
    let plan = sample_plan();
    write_plan(&path, &plan).unwrap();
    assert_eq!(read_plan(&path).unwrap(), plan);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\"format\": \"blockscan-plan/1\"") && text.contains("\"type\": \"TP8\""));
}

#[test]
fn json_matches_the_documented_shape_and_ignores_unknown_keys() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plan.json");
    std::fs::write(
        &path,
        r#"{"format": "blockscan-plan/1", "origin": [531250.0, 3912480.0, 0.0], "catalog": "c.toml", "made_by": "someone",
            "blocks": [{"id": 1, "type": "A1", "position": [531251.5, 3912481.25, -2.0],
                        "rotation": [[0,-1,0],[1,0,0],[0,0,1]], "fitness": 0.82, "rmse": 0.021, "points": 1834,
                        "status": "detected", "scores": {"A1": 0.82, "A2": 0.61}, "note": "extra"}]}"#,
    )
    .unwrap();
    let plan = read_plan(&path).unwrap();
    let b = &plan.blocks[0];
    assert_eq!((b.id, b.type_name.as_str(), b.points), (1, "A1", 1834));
    // rotation rows: world = R · model + position; model x axis maps to world y.
    let w = b.world_from_block(DVec3::X);
    assert!((w - DVec3::new(531251.5, 3912482.25, -2.0)).length() < 1e-9);
}

#[test]
fn csv_round_trip_keeps_a_tenth_of_a_millimetre() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plan.csv");
    let plan = sample_plan();
    write_plan_csv(&path, &plan).unwrap();
    let back = read_plan_csv(&path).unwrap();
    assert_eq!(back.blocks.len(), plan.blocks.len());
    for (a, b) in plan.blocks.iter().zip(&back.blocks) {
        assert_eq!((a.id, &a.type_name, a.points, a.status), (b.id, &b.type_name, b.points, b.status));
        assert!((a.position_vec() - b.position_vec()).abs().max_element() < 1e-4);
        let d = a.rotation_matrix().transpose() * b.rotation_matrix();
        let angle = ((d.x_axis.x + d.y_axis.y + d.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
        assert!(angle < 1e-6);
    }
    let header = std::fs::read_to_string(&path).unwrap();
    assert!(header.starts_with("id,type,x,y,z,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,fitness,rmse,points,status\n"));
}

#[test]
fn bad_plans_name_the_file_and_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.json");
    std::fs::write(&path, "{\"format\": \"blockscan-plan/1\", \"origin\": [0,0,0], \"blocks\": [ {\"id\": 1,").unwrap();
    let m = read_plan(&path).unwrap_err().to_string();
    assert!(m.contains("bad.json") && m.contains("line 1"), "{m}");
    std::fs::write(&path, r#"{"format":"blockscan-plan/1","origin":[0,0,0],"blocks":[{"id":1,"type":"A","position":[0,0,0],"rotation":[[2,0,0],[0,1,0],[0,0,1]]}]}"#).unwrap();
    let m = read_plan(&path).unwrap_err().to_string();
    assert!(m.contains("block 1") && m.contains("rotation"), "{m}");
    std::fs::write(&path, r#"{"format":"other/2","origin":[0,0,0],"blocks":[]}"#).unwrap();
    assert!(read_plan(&path).unwrap_err().to_string().contains("blockscan-plan/1"));
    let csv = dir.path().join("bad.csv");
    std::fs::write(&csv, "id,type,x,y,z,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,fitness,rmse,points,status\n1,A,0,0,x,1,0,0,0,0,0,0,0,0,0,detected\n").unwrap();
    let m = read_plan_csv(&csv).unwrap_err().to_string();
    assert!(m.contains("bad.csv") && m.contains("line 2") && m.contains("column 5"), "{m}");
}

#[test]
fn writes_are_atomic_and_leave_no_temporary_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plan.json");
    write_plan(&path, &sample_plan()).unwrap();
    write_plan(&path, &Plan::new(DVec3::ZERO, "")).unwrap();
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "{names:?}");
    // A write into a missing directory fails and names the file.
    let m = write_plan(&dir.path().join("nope/plan.json"), &sample_plan()).unwrap_err().to_string();
    assert!(m.contains("plan.json"), "{m}");
}
