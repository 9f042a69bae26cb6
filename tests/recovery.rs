//! Crash and recovery as users meet them: the real window killed (SIGKILL) in the middle of a
//! series of edits under Xvfb and restarted, a corrupt autosave or session file, and an export
//! killed while it writes. Needs `xvfb-run` (CI installs it); without it the window test fails
//! and says so.
#![cfg(all(feature = "gui", unix))]

use blockscan::app::state::SessionFile;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_blockscan")
}

fn private_dir(path: &Path) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    std::fs::create_dir_all(path).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o700)).unwrap();
    path.to_path_buf()
}

/// Waits until `ready` holds, up to `limit`; false when it never did.
fn wait_for(limit: Duration, mut ready: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if ready() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

fn kill(pid: u32) {
    let _ = Command::new("kill").args(["-KILL", &pid.to_string()]).status();
}

fn wait_child(child: &mut Child, limit: Duration) {
    if !wait_for(limit, || child.try_wait().ok().flatten().is_some()) {
        let _ = child.kill();
        let _ = child.wait();
    }
}

fn report(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_killed_window_is_recovered_up_to_the_last_autosave() {
    assert!(
        Command::new("xvfb-run").arg("--help").output().is_ok(),
        "xvfb-run is not installed: this test opens a real window (apt install xvfb mesa-vulkan-drivers)"
    );
    let dir = tempfile::tempdir().unwrap();
    let state = private_dir(&dir.path().join("state"));
    let runtime = private_dir(&dir.path().join("xdg"));
    let autosave = state.join("autosave.json");
    // A series of edits on the bundled sample (30 tetrapods, its truth plan opened as the blocks).
    let script = dir.path().join("edits.json");
    std::fs::write(
        &script,
        r#"[{"action": "move", "id": 3, "by": [0.25, 0.0, 0.0]},
            {"action": "delete", "id": 7},
            {"action": "mark", "status": "confirmed", "id": 4},
            {"action": "rotate", "axis": "z", "deg": 15.0, "id": 9}]"#,
    )
    .unwrap();
    let done = dir.path().join("edits_done.json");
    let pid_file = dir.path().join("pid");
    // The app runs in the background of a shell under xvfb-run, which writes its pid, so the
    // test can kill the app itself (not the wrapper). Without --exit-when-done the window stays
    // open after the script, as a user's would.
    let mut wrapper = Command::new("timeout")
        .arg("180")
        .args(["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", "sh", "-c", r#""$0" "$@" & echo $! > "$PID_FILE"; wait"#])
        .arg(bin())
        .args(["gui", "--script"])
        .arg(&script)
        .arg("--report")
        .arg(&done)
        .env("PID_FILE", &pid_file)
        .env("XDG_RUNTIME_DIR", &runtime)
        .env("BLOCKSCAN_STATE_DIR", &state)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run xvfb-run");
    // The script is done when its report is written; the autosave follows the last edit batch.
    let edited = wait_for(Duration::from_secs(150), || done.is_file());
    let saved = wait_for(Duration::from_secs(20), || SessionFile::read(&autosave).is_ok_and(|f| f.history.undo.len() == 4));
    let pid: Option<u32> = std::fs::read_to_string(&pid_file).ok().and_then(|s| s.trim().parse().ok());
    if let Some(pid) = pid {
        kill(pid);
    }
    wait_child(&mut wrapper, Duration::from_secs(20));
    let stderr = wrapper.stderr.take().map(|mut e| {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut e, &mut s);
        s
    });
    assert!(edited && saved && pid.is_some(), "the window did not finish its edits and autosave: {stderr:?}");
    assert!(autosave.is_file(), "a killed app leaves its autosave behind");

    // Restart (offscreen, the same UI code): the autosave is offered; recover it and export.
    let recovered = dir.path().join("recovered.json");
    let restart = dir.path().join("restart.json");
    std::fs::write(&restart, r#"[{"action": "click", "label": "Recover"}]"#).unwrap();
    let restart_report = dir.path().join("restart_report.json");
    let out = Command::new(bin())
        .args(["gui", "--headless", "--autosave"])
        .arg(&autosave)
        .arg("--script")
        .arg(&restart)
        .arg("--export")
        .arg(&recovered)
        .arg("--report")
        .arg(&restart_report)
        .env("XDG_RUNTIME_DIR", &runtime)
        .output()
        .unwrap();
    assert!(out.status.success(), "restart failed: {}", String::from_utf8_lossy(&out.stderr));
    let r = report(&restart_report);
    assert_eq!(r["undo"].as_array().map(Vec::len), Some(4), "every edit is back, undoable: {r}");
    let truth = blockscan::plan::read_plan(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/samples/sample_truth.json"))).unwrap();
    let plan = blockscan::plan::read_plan(&recovered).unwrap();
    assert_eq!(plan.blocks.len(), truth.blocks.len() - 1);
    assert!(plan.block(7).is_none(), "block 7 stays deleted");
    let moved = plan.block(3).unwrap().position[0] - truth.block(3).unwrap().position[0];
    assert!((moved - 0.25).abs() < 1e-6, "block 3 moved by {moved} m");
    assert_eq!(plan.block(4).unwrap().status, blockscan::plan::Status::Confirmed);
    assert_ne!(plan.block(9).unwrap().rotation, truth.block(9).unwrap().rotation);
}

#[test]
fn a_corrupt_autosave_or_session_leaves_the_app_starting_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let runtime = private_dir(&dir.path().join("xdg"));
    let autosave = dir.path().join("autosave.json");
    std::fs::write(&autosave, "{\"format\": \"blockscan-session/1\", \"plan\": {\"blo").unwrap();
    let r1 = dir.path().join("r1.json");
    let out = Command::new(bin())
        .args(["gui", "--headless", "--autosave"])
        .arg(&autosave)
        .arg("--report")
        .arg(&r1)
        .env("XDG_RUNTIME_DIR", &runtime)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = report(&r1);
    let log: Vec<&str> = r["log"].as_array().unwrap().iter().filter_map(|l| l.as_str()).collect();
    assert!(log.iter().any(|l| l.contains("autosave not readable") && l.contains("autosave.json")), "{log:#?}");
    assert!(r["blocks"].as_u64().unwrap_or(0) > 0, "the app started normally (on the sample): {r}");

    let session = dir.path().join("bad.session.json");
    std::fs::write(&session, b"\x00\x01garbage").unwrap();
    let r2 = dir.path().join("r2.json");
    let out = Command::new(bin())
        .args(["gui", "--headless", "--allow-errors", "--session"])
        .arg(&session)
        .arg("--report")
        .arg(&r2)
        .env("XDG_RUNTIME_DIR", &runtime)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = report(&r2);
    let errors: Vec<&str> = r["errors"].as_array().unwrap().iter().filter_map(|l| l.as_str()).collect();
    assert!(errors.iter().any(|e| e.contains("bad.session.json")), "the message names the file: {errors:#?}");
}

#[test]
fn an_export_killed_while_writing_leaves_the_previous_file_whole() {
    use blockscan::cloud::{Cloud, Sensor, write_ply};
    let dir = tempfile::tempdir().unwrap();
    let runtime = private_dir(&dir.path().join("xdg"));
    let mut cloud = Cloud::new(Sensor::Uav);
    let side = 200;
    for i in 0..side * side {
        let (x, y) = ((i % side) as f32 * 0.02, (i / side) as f32 * 0.02);
        cloud.points.push(glam::Vec3::new(x, y, 0.1 * (x * 0.7).sin()));
    }
    let survey = dir.path().join("survey_uav.ply");
    write_ply(&survey, glam::DVec3::new(500_000.0, 4_000_000.0, 0.0), &cloud).unwrap();
    let plan = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/samples/sample_truth.json"));
    let out_dir = dir.path().join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let target = out_dir.join("labelled.ply");
    let previous = b"a previous export the user keeps".to_vec();
    std::fs::write(&target, &previous).unwrap();
    // The process dies the moment the export's content is in its temporary file, before the
    // rename: the last instant at which a crash can still hit the export.
    let status = Command::new(bin())
        .args(["gui", "--headless", "--allow-errors", "--open"])
        .arg(&survey)
        .arg("--plan")
        .arg(plan)
        .arg("--export")
        .arg(&target)
        .env("XDG_RUNTIME_DIR", &runtime)
        .env(blockscan::fs::ABORT_BEFORE_RENAME_ENV, "labelled.ply")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(!status.success(), "the export was meant to die before its rename");
    let temporary: Vec<PathBuf> = std::fs::read_dir(&out_dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(".blockscan-")))
        .collect();
    assert_eq!(temporary.len(), 1, "the export had written its temporary file: {temporary:?}");
    assert!(std::fs::metadata(&temporary[0]).unwrap().len() > 100_000, "with the whole labelled cloud in it");
    assert_eq!(std::fs::read(&target).unwrap(), previous, "the target is the previous file, whole");
}
