//! The real window (eframe on wgpu) under Xvfb, driven by a script through the same command
//! queue as the widgets. Needs `xvfb-run` (CI installs it); without it the test fails and says so.
#![cfg(feature = "gui")]

use std::process::Command;

#[test]
fn a_real_window_loads_the_sample_runs_the_pipeline_and_exports() {
    let xvfb = Command::new("xvfb-run").arg("--help").output();
    assert!(
        xvfb.is_ok(),
        "xvfb-run is not installed: this test opens a real window (apt install xvfb mesa-vulkan-drivers)"
    );
    let dir = tempfile::tempdir().unwrap();
    let export = dir.path().join("plan.json");
    let report = dir.path().join("report.json");
    let script = dir.path().join("script.json");
    std::fs::write(
        &script,
        format!(
            r#"[{{"action": "detect_types", "types": ["TP4", "TP8"]}}, {{"action": "run_pipeline"}}, {{"action": "select", "id": 5}}, {{"action": "set_type", "type": "TP8"}},
                {{"action": "export", "path": {:?}}}]"#,
            export.display().to_string()
        ),
    )
    .unwrap();
    let runtime = dir.path().join("xdg");
    std::fs::create_dir_all(&runtime).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&runtime, std::fs::Permissions::from_mode(0o700)).unwrap();
    }
    // No arguments but the script: the window opens on the bundled sample.
    let out = Command::new("timeout")
        .arg("120")
        .args(["xvfb-run", "-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_blockscan"))
        .args(["gui", "--exit-when-done", "--script"])
        .arg(&script)
        .arg("--report")
        .arg(&report)
        .env("XDG_RUNTIME_DIR", &runtime)
        .env("BLOCKSCAN_STATE_DIR", dir.path().join("state"))
        .output()
        .expect("run xvfb-run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "window run failed ({:?}):\n{stderr}", out.status);
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["errors"], serde_json::json!([]), "{r}");
    assert!(r["adapter"].as_str().is_some_and(|a| !a.is_empty()), "the window had a wgpu adapter: {r}");
    let log: Vec<&str> = r["log"].as_array().unwrap().iter().filter_map(|l| l.as_str()).collect();
    assert!(log.iter().any(|l| l.starts_with("pipeline finished")), "{log:#?}");
    assert!(log.iter().any(|l| l.starts_with("detect: ")), "the real detection ran: {log:#?}");
    assert!(log.contains(&"detect types: TP4, TP8"), "{log:#?}");
    let plan = blockscan::plan::read_plan(&export).unwrap();
    assert_eq!(plan.block(5).unwrap().type_name, "TP8");
    // The exported plan is the pipeline's (one undoable step replaced the opened plan), edited.
    assert!(!plan.blocks.is_empty());
    assert!(plan.blocks.iter().all(|b| b.type_name == "TP4" || b.type_name == "TP8"), "only the types asked for");
    assert_eq!(r["undo"][0], "blocks from the pipeline run");
    // A clean exit removes the autosave of the edit.
    assert!(!dir.path().join("state/autosave.json").exists());
}
