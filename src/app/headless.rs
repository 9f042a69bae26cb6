//! The headless mode: the real [`App::ui`] driven offscreen by egui_kittest with its wgpu
//! renderer (software Vulkan — Mesa's lavapipe — where there is no GPU; no display needed).
//!
//! It opens the given files, waits for the background jobs, applies scripted actions (the
//! same [`Command`]s the widgets queue, or clicks on widgets by their label), and writes
//! screenshots, the exported plan and a JSON report of the session.

use super::export::ExportKind;
use super::state::Level;
use super::viewport::camera::Preset;
use super::viewport::colors::{BlockColor, PointColor};
use super::{App, Command, OpenOptions};
use crate::plan::Status;
use anyhow::{Context, Result, anyhow, bail};
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use egui_wgpu::wgpu;
use glam::DVec3;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// One scripted action (`{"action": "select", "id": 3}` and so on; see the README).
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case", deny_unknown_fields)]
pub enum Action {
    /// Select a block (`id` null: nothing).
    Select {
        /// Block id.
        id: Option<u32>,
    },
    /// Change the selected (or given) block's type.
    SetType {
        /// New type.
        #[serde(rename = "type")]
        type_name: String,
        /// Block id; default the selection.
        id: Option<u32>,
    },
    /// Move by a vector (survey frame, m).
    Move {
        /// The vector.
        by: [f64; 3],
        /// Block id; default the selection.
        id: Option<u32>,
    },
    /// Rotate about a world axis ("x", "y", "z") by degrees.
    Rotate {
        /// Axis name.
        axis: String,
        /// Degrees.
        deg: f64,
        /// Block id; default the selection.
        id: Option<u32>,
    },
    /// Refit by ICP from the current pose.
    Snap {
        /// Block id; default the selection.
        id: Option<u32>,
    },
    /// Delete a block.
    Delete {
        /// Block id; default the selection.
        id: Option<u32>,
    },
    /// Mark the review status.
    Mark {
        /// detected / edited / confirmed / added.
        status: String,
        /// Block id; default the selection.
        id: Option<u32>,
    },
    /// Add a block.
    Add {
        /// Type.
        #[serde(rename = "type")]
        type_name: String,
        /// Survey position.
        at: [f64; 3],
    },
    /// Undo.
    Undo,
    /// Redo.
    Redo,
    /// Open clouds (replacing the open ones).
    Open {
        /// Files.
        files: Vec<PathBuf>,
    },
    /// Open a plan.
    OpenPlan {
        /// File.
        path: PathBuf,
    },
    /// Add the blocks of a plan to the plan under review (one undoable edit).
    ImportBlocks {
        /// File.
        path: PathBuf,
    },
    /// Open a design section for the placement checks.
    OpenDesign {
        /// File.
        path: PathBuf,
    },
    /// Compare the plan under review with an earlier survey's plan.
    OpenBefore {
        /// File.
        path: PathBuf,
    },
    /// Run the pipeline.
    RunPipeline,
    /// Detect only these catalog types (empty: all of them).
    DetectTypes {
        /// Type names.
        types: Vec<String>,
    },
    /// Seeded runs of pose and refinement per detection.
    DetectRuns {
        /// 1 to 9.
        runs: usize,
    },
    /// Export (kind from the extension: .json, .csv, .ply, .obj).
    Export {
        /// File.
        path: PathBuf,
    },
    /// Save the session.
    SaveSession {
        /// File.
        path: PathBuf,
    },
    /// Camera preset: top, front, side, oblique.
    View {
        /// Preset name.
        preset: String,
    },
    /// Point colouring: rgb, height, sensor, instance, type, fitness.
    PointColor {
        /// Mode.
        mode: String,
    },
    /// Block colouring: type, fitness.
    BlockColor {
        /// Mode.
        mode: String,
    },
    /// Click the widget with this label (as a user would).
    Click {
        /// The widget's accessible label.
        label: String,
    },
    /// Write a screenshot now.
    Screenshot {
        /// PNG file.
        path: PathBuf,
    },
    /// Time `frames` frames (UI pass + render) while the camera orbits; logged and reported.
    BenchFrames {
        /// Number of frames.
        frames: usize,
        /// Count them as camera motion (thinned 1 px points, adaptive budget); else every
        /// frame draws all points as splats.
        #[serde(default = "yes")]
        moving: bool,
    },
}

/// Options of a headless run.
#[derive(Clone, Debug, Default)]
pub struct HeadlessOptions {
    /// What to open.
    pub open: OpenOptions,
    /// Actions to apply in order.
    pub actions: Vec<Action>,
    /// Final screenshot.
    pub screenshot: Option<PathBuf>,
    /// Final plan export.
    pub export: Option<PathBuf>,
    /// JSON report of the session at the end.
    pub report: Option<PathBuf>,
    /// Window size in points.
    pub size: [f32; 2],
    /// Autosave file, if any.
    pub autosave: Option<PathBuf>,
}

/// Reads a script: a JSON array of actions.
pub fn read_script(path: &Path) -> Result<Vec<Action>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a valid action script", path.display()))
}

/// Creates a wgpu render state without a window, preferring a software adapter (as the
/// snapshot tests do). Fails with a message when no adapter is available.
pub fn create_render_state() -> Result<egui_wgpu::RenderState> {
    let setup = egui_kittest::wgpu::default_wgpu_setup();
    let instance = pollster::block_on(setup.new_instance());
    let config = egui_wgpu::WgpuConfiguration { wgpu_setup: setup, ..Default::default() };
    pollster::block_on(egui_wgpu::RenderState::create(
        &config,
        &instance,
        None,
        egui_wgpu::RendererOptions::PREDICTABLE,
    ))
    .map_err(|e| {
        anyhow!(
            "no wgpu adapter for headless rendering ({e}); on Linux install Mesa's software Vulkan \
             (apt install mesa-vulkan-drivers libvulkan1)"
        )
    })
}

/// The headless app.
pub struct Headless {
    /// The harness driving [`App::ui`].
    pub harness: Harness<'static, App>,
    /// The adapter's name, for reports.
    pub adapter: String,
    /// Timings measured during the run (name, value), for the report.
    pub timings: Vec<(String, f64)>,
}

/// How long to wait for background jobs before giving up.
const JOB_TIMEOUT: Duration = Duration::from_secs(300);

impl Headless {
    /// Starts the app offscreen with a window of `size` points.
    pub fn new(size: [f32; 2], autosave: Option<PathBuf>) -> Result<Headless> {
        let rs = create_render_state()?;
        let adapter = rs.adapter.get_info().name;
        super::viewport::renderer::install(&rs);
        let mut app = App::new(true);
        app.viewport.set_software_renderer(rs.adapter.get_info().device_type == wgpu::DeviceType::Cpu);
        if let Some(path) = &autosave {
            // As in the window: a file left behind is offered for recovery.
            match super::autosave::Autosave::leftover(path) {
                Some(Ok(f)) => app.recovery = Some(f),
                Some(Err(e)) => app.session.log(Level::Warn, format!("autosave not readable: {e:#}")),
                None => {}
            }
        }
        app.autosave = autosave.map(super::autosave::Autosave::new);
        let harness = Harness::builder()
            .with_size(egui::vec2(size[0], size[1]))
            .with_accessibility_check(false)
            .allow_missing_glyphs()
            .with_render_cursor(false)
            .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
            .build_ui_state(|ui: &mut egui::Ui, app: &mut App| app.ui(ui), app);
        Ok(Headless { harness, adapter, timings: Vec::new() })
    }

    /// The app.
    pub fn app(&mut self) -> &mut App {
        self.harness.state_mut()
    }

    /// Runs frames until no job runs or waits, then two more (layout settles).
    pub fn settle(&mut self) -> Result<()> {
        let start = Instant::now();
        self.harness.step();
        while self.harness.state().busy() || !self.harness.state().commands.is_empty() {
            if start.elapsed() > JOB_TIMEOUT {
                bail!("background jobs did not finish within {} s", JOB_TIMEOUT.as_secs());
            }
            std::thread::sleep(Duration::from_millis(5));
            self.harness.step();
        }
        self.harness.step();
        self.harness.step();
        Ok(())
    }

    /// Queues a command and runs it.
    pub fn command(&mut self, c: Command) -> Result<()> {
        self.app().commands.push(c);
        self.settle()
    }

    /// Mean wall time of one frame (UI pass and render, read back), the camera orbiting a little
    /// each frame so that every frame redraws (the moving point budget applies).
    pub fn bench_frames(&mut self, frames: usize, moving: bool) -> Result<f64> {
        let frames = frames.max(1);
        self.harness.render().map_err(|e| anyhow!("rendering failed: {e}"))?;
        let start = Instant::now();
        for _ in 0..frames {
            self.app().viewport.camera.orbit(glam::Vec2::new(2.0, 0.0));
            if moving {
                self.app().viewport.mark_moving();
            }
            self.harness.step();
            self.harness.render().map_err(|e| anyhow!("rendering failed: {e}"))?;
        }
        Ok(start.elapsed().as_secs_f64() * 1000.0 / frames as f64)
    }

    /// Renders the current frame to a PNG.
    pub fn screenshot(&mut self, path: &Path) -> Result<()> {
        let image = self.harness.render().map_err(|e| anyhow!("rendering failed: {e}"))?;
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        }
        let mut bytes = Vec::new();
        image
            .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
            .map_err(|e| anyhow!("encoding {}: {e}", path.display()))?;
        crate::fs::write_bytes_atomic(path, &bytes).with_context(|| format!("{}", path.display()))
    }

    /// Applies one action.
    pub fn apply(&mut self, a: &Action) -> Result<()> {
        match a {
            Action::Click { label } => {
                // Exact label first; else a label that contains it (menu buttons carry their
                // shortcut in the label).
                let node = match self.harness.query_by_label(label) {
                    Some(n) => n,
                    None => self
                        .harness
                        .query_by_label_contains(label)
                        .ok_or_else(|| anyhow!("no widget labelled {label:?} on screen"))?,
                };
                node.click();
                self.settle()
            }
            Action::Screenshot { path } => self.screenshot(path),
            Action::BenchFrames { frames, moving } => {
                let ms = self.bench_frames(*frames, *moving)?;
                let points = self.harness.state().viewport.drawn_points;
                let blocks = self.harness.state().session.plan.blocks.len();
                let kind = if *moving { "moving" } else { "still" };
                self.timings.push((format!("{kind}_frame_ms"), ms));
                let line = format!("bench: {ms:.1} ms per {kind} frame over {frames} frames ({points} points drawn, {blocks} blocks)");
                self.app().session.log(Level::Info, line);
                Ok(())
            }
            other => {
                let c = command_for(self.harness.state(), other)?;
                self.command(c)
            }
        }
    }

    /// A JSON report of the session: blocks, selection, history, log.
    pub fn report(&mut self) -> serde_json::Value {
        let mut r = session_report(self.harness.state(), &self.adapter);
        r["timings"] = self.timings.iter().map(|(k, v)| (k.clone(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>().into();
        r
    }
}

fn yes() -> bool {
    true
}

/// The command a scripted action stands for (`Click` and `Screenshot` are not commands: they
/// need the harness).
pub fn command_for(app: &App, a: &Action) -> Result<Command> {
    let target = |id: Option<u32>| id.or(app.session.selection).ok_or_else(|| anyhow!("no block given and none selected"));
    Ok(match a {
        Action::Select { id } => Command::Select(*id),
        Action::SetType { type_name, id } => Command::SetType(target(*id)?, type_name.clone()),
        Action::Move { by, id } => Command::Move(target(*id)?, DVec3::from_array(*by)),
        Action::Rotate { axis, deg, id } => {
            let axis = match axis.as_str() {
                "x" => DVec3::X,
                "y" => DVec3::Y,
                "z" => DVec3::Z,
                other => bail!("unknown axis {other:?} (x, y or z)"),
            };
            Command::Rotate(target(*id)?, axis, *deg)
        }
        Action::Delete { id } => Command::Delete(target(*id)?),
        Action::Snap { id } => Command::Snap(target(*id)?),
        Action::Mark { status, id } => {
            let st = Status::parse(status).ok_or_else(|| anyhow!("unknown status {status:?}"))?;
            Command::Mark(target(*id)?, st)
        }
        Action::Add { type_name, at } => Command::Add(type_name.clone(), DVec3::from_array(*at)),
        Action::Undo => Command::Undo,
        Action::Redo => Command::Redo,
        Action::Open { files } => Command::OpenClouds(crate::cloud::parse_inputs(files, None)),
        Action::OpenPlan { path } => Command::OpenPlan(path.clone()),
        Action::OpenBefore { path } => Command::OpenBeforePlan(path.clone()),
        Action::OpenDesign { path } => Command::OpenDesign(path.clone()),
        Action::ImportBlocks { path } => Command::ImportBlocks(path.clone()),
        Action::RunPipeline => Command::RunPipeline,
        Action::DetectTypes { types } => Command::DetectTypes(types.clone()),
        Action::DetectRuns { runs } => Command::DetectRuns(*runs),
        Action::Export { path } => {
            let kind = ExportKind::from_path(path)
                .ok_or_else(|| anyhow!("{}: unknown export kind (use .json, .csv, .ply or .obj)", path.display()))?;
            Command::Export(kind, path.clone())
        }
        Action::SaveSession { path } => Command::SaveSession(path.clone()),
        Action::View { preset } => Command::View(Preset::parse(preset).ok_or_else(|| anyhow!("unknown view {preset:?}"))?),
        Action::PointColor { mode } => {
            Command::PointColor(PointColor::parse(mode).ok_or_else(|| anyhow!("unknown point colouring {mode:?}"))?)
        }
        Action::BlockColor { mode } => {
            Command::BlockColor(BlockColor::parse(mode).ok_or_else(|| anyhow!("unknown block colouring {mode:?}"))?)
        }
        Action::Click { .. } | Action::Screenshot { .. } | Action::BenchFrames { .. } => {
            bail!("{a:?} needs the headless mode (clicks and screenshots are done through its harness)")
        }
    })
}

/// A JSON report of an app's session: blocks, selection, history, errors, log.
pub fn session_report(app: &App, adapter: &str) -> serde_json::Value {
    let s = &app.session;
    serde_json::json!({
        "adapter": adapter,
        "points": s.scene.as_ref().map_or(0, |sc| sc.len()),
        "clouds": s.inputs.iter().map(|i| i.path.display().to_string()).collect::<Vec<_>>(),
        "catalog": s.catalog.as_ref().map(|c| c.path.display().to_string()),
        "blocks": s.plan.blocks.len(),
        "selection": s.selection,
        "undo": s.history.undo.iter().map(|e| e.label.clone()).collect::<Vec<_>>(),
        "redo": s.history.redo.iter().map(|e| e.label.clone()).collect::<Vec<_>>(),
        "change": s.before.as_ref().and_then(|b| b.change.as_ref().ok()).map(|c| serde_json::to_value(&c.summary).unwrap_or_default()),
        "errors": s.log.iter().filter(|l| l.level == Level::Error).map(|l| l.text.clone()).collect::<Vec<_>>(),
        "log": s.log.iter().map(|l| l.text.clone()).collect::<Vec<_>>(),
    })
}

/// Writes a report atomically.
pub fn write_report(path: &Path, report: &serde_json::Value) -> Result<()> {
    let mut text = serde_json::to_string_pretty(report)?;
    text.push('\n');
    crate::fs::write_bytes_atomic(path, text.as_bytes()).with_context(|| format!("{}", path.display()))
}

/// Runs the headless mode. Returns the number of errors the session logged (failed opens,
/// refused edits, failed exports); the caller decides the exit status.
pub fn run(o: HeadlessOptions) -> Result<usize> {
    let size = if o.size[0] > 0.0 && o.size[1] > 0.0 { o.size } else { [1280.0, 800.0] };
    let start = Instant::now();
    let mut h = Headless::new(size, o.autosave.clone())?;
    h.app().open(&o.open);
    h.settle()?;
    h.harness.render().map_err(|e| anyhow!("rendering failed: {e}"))?;
    // From start (renderer set up, files opened, GPU upload) to the first complete frame.
    h.timings.push(("first_frame_s".into(), start.elapsed().as_secs_f64()));
    for (i, a) in o.actions.iter().enumerate() {
        h.apply(a).with_context(|| format!("script action {} ({a:?})", i + 1))?;
    }
    if let Some(p) = &o.export {
        let kind = ExportKind::from_path(p).unwrap_or(ExportKind::PlanJson);
        h.command(Command::Export(kind, p.clone()))?;
    }
    if let Some(p) = &o.screenshot {
        h.screenshot(p)?;
    }
    let report = h.report();
    if let Some(p) = &o.report {
        write_report(p, &report)?;
    }
    let errors: Vec<String> = h.app().session.log.iter().filter(|l| l.level == Level::Error).map(|l| l.text.clone()).collect();
    for e in &errors {
        eprintln!("error (shown in the app): {e}");
    }
    Ok(errors.len())
}
