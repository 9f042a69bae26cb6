//! The app driven headless: the real UI code on egui_kittest's wgpu renderer (software
//! Vulkan on CI). Rendering must work: a missing adapter fails these tests with a message.
#![cfg(feature = "gui")]

use blockscan::app::headless::{read_script, run, Action, Headless, HeadlessOptions};
use blockscan::app::{Command, OpenOptions};
use blockscan::cloud::Input;
use blockscan::plan::{read_plan, Status};
use egui_kittest::kittest::Queryable;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Points of the bundled sample (both files).
fn sample_points() -> usize {
    let a = root().join("assets/samples");
    let inputs = [a.join("sample_uav.ply"), a.join("sample_mbes.xyz")].map(|path| Input { path, sensor: None });
    blockscan::cloud::Scene::read(&inputs).expect("sample").0.len()
}

fn truth() -> blockscan::plan::Plan {
    read_plan(&root().join("assets/samples/sample_truth.json")).expect("truth plan")
}

/// Runs the headless mode (the code behind `blockscan gui --headless`) on the sample with a
/// script; returns (errors the session logged, report). In-process, so it does not depend on
/// the binary.
fn headless(dir: &Path, script: &str, extra: &[(&str, &Path)]) -> (usize, serde_json::Value) {
    let script_path = dir.join("script.json");
    std::fs::write(&script_path, script).unwrap();
    let a = root().join("assets");
    let report = dir.join("report.json");
    let mut o = HeadlessOptions {
        open: OpenOptions {
            clouds: vec![
                Input { path: a.join("samples/sample_uav.ply"), sensor: None },
                Input { path: a.join("samples/sample_mbes.xyz"), sensor: None },
            ],
            catalog: Some(a.join("blocks/catalog.toml")),
            plan: Some(a.join("samples/sample_truth.json")),
            session: None,
            sample_if_empty: false,
        },
        actions: read_script(&script_path).expect("script parses"),
        report: Some(report.clone()),
        size: [1280.0, 800.0],
        ..Default::default()
    };
    for (flag, path) in extra {
        let p = Some(path.to_path_buf());
        match *flag {
            "export" => o.export = p,
            "screenshot" => o.screenshot = p,
            "autosave" => o.autosave = p,
            other => panic!("unknown option {other}"),
        }
    }
    let errors = run(o).unwrap_or_else(|e| panic!("headless run failed: {e:#}"));
    let report = std::fs::read_to_string(&report).expect("report written");
    (errors, serde_json::from_str(&report).unwrap())
}

/// Share of pixels in the viewport region that differ from its background colour.
fn drawn_share(png: &Path) -> f64 {
    let img = image::open(png).expect("screenshot is a PNG").to_rgba8();
    let (w, h) = img.dimensions();
    // The viewport is the middle of the window, between the table and the inspector.
    let (x0, x1, y0, y1) = (w * 45 / 100, w * 70 / 100, h * 20 / 100, h * 70 / 100);
    let bg = [28u8, 31, 36]; // renderer::BACKGROUND in display values
    let mut drawn = 0usize;
    let mut total = 0usize;
    for y in y0..y1 {
        for x in x0..x1 {
            let p = img.get_pixel(x, y).0;
            total += 1;
            if (0..3).any(|k| (p[k] as i32 - bg[k] as i32).abs() > 12) {
                drawn += 1;
            }
        }
    }
    drawn as f64 / total.max(1) as f64
}

#[test]
fn edit_undo_redo_export_and_screenshot() {
    let dir = tempfile::tempdir().unwrap();
    let export = dir.path().join("plan.json");
    let shot = dir.path().join("shot.png");
    let mid = dir.path().join("after_type_change.json");
    let script = format!(
        r#"[
        {{"action": "select", "id": 7}},
        {{"action": "set_type", "type": "TP4"}},
        {{"action": "export", "path": {:?}}},
        {{"action": "move", "by": [0.5, 0.0, 0.25]}},
        {{"action": "rotate", "axis": "z", "deg": 30}},
        {{"action": "undo"}},
        {{"action": "undo"}},
        {{"action": "redo"}},
        {{"action": "delete", "id": 3}},
        {{"action": "undo"}}
    ]"#,
        mid.display().to_string()
    );
    let (errors, report) = headless(dir.path(), &script, &[("export", &export), ("screenshot", &shot)]);
    assert_eq!(errors, 0, "{report}");
    assert_eq!(report["errors"], serde_json::json!([]), "{report}");
    assert!(report["adapter"].as_str().is_some_and(|a| !a.is_empty()));

    let truth = truth();
    let plan = read_plan(&export).expect("exported plan reads back");
    assert_eq!(plan.blocks.len(), truth.blocks.len(), "delete was undone");
    assert_eq!(truth.block(7).unwrap().type_name, "TP8");
    // The type change refitted TP4 from the block's pose (one undo step); the move and
    // rotation below are relative to that.
    let refitted = read_plan(&mid).expect("mid-script export");
    let (before, after) = (refitted.block(7).unwrap(), plan.block(7).unwrap());
    assert_eq!(before.type_name, "TP4");
    assert_eq!(after.type_name, "TP4");
    assert_eq!(after.status, Status::Edited);
    // The move was redone, the rotation undone.
    let d = [0.5, 0.0, 0.25];
    for (k, dk) in d.iter().enumerate() {
        assert!((after.position[k] - before.position[k] - dk).abs() < 1e-9, "axis {k}");
    }
    for (r, s) in after.rotation.iter().zip(&before.rotation) {
        for (a, b) in r.iter().zip(s) {
            assert!((a - b).abs() < 1e-9, "rotation should be back to the refitted one after undo");
        }
    }
    for (a, b) in plan.blocks.iter().zip(&truth.blocks) {
        if a.id != 7 {
            assert_eq!(a, b, "block {} should be untouched", a.id);
        }
    }
    // The delete cleared the redo stack (the undone rotation); undoing it left only the delete to redo.
    assert_eq!(report["redo"], serde_json::json!(["delete block 3"]));

    let share = drawn_share(&shot);
    assert!(share > 0.2, "the viewport looks empty: only {:.1}% of its pixels drawn", share * 100.0);
}

#[test]
fn a_corrupt_file_shows_an_error_and_keeps_the_session() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.ply");
    std::fs::write(&bad, b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty double x\nend_header\n\x01\x02").unwrap();
    let export = dir.path().join("plan.json");
    let script = format!(
        r#"[{{"action": "select", "id": 2}}, {{"action": "set_type", "type": "TP4"}},
            {{"action": "open", "files": [{:?}]}}, {{"action": "open_plan", "path": {:?}}}]"#,
        bad.display().to_string(),
        bad.display().to_string()
    );
    let (errors, report) = headless(dir.path(), &script, &[("export", &export)]);
    assert_eq!(errors, 2, "both failed opens are errors of the run");
    let errors = report["errors"].as_array().unwrap();
    assert_eq!(errors.len(), 2, "{report}");
    assert!(errors.iter().all(|e| e.as_str().unwrap().contains("broken.ply")), "errors name the file: {report}");
    // The session survived: the sample clouds, all blocks and the earlier edit are still there.
    assert_eq!(report["points"], sample_points());
    assert_eq!(report["blocks"], 30);
    assert_eq!(report["undo"], serde_json::json!(["set type of block 2 to TP4 (refitted)"]));
    let plan = read_plan(&export).unwrap();
    assert_eq!(plan.block(2).unwrap().type_name, "TP4");
}

#[test]
fn snap_brings_a_moved_block_back_and_an_added_block_is_fitted() {
    let dir = tempfile::tempdir().unwrap();
    let export = dir.path().join("plan.json");
    let truth = truth();
    let t12 = truth.block(12).unwrap();
    let at = [t12.position[0] + 0.15, t12.position[1] - 0.1, t12.position[2] + 0.1];
    let script = format!(
        r#"[{{"action": "select", "id": 7}}, {{"action": "move", "by": [0.12, -0.08, 0.06]}},
            {{"action": "rotate", "axis": "x", "deg": 4}}, {{"action": "snap"}},
            {{"action": "delete", "id": 12}}, {{"action": "add", "type": {:?}, "at": {:?}}}]"#,
        t12.type_name, at
    );
    let (errors, report) = headless(dir.path(), &script, &[("export", &export)]);
    assert_eq!(errors, 0, "{report}");
    let plan = read_plan(&export).unwrap();
    let catalog = blockscan::catalog::Catalog::load(&root().join("assets/blocks/catalog.toml")).unwrap();
    let close = |a: &blockscan::plan::Block, b: &blockscan::plan::Block, what: &str| {
        let d = a.position_vec().distance(b.position_vec());
        let sym = &catalog.get(&b.type_name).unwrap().symmetry;
        let deg = sym.rotation_distance_deg(a.rotation_matrix(), b.rotation_matrix());
        assert!(d < 0.02 && deg < 2.0, "{what}: {d:.3} m and {deg:.2}° from the truth");
    };
    close(plan.block(7).unwrap(), truth.block(7).unwrap(), "snapped block 7");
    let added = plan.blocks.iter().find(|b| b.status == Status::Added).expect("an added block");
    assert_eq!(added.type_name, t12.type_name);
    close(added, t12, "added and fitted block");
    assert!(added.fitness > 0.6 && added.points > 100, "{added:?}");
    let undo: Vec<&str> = report["undo"].as_array().unwrap().iter().filter_map(|v| v.as_str()).collect();
    assert!(undo.iter().any(|l| l.starts_with("fit block 7")) && undo.iter().any(|l| l.starts_with("fit added block")), "{undo:?}");
}

fn sample_app() -> Headless {
    let mut h = Headless::new([1280.0, 800.0], None)
        .unwrap_or_else(|e| panic!("headless rendering is not available here: {e:#}"));
    h.app().open_sample();
    h.settle().unwrap();
    h
}

#[test]
fn clicking_a_row_selects_and_the_edit_menu_undoes() {
    let mut h = sample_app();
    assert_eq!(h.app().session.plan.blocks.len(), 30);
    // The table's id cell of block 12.
    h.harness.get_by_label("12").click();
    h.settle().unwrap();
    assert_eq!(h.app().session.selection, Some(12));
    h.harness.get_by_label("Delete").click();
    h.settle().unwrap();
    assert!(h.app().session.plan.block(12).is_none());
    h.harness.get_by_label("Edit").click();
    h.settle().unwrap();
    h.harness.get_by_label_contains("Undo delete block 12").click();
    h.settle().unwrap();
    assert!(h.app().session.plan.block(12).is_some());
    // Keyboard: Ctrl+Shift+Z redoes.
    h.harness.key_press_modifiers(egui::Modifiers::COMMAND | egui::Modifiers::SHIFT, egui::Key::Z);
    h.settle().unwrap();
    assert!(h.app().session.plan.block(12).is_none());
}

#[test]
fn the_pipeline_starts_from_the_menu_shows_progress_and_cancels_cleanly() {
    // The full run (blockscan detect on the sample, ~15 s here) is covered by tests/window.rs;
    // here the menu starts it, the progress bar shows the stage, and Cancel leaves the session as it was.
    let mut h = sample_app();
    let before = h.app().session.plan.clone();
    h.harness.get_by_label("Pipeline").click();
    h.settle().unwrap();
    h.harness.get_by_label("Run pipeline").click();
    // Frames are drawn until one shows the stage (the job runs on its own thread, so the
    // stage read between two frames may not be drawn yet).
    let start = std::time::Instant::now();
    loop {
        h.harness.step();
        if h.harness.query_by_label_contains("run pipeline: segment blocks").is_some() {
            break;
        }
        let stage = h.app().job_progress().map(|(_, p, _)| p.stage.clone());
        assert!(start.elapsed().as_secs() < 60, "the progress bar never showed segmentation (stage {stage:?})");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    h.harness.get_by_label("Cancel").click();
    h.settle().unwrap();
    let log: Vec<String> = h.app().session.log.iter().map(|l| l.text.clone()).collect();
    assert!(log.iter().any(|l| l.contains("points/m²")), "{log:#?}");
    assert!(log.iter().any(|l| l.contains("cancelled; session unchanged")), "{log:#?}");
    assert_eq!(h.app().session.plan, before);
    assert!(h.app().session.history.undo.is_empty());
}

#[test]
fn detection_can_be_limited_to_the_types_placed_on_the_section() {
    let mut h = sample_app();
    assert_eq!(h.app().session.detection_types(), Ok(None), "every catalog type by default");
    h.apply(&Action::DetectTypes { types: vec!["TP4".into(), "XX".into()] }).unwrap();
    assert!(h.app().session.last_error().is_some_and(|e| e.contains("\"XX\" is not a type")), "{:?}", h.app().session.last_error());
    assert_eq!(h.app().session.detection_types(), Ok(None), "a bad request changes nothing");
    h.apply(&Action::DetectTypes { types: vec!["TP8".into(), "TP4".into()] }).unwrap();
    let types = h.app().session.detection_types().unwrap().unwrap();
    assert_eq!(types, ["TP4", "TP8"], "in catalog order");
    // The choice is part of the saved session.
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("s.json");
    h.apply(&Action::SaveSession { path: saved.clone() }).unwrap();
    let file = blockscan::app::state::SessionFile::read(&saved).unwrap();
    assert!(file.excluded_types.contains("DL10") && !file.excluded_types.contains("TP4"), "{:?}", file.excluded_types);
    // The menu's ticks are the same setting: untick TP4 and TP8 too, and nothing is left to run.
    h.harness.get_by_label("Pipeline").click();
    h.settle().unwrap();
    h.harness.get_by_label("Block types").click();
    h.settle().unwrap();
    h.harness.get_by_role_and_label(egui::accesskit::Role::CheckBox, "TP4").click();
    h.settle().unwrap();
    assert_eq!(h.app().session.detection_types().unwrap().unwrap(), ["TP8"]);
    h.harness.get_by_role_and_label(egui::accesskit::Role::CheckBox, "TP8").click();
    h.settle().unwrap();
    assert!(h.app().session.detection_types().is_err());
    h.apply(&Action::RunPipeline).unwrap();
    assert!(h.app().session.last_error().is_some_and(|e| e.contains("every block type is left out")), "{:?}", h.app().session.last_error());
    h.apply(&Action::DetectTypes { types: Vec::new() }).unwrap();
    assert_eq!(h.app().session.detection_types(), Ok(None));
}

#[test]
fn seeded_runs_are_a_setting_of_the_session() {
    let mut h = sample_app();
    assert_eq!(h.app().session.detection_runs, 1, "one run by default");
    h.apply(&Action::DetectRuns { runs: 0 }).unwrap();
    assert!(h.app().session.last_error().is_some_and(|e| e.contains("0 is not between 1 and 9")), "{:?}", h.app().session.last_error());
    assert_eq!(h.app().session.detection_runs, 1, "a bad request changes nothing");
    h.apply(&Action::DetectRuns { runs: 2 }).unwrap();
    assert_eq!(h.app().session.detection_runs, 2);
    // The menu's choice is the same setting.
    h.harness.get_by_label("Pipeline").click();
    h.settle().unwrap();
    h.harness.get_by_label("Seeded runs").click();
    h.settle().unwrap();
    h.harness.get_by_label_contains("3 (finds more").click();
    h.settle().unwrap();
    assert_eq!(h.app().session.detection_runs, 3);
    // It is saved with the session and restored from it.
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("s.json");
    h.apply(&Action::SaveSession { path: saved.clone() }).unwrap();
    assert_eq!(blockscan::app::state::SessionFile::read(&saved).unwrap().detection_runs, 3);
    let mut other = sample_app();
    other.command(Command::OpenSession(saved)).unwrap();
    assert_eq!(other.app().session.detection_runs, 3);
}

#[test]
fn exports_csv_labelled_cloud_and_meshes() {
    let mut h = sample_app();
    let dir = tempfile::tempdir().unwrap();
    for name in ["p.csv", "labelled.ply", "blocks.obj"] {
        h.apply(&Action::Export { path: dir.path().join(name) }).unwrap();
    }
    assert!(h.app().session.last_error().is_none(), "{:?}", h.app().session.last_error());
    let csv = blockscan::plan::read_plan_csv(&dir.path().join("p.csv")).unwrap();
    assert_eq!(csv.blocks.len(), 30);
    let (cloud, _) = blockscan::cloud::read_ply(&dir.path().join("labelled.ply"), None).unwrap();
    assert_eq!(cloud.len(), sample_points());
    let instance = cloud.field("instance").expect("instance field");
    let labelled = (0..cloud.len()).filter(|&i| instance.values.get_f64(i).is_some_and(|v| v >= 0.0)).count();
    // The sample's labels say 42299 points lie on blocks; labelling by the truth poses finds about those.
    assert!((35_000..50_000).contains(&labelled), "{labelled} points labelled");
    let obj = std::fs::read_to_string(dir.path().join("blocks.obj")).unwrap();
    assert_eq!(obj.lines().filter(|l| l.starts_with("o block_")).count(), 30);
    let _ = h.command(Command::Fit);
}

#[test]
fn an_autosaved_session_is_offered_for_recovery() {
    let dir = tempfile::tempdir().unwrap();
    let autosave = dir.path().join("state/autosave.json");
    // A run that edits and never exits cleanly (headless runs leave the file, like a crash).
    let (errors, _) = headless(
        dir.path(),
        r#"[{"action": "delete", "id": 4}, {"action": "move", "id": 5, "by": [0, 0, 1]}]"#,
        &[("autosave", &autosave)],
    );
    assert_eq!(errors, 0);
    assert!(autosave.is_file(), "the edits were autosaved");
    // The next start offers the recovery; accepting it brings the edits and their history back.
    let (errors, report) = headless(dir.path(), r#"[{"action": "click", "label": "Recover"}]"#, &[("autosave", &autosave)]);
    assert_eq!(errors, 0, "{report}");
    assert_eq!(report["blocks"], 29);
    assert_eq!(report["undo"], serde_json::json!(["delete block 4", "move block 5 by (0.000, 0.000, 1.000) m"]));
}

#[test]
fn clicking_a_block_in_the_view_selects_it_and_the_gizmo_moves_it() {
    let mut h = sample_app();
    h.command(Command::View(blockscan::app::viewport::camera::Preset::Top)).unwrap();
    // Click the centre of the highest block's posed mesh (its origin is the volume centroid;
    // nothing lies above it in the top view).
    let s = &h.harness.state().session;
    let top = s.plan.blocks.iter().max_by(|a, b| a.position[2].total_cmp(&b.position[2])).unwrap().id;
    let centre = s.plan.block(top).unwrap().position_vec();
    let at = h.harness.state().viewport.survey_to_screen(s, centre).expect("block in view");
    h.harness.hover_at(at);
    h.harness.step();
    h.harness.drag_at(at);
    h.harness.step();
    h.harness.drop_at(at);
    h.settle().unwrap();
    assert_eq!(h.app().session.selection, Some(top), "clicked at {at:?}");

    // Drag the x arrow's tip 60 points along the screen x axis.
    let before = h.app().session.plan.block(top).unwrap().clone();
    let len = h.app().viewport.camera.distance as f64 * 0.12;
    let s = &h.harness.state().session;
    let tip = h.harness.state().viewport.survey_to_screen(s, centre + glam::DVec3::X * len).unwrap();
    h.harness.hover_at(tip);
    h.harness.step();
    h.harness.drag_at(tip);
    h.harness.step();
    for k in 1..=6 {
        h.harness.hover_at(tip + egui::vec2(10.0 * k as f32, 0.0));
        h.harness.step();
    }
    h.harness.drop_at(tip + egui::vec2(60.0, 0.0));
    h.settle().unwrap();
    let after = h.app().session.plan.block(top).unwrap().clone();
    let undo: Vec<String> = h.app().session.history.undo.iter().map(|e| e.label.clone()).collect();
    assert_eq!(undo.len(), 1, "one edit per drag: {undo:?}");
    let dx = after.position[0] - before.position[0];
    assert!(dx > 0.1, "moved along +x by {dx}");
    assert_eq!((after.position[1], after.position[2]), (before.position[1], before.position[2]));
    h.command(Command::Undo).unwrap();
    assert_eq!(h.app().session.plan.block(top).unwrap(), &before);
}

#[test]
fn the_gizmo_turns_a_block_about_x() {
    let mut h = sample_app();
    h.command(Command::View(blockscan::app::viewport::camera::Preset::Front)).unwrap();
    let s = &h.harness.state().session;
    let top = s.plan.blocks.iter().max_by(|a, b| a.position[2].total_cmp(&b.position[2])).unwrap().id;
    h.command(Command::Select(Some(top))).unwrap();
    let before = h.app().session.plan.block(top).unwrap().clone();
    let centre = before.position_vec();
    // The x ring's knob: at −45° on the ring of 0.8 × the arrow length in the y–z plane.
    let r = h.app().viewport.camera.distance as f64 * 0.12 * 0.8;
    let a = -std::f64::consts::FRAC_PI_4;
    let knob_at = |a: f64| centre + (glam::DVec3::Y * a.cos() + glam::DVec3::Z * a.sin()) * r;
    let s = &h.harness.state().session;
    let knob = h.harness.state().viewport.survey_to_screen(s, knob_at(a)).expect("knob in view");
    h.harness.hover_at(knob);
    h.harness.step();
    h.harness.drag_at(knob);
    h.harness.step();
    // Follow the ring a quarter turn.
    for k in 1..=6 {
        let s = &h.harness.state().session;
        let p = h.harness.state().viewport.survey_to_screen(s, knob_at(a + k as f64 * 0.25)).unwrap();
        h.harness.hover_at(p);
        h.harness.step();
    }
    let s = &h.harness.state().session;
    let end = h.harness.state().viewport.survey_to_screen(s, knob_at(a + 1.5)).unwrap();
    h.harness.drop_at(end);
    h.settle().unwrap();
    let after = h.app().session.plan.block(top).unwrap().clone();
    let undo: Vec<String> = h.app().session.history.undo.iter().map(|e| e.label.clone()).collect();
    assert_eq!(undo.len(), 1, "one edit per drag: {undo:?}");
    assert!(undo[0].starts_with(&format!("rotate block {top}")), "{undo:?}");
    // The change is a turn about x through the block's position.
    let delta = after.rotation_matrix() * before.rotation_matrix().transpose();
    let (axis, angle) = glam::DQuat::from_mat3(&delta).to_axis_angle();
    assert!(angle.to_degrees() > 10.0, "turned {:.1}°", angle.to_degrees());
    assert!(axis.x.abs() > 0.999, "axis {axis:?}");
    assert_eq!(after.position, before.position);
}

#[test]
fn a_missed_block_is_added_at_the_point_under_the_cursor_and_sessions_reopen() {
    let mut h = sample_app();
    h.command(Command::View(blockscan::app::viewport::camera::Preset::Top)).unwrap();
    let rect = h.app().viewport.last_rect.expect("viewport drawn");
    h.harness.hover_at(rect.center());
    h.settle().unwrap();
    let p = h.app().viewport.hovered_point.expect("a point under the cursor");
    // The readout is in survey coordinates.
    assert!(p.x > 531_000.0 && p.y > 3_912_000.0, "{p}");
    h.harness.key_press(egui::Key::A);
    h.settle().unwrap();
    let s = &h.app().session;
    assert_eq!(s.plan.blocks.len(), 31);
    let added = s.plan.block(31).expect("new id 31");
    assert_eq!(added.status, Status::Added);
    assert_eq!(added.type_name, "TP2", "the catalog's first type");
    assert_eq!(s.selection, Some(31));
    // Placed at the point, then fitted from there (a second undo step).
    let undo: Vec<&str> = s.history.undo.iter().map(|e| e.label.as_str()).collect();
    assert_eq!(undo, ["add block 31 (TP2)", "fit added block 31 (TP2)"]);
    let placed = s.history.undo[0].changes[0].after.as_ref().unwrap();
    assert_eq!(placed.position_vec(), p);
    assert!(added.position_vec().distance(p) < 1.5, "the fit stays near the click");

    // Save the session, reopen it in a fresh app: plan and undo history come back.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("review.session.json");
    h.command(Command::SaveSession(path.clone())).unwrap();
    let mut h2 = Headless::new([1280.0, 800.0], None).unwrap();
    h2.command(Command::OpenSession(path)).unwrap();
    let s2 = &h2.app().session;
    assert_eq!(s2.plan.blocks.len(), 31);
    assert_eq!(s2.points_len(), sample_points());
    h2.command(Command::Undo).unwrap();
    h2.command(Command::Undo).unwrap();
    assert_eq!(h2.app().session.plan.blocks.len(), 30);
}

#[test]
fn blocks_whose_legs_interlock_beyond_half_their_diameters_are_flagged_as_overlapping() {
    // A tetrapod's tips lie farther from its centre than half its diameter (1.08 × for the
    // shipped types): two blocks can run into each other from farther apart than the sum of
    // their half diameters.
    let mut h = sample_app();
    let app = h.app();
    let a = app.session.plan.blocks[0].clone();
    let catalog = app.session.catalog.clone().expect("the sample's catalog");
    let t = catalog.get(&a.type_name).expect("the block's type");
    let tip = t.mesh.vertices.iter().copied().max_by(|p, q| p.length().total_cmp(&q.length())).expect("mesh vertices").as_dvec3();
    let u = (a.rotation_matrix() * tip).normalize();
    // B: A turned half a turn about an axis across that leg (so one of its legs points back
    // at A), placed 1.05 diameters away along it.
    let across = u.any_orthonormal_vector();
    let turned = glam::DMat3::from_axis_angle(across, std::f64::consts::PI) * a.rotation_matrix();
    let distance = 1.05 * t.diameter;
    assert!(distance > t.diameter && distance < 2.0 * t.mesh.radius());
    let id = app.session.plan.blocks.iter().map(|b| b.id).max().unwrap_or(0) + 1;
    let b = blockscan::plan::Block::new(id, a.type_name.clone(), a.position_vec() + u * distance, turned);
    app.session.plan.blocks.push(b);
    let checks = blockscan::app::panels::block_checks(app);
    let flags = checks.get(&id).cloned().unwrap_or_default();
    assert!(flags.contains(&format!("overlaps {}", a.id)), "block {id}: {flags:?}");
}

#[test]
fn an_earlier_plan_is_compared_and_its_changes_follow_the_edits() {
    // The earlier survey: the sample's truth; the plan under review has block 3 moved 0.3 m,
    // block 7 gone (deleted below) and block 12 sunk 0.4 m.
    let dir = tempfile::tempdir().unwrap();
    let mut before = truth();
    let id_max = before.blocks.iter().map(|b| b.id).max().unwrap_or(0);
    before.blocks.iter_mut().for_each(|b| b.id += 100);
    assert!(id_max < 100);
    let before_path = dir.path().join("before.json");
    blockscan::plan::write_plan(&before_path, &before).unwrap();
    let screenshot = dir.path().join("compare.png");
    let script = format!(
        r#"[{{"action": "open_before", "path": {:?}}},
            {{"action": "move", "id": 3, "by": [0.3, 0.0, 0.0]}},
            {{"action": "move", "id": 12, "by": [0.0, 0.0, -0.4]}},
            {{"action": "delete", "id": 7}},
            {{"action": "block_color", "mode": "displacement"}}]"#,
        before_path.display().to_string()
    );
    let (errors, r) = headless(dir.path(), &script, &[("screenshot", &screenshot)]);
    assert_eq!(errors, 0, "{r}");
    let c = &r["change"];
    assert_eq!(c["moved"], 1, "{r}");
    assert_eq!(c["sunk"], 1, "{r}");
    assert_eq!(c["missing"], 1, "{r}");
    assert_eq!(c["unchanged"], truth().blocks.len() as u64 - 3, "{r}");
    assert!(drawn_share(&screenshot) > 0.01);
    // The flagged blocks are listed in the inspector, and a row selects its block.
    let mut h = Headless::new([1280.0, 800.0], None).unwrap();
    let a = root().join("assets/samples");
    h.app().open(&OpenOptions { clouds: vec![], catalog: None, plan: Some(a.join("sample_truth.json")), session: None, sample_if_empty: false });
    h.settle().unwrap();
    h.command(Command::Move(3, glam::DVec3::new(0.3, 0.0, 0.0))).unwrap();
    h.command(Command::OpenBeforePlan(before_path.clone())).unwrap();
    assert!(h.harness.query_by_label_contains("Changes since before.json").is_some());
    h.settle().unwrap();
    assert!(h.harness.query_by_label("103").is_some(), "the before id of the moved block is listed");
    h.harness.get_by_label("#3").click();
    h.settle().unwrap();
    assert_eq!(h.app().session.selection, Some(3));
}

#[test]
fn blocks_of_another_plan_are_added_as_one_undoable_edit() {
    let dir = tempfile::tempdir().unwrap();
    let mut extra = truth();
    extra.blocks.truncate(2);
    extra.blocks[0].id = 3; // taken: renumbered
    extra.blocks[1].id = 500;
    for b in &mut extra.blocks {
        b.position[2] += 2.0;
    }
    let extra_path = dir.path().join("supplement.json");
    blockscan::plan::write_plan(&extra_path, &extra).unwrap();
    let export = dir.path().join("together.json");
    let script = format!(r#"[{{"action": "import_blocks", "path": {:?}}}, {{"action": "export", "path": {:?}}}, {{"action": "undo"}}]"#, extra_path.display().to_string(), export.display().to_string());
    let (errors, r) = headless(dir.path(), &script, &[]);
    assert_eq!(errors, 0, "{r}");
    let together = read_plan(&export).unwrap();
    let n = truth().blocks.len();
    assert_eq!(together.blocks.len(), n + 2);
    assert!(together.block(500).is_some());
    let ids: std::collections::HashSet<u32> = together.blocks.iter().map(|b| b.id).collect();
    assert_eq!(ids.len(), n + 2, "ids stay unique");
    assert_eq!(r["blocks"], n as u64, "undo takes the added blocks out again: {r}");

    // A supplemental plan's summary: what is still missing is said in the log.
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&extra_path).unwrap()).unwrap();
    json["summary"] = serde_json::json!({"type": "TP4", "count": 2, "per_5m": [
        {"from_m": 0.0, "to_m": 5.0, "count": 2, "still_lacking": 0.2},
        {"from_m": 5.0, "to_m": 7.5, "count": 0, "still_lacking": 3.4}]});
    std::fs::write(&extra_path, json.to_string()).unwrap();
    let script = format!(r#"[{{"action": "import_blocks", "path": {:?}}}]"#, extra_path.display().to_string());
    let (errors, r) = headless(dir.path(), &script, &[]);
    assert_eq!(errors, 0, "{r}");
    let log: Vec<String> = r["log"].as_array().unwrap().iter().map(|l| l.as_str().unwrap().to_string()).collect();
    assert!(log.iter().any(|l| l == "supplement: 2 new blocks of TP4"), "{log:?}");
    assert!(log.iter().any(|l| l.contains("chainage 5.0–7.5 m still lacks 3 blocks")), "{log:?}");
    assert!(!log.iter().any(|l| l.contains("chainage 0.0–5.0")), "{log:?}");
}

#[test]
fn placement_checks_flag_a_block_above_the_design_and_list_the_packing() {
    let dir = tempfile::tempdir().unwrap();
    // A flat design surface at z = 12 m over the sample (its highest block is at about 8 m).
    let design = dir.path().join("design.toml");
    std::fs::write(
        &design,
        "format = \"blockscan-design/1\"\naxis = [[531240.0, 3912500.0], [531270.0, 3912500.0]]\nseaward = \"right\"\nprofile = [[0.0, 12.0], [40.0, 12.0]]\nchainage = [0.0, 30.0]\n",
    )
    .unwrap();
    let script = format!(r#"[{{"action": "open_design", "path": {:?}}}, {{"action": "move", "id": 5, "by": [0.0, 0.0, 12.0]}}]"#, design.display().to_string());
    let (errors, r) = headless(dir.path(), &script, &[]);
    assert_eq!(errors, 0, "{r}");
    let mut h = Headless::new([1280.0, 800.0], None).unwrap();
    let a = root().join("assets/samples");
    h.app().open(&OpenOptions { clouds: vec![], catalog: None, plan: Some(a.join("sample_truth.json")), session: None, sample_if_empty: false });
    h.settle().unwrap();
    h.command(Command::OpenDesign(design.clone())).unwrap();
    h.command(Command::Move(5, glam::DVec3::new(0.0, 0.0, 12.0))).unwrap();
    let checks = blockscan::app::panels::block_checks(h.app());
    let flags = checks.get(&5).cloned().unwrap_or_default();
    assert!(flags.contains("m above design"), "block 5 is flagged: {flags}");
    assert!(flags.contains("unstable (0 supports)"), "a block lifted into the air touches nothing: {flags}");
    assert!(checks.values().filter(|f| f.contains("above design")).count() == 1, "{checks:?}");
    assert!(h.harness.query_by_label("Packing per 5 m").is_some());
}
