//! The desktop app (egui/eframe on wgpu).
//!
//! Split like rerun's viewer: [`state`] holds the session (what is open, the selection, the
//! edit history), [`edit`] the undoable corrections (pure logic), [`viewport`] the 3D view
//! and its wgpu renderer, [`panels`] the menus, table, inspector, legend and log, [`jobs`]
//! the background work. The UI never changes the session directly: widgets (and scripts in
//! the [`headless`] mode) queue [`Command`]s that [`App::ui`] carries out, so the headless
//! mode exercises exactly the code paths of the window.

pub mod autosave;
pub mod compare;
pub mod edit;
pub mod export;
pub mod headless;
pub mod jobs;
pub mod panels;
pub mod recent;
pub mod state;
pub mod viewport;

use self::edit::Edit;
use self::export::ExportKind;
use self::jobs::{Job, JobError, JobOutput, Poll, Reporter};
use self::state::{Level, Session, SessionFile};
use self::viewport::camera::Preset;
use self::viewport::colors::{BlockColor, PointColor};
use self::viewport::Viewport;
use crate::cloud::Input;
use crate::plan::Status;
use glam::{DMat3, DVec3};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// Something the user (or a script) asks the app to do.
#[derive(Clone, Debug)]
pub enum Command {
    /// Open survey files (replaces the clouds).
    OpenClouds(Vec<Input>),
    /// Load a catalog.
    OpenCatalog(PathBuf),
    /// Open a plan (JSON or CSV).
    OpenPlan(PathBuf),
    /// Open an earlier survey's plan to compare the plan under review with.
    OpenBeforePlan(PathBuf),
    /// Stop comparing with an earlier plan.
    CloseBeforePlan,
    /// Open a design section (`blockscan-design/1`) for the placement checks.
    OpenDesign(PathBuf),
    /// Add the blocks of another plan (e.g. `blockscan supplement`'s new blocks) to the plan
    /// under review, as one undoable edit; ids already taken are renumbered.
    ImportBlocks(PathBuf),
    /// Open a session file.
    OpenSession(PathBuf),
    /// Save the session.
    SaveSession(PathBuf),
    /// Run the pipeline on the open clouds.
    RunPipeline,
    /// Detect only these catalog types (empty: all of them).
    DetectTypes(Vec<String>),
    /// Seeded runs of pose and refinement per detection (1 to [`state::MAX_DETECTION_RUNS`]).
    DetectRuns(usize),
    /// Cancel the running job.
    Cancel,
    /// Select a block, or nothing.
    Select(Option<u32>),
    /// Change a block's type (then refit that type from the current pose).
    SetType(u32, String),
    /// Refit a block by ICP from its current pose.
    Snap(u32),
    /// Move a block by a vector (survey frame, m).
    Move(u32, DVec3),
    /// Rotate a block about a world axis through its position (degrees).
    Rotate(u32, DVec3, f64),
    /// Set a block's pose.
    SetPose(u32, DVec3, DMat3),
    /// Delete a block.
    Delete(u32),
    /// Add a block of a type at a survey position.
    Add(String, DVec3),
    /// Mark a block's review status.
    Mark(u32, Status),
    /// Undo the last edit.
    Undo,
    /// Redo the last undone edit.
    Redo,
    /// Export.
    Export(ExportKind, PathBuf),
    /// Camera preset.
    View(Preset),
    /// Frame everything.
    Fit,
    /// Point colouring.
    PointColor(PointColor),
    /// Block colouring.
    BlockColor(BlockColor),
}

type Work = Box<dyn FnOnce(&Reporter) -> Result<JobOutput, JobError> + Send>;

/// The app: session, viewport, panel state, the command queue and background jobs.
pub struct App {
    /// The open session.
    pub session: Session,
    /// The 3D view.
    pub viewport: Viewport,
    /// Table sort/filter and other panel state.
    pub panels: panels::PanelState,
    /// Commands queued by widgets or scripts, carried out at the end of the frame.
    pub commands: Vec<Command>,
    job: Option<Job>,
    pending: VecDeque<(String, Work)>,
    /// Autosave, when enabled.
    pub autosave: Option<autosave::Autosave>,
    /// A session left by a crash, offered for recovery.
    pub recovery: Option<SessionFile>,
    /// Recently opened files (the window keeps them; headless runs do not).
    pub recent: recent::Recent,
    ctx: Option<egui::Context>,
}

/// The bundled sample: clouds and plan (paths in the source tree, checked at run time) and
/// the built-in catalog.
pub fn sample_paths() -> (Vec<Input>, PathBuf, PathBuf) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let inputs = vec![
        Input { path: root.join("samples/sample_uav.ply"), sensor: Some(crate::cloud::Sensor::Uav) },
        Input { path: root.join("samples/sample_mbes.xyz"), sensor: Some(crate::cloud::Sensor::Mbes) },
    ];
    (inputs, PathBuf::from(crate::shipped::CATALOG_NAME), root.join("samples/sample_truth.json"))
}

impl App {
    /// An empty app. `gpu`: whether the viewport renderer was installed.
    pub fn new(gpu: bool) -> App {
        let mut viewport = Viewport::default();
        viewport.gpu = gpu;
        App {
            session: Session::default(),
            viewport,
            panels: panels::PanelState::default(),
            commands: Vec::new(),
            job: None,
            pending: VecDeque::new(),
            autosave: None,
            recovery: None,
            recent: recent::Recent::default(),
            ctx: None,
        }
    }

    /// Whether a job runs or waits.
    pub fn busy(&self) -> bool {
        self.job.is_some() || !self.pending.is_empty() || self.viewport.preparing()
    }

    /// The running job's name and progress.
    pub fn job_progress(&self) -> Option<(&str, &jobs::Progress, bool)> {
        self.job.as_ref().map(|j| (j.name.as_str(), &j.progress, j.cancelling()))
    }

    /// Queues a refit of block `id` on the open scene: ICP from its pose (as `new_type`
    /// when given: a type change), or (`at_point`, a block just added) a full fit around
    /// its position. Without a scene or catalog a type change applies without a refit.
    fn queue_refit(&mut self, id: u32, new_type: Option<String>, at_point: bool) {
        let s = &mut self.session;
        let Some(b) = s.plan.block(id).cloned() else { return };
        let type_name = new_type.clone().unwrap_or_else(|| b.type_name.clone());
        let (Some(scene), Some(catalog)) = (s.scene.clone(), s.catalog.clone()) else {
            if let Some(t) = new_type {
                let e = Edit::set_type(&s.plan, id, &t, &s.type_names());
                s.apply(e);
            }
            s.log(Level::Warn, format!("block {id}: not refitted (open survey clouds and a catalog to fit blocks)"));
            return;
        };
        let request = if at_point {
            jobs::RefitRequest::At { type_name, position: b.position_vec() }
        } else {
            jobs::RefitRequest::Snap { type_name, position: b.position_vec(), rotation: b.rotation_matrix() }
        };
        self.queue_job(format!("fit block {id}"), Box::new(move |r| jobs::refit(scene, catalog, id, request, r)));
    }

    fn queue_job(&mut self, name: impl Into<String>, work: Work) {
        self.pending.push_back((name.into(), work));
    }

    fn pump_jobs(&mut self) {
        if let Some(job) = &mut self.job {
            let mut lines = Vec::new();
            let poll = job.poll(&mut |l| lines.push(l));
            let name = job.name.clone();
            for l in lines {
                self.session.log(Level::Info, l);
            }
            let cancelled = job.cancelling();
            if let Poll::Done(mut result) = poll {
                self.job = None;
                if cancelled && result.is_ok() {
                    // Finished before it saw the request: still dropped, as the user asked.
                    result = Err(JobError::Cancelled);
                }
                match result {
                    Ok(out) => self.take_output(out),
                    Err(JobError::Cancelled) => {
                        self.session.log(Level::Warn, format!("{name}: cancelled; session unchanged"));
                        self.pending.clear();
                    }
                    Err(e) => {
                        self.session.log(Level::Error, format!("{name} failed: {e}; session unchanged"));
                        self.pending.clear();
                    }
                }
            }
        }
        if self.job.is_none()
            && let Some((name, work)) = self.pending.pop_front()
        {
            match Job::spawn(name.clone(), self.ctx.clone(), work) {
                Ok(j) => self.job = Some(j),
                Err(e) => self.session.log(Level::Error, format!("{name}: {e}")),
            }
        }
    }

    fn take_output(&mut self, out: JobOutput) {
        match out {
            JobOutput::Clouds { inputs, scene, sources } => {
                self.remember(recent::Entry::clouds(&inputs));
                for (cloud, s) in scene.clouds.iter().zip(&sources) {
                    if *s != crate::cloud::SensorSource::Given {
                        self.session.log(Level::Info, format!("{}: sensor {} ({})", cloud.path.display(), cloud.sensor, s.describe()));
                    }
                }
                self.session.set_scene(inputs, scene);
            }
            JobOutput::Catalog(c) => self.session.set_catalog(c),
            JobOutput::ImportedBlocks(p, path) => {
                let s = &mut self.session;
                let mut next = s.plan.blocks.iter().map(|b| b.id).max().map_or(0, |m| m + 1);
                let taken: std::collections::HashSet<u32> = s.plan.blocks.iter().map(|b| b.id).collect();
                let mut blocks = s.plan.blocks.clone();
                let mut renumbered = 0;
                for mut b in p.blocks {
                    if taken.contains(&b.id) {
                        b.id = next;
                        next += 1;
                        renumbered += 1;
                    } else {
                        next = next.max(b.id + 1);
                    }
                    blocks.push(b);
                }
                let added = blocks.len() - s.plan.blocks.len();
                let e = Edit::replace_all(&s.plan, blocks, &format!("add {added} blocks from {}", path.display()));
                if s.apply(Ok(e)) {
                    s.log(Level::Info, format!("added {added} blocks from {} ({renumbered} renumbered)", path.display()));
                }
            }
            JobOutput::Design(d) => {
                self.session.log(Level::Info, format!("design section {}: chainage {:.1}–{:.1} m", d.path.display(), d.chainage.0, d.chainage.1));
                self.session.design = Some(d);
                self.session.plan_generation += 1;
            }
            JobOutput::BeforePlan(p, path) => {
                self.session.log(Level::Info, format!("comparing with {} ({} blocks)", path.display(), p.blocks.len()));
                self.session.before = Some(compare::Before::new(p, path));
                self.session.plan_generation += 1;
            }
            JobOutput::Plan(p, path) => {
                self.remember(recent::Entry::Plan { path: path.clone() });
                self.session.set_plan(p, Some(path));
            }
            JobOutput::Refit { id, type_name, label, fit, note } => {
                let s = &mut self.session;
                let changes_type = s.plan.block(id).is_some_and(|b| b.type_name != type_name);
                match fit {
                    Some(f) => {
                        let label = if changes_type { format!("set type of block {id} to {type_name} (refitted)") } else { label };
                        let e = Edit::refit(&s.plan, id, &f.type_name, f.position, f.rotation, f.fitness, f.rmse, f.points as u64, label);
                        s.apply(e);
                    }
                    None => {
                        if changes_type {
                            let e = Edit::set_type(&s.plan, id, &type_name, &s.type_names());
                            s.apply(e);
                        }
                        s.log(Level::Warn, format!("{label}: {}", note.unwrap_or_default()));
                    }
                }
            }
            JobOutput::Pipeline(out) => {
                let found = out.plan.as_ref().map_or(0, |p| p.blocks.len());
                self.session.log(
                    Level::Info,
                    format!("pipeline finished: statistics for {} clouds, {found} blocks detected", out.density.len()),
                );
                if let Some(plan) = out.plan {
                    // One undoable step, so that a run never costs the blocks under review.
                    let e = Edit::replace_all(&self.session.plan, plan.blocks, "blocks from the pipeline run");
                    self.session.apply(Ok(e));
                }
            }
        }
    }

    fn remember(&mut self, e: recent::Entry) {
        if let Err(err) = self.recent.push(e) {
            self.session.log(Level::Warn, format!("recent files not saved: {err}"));
        }
    }

    /// Queues opening the bundled sample (clouds, catalog, truth plan as the fitted blocks).
    pub fn open_sample(&mut self) {
        let (inputs, catalog, plan) = sample_paths();
        self.commands.push(Command::OpenClouds(inputs));
        self.commands.push(Command::OpenCatalog(catalog));
        self.commands.push(Command::OpenPlan(plan));
    }

    /// Carries out one command.
    pub fn execute(&mut self, c: Command) {
        let s = &mut self.session;
        match c {
            Command::OpenClouds(inputs) => self.queue_job("open clouds", Box::new(move |r| jobs::open_clouds(inputs, r))),
            Command::OpenCatalog(p) => self.queue_job("open catalog", Box::new(move |r| jobs::open_catalog(p, r))),
            Command::OpenPlan(p) => self.queue_job("open plan", Box::new(move |r| jobs::open_plan(p, r))),
            Command::OpenBeforePlan(p) => self.queue_job("open before plan", Box::new(move |r| jobs::open_before_plan(p, r))),
            Command::ImportBlocks(p) => self.queue_job("add blocks from a plan", Box::new(move |r| jobs::open_imported_blocks(p, r))),
            Command::OpenDesign(p) => self.queue_job("open design", Box::new(move |r| jobs::open_design(p, r))),
            Command::CloseBeforePlan => {
                self.session.before = None;
                self.session.plan_generation += 1;
            }
            Command::OpenSession(p) => match SessionFile::read(&p) {
                Ok(f) => {
                    self.remember(recent::Entry::Session { path: p.clone() });
                    self.restore(f);
                }
                Err(e) => s.log(Level::Error, format!("{e:#}")),
            },
            Command::SaveSession(p) => match s.to_file().write(&p) {
                Ok(()) => s.log(Level::Info, format!("saved session to {}", p.display())),
                Err(e) => s.log(Level::Error, format!("{e:#}")),
            },
            Command::RunPipeline => match (s.scene.clone(), s.detection_types()) {
                (Some(scene), Ok(types)) => {
                    let catalog = s.catalog.clone();
                    let runs = s.detection_runs;
                    self.queue_job("run pipeline", Box::new(move |r| jobs::run_pipeline(scene, catalog, types, runs, r)))
                }
                (None, _) => s.log(Level::Error, "run pipeline: open survey clouds first"),
                (_, Err(e)) => s.log(Level::Error, format!("run pipeline: {e}")),
            },
            Command::DetectRuns(runs) => {
                if (1..=state::MAX_DETECTION_RUNS).contains(&runs) {
                    s.detection_runs = runs;
                    s.log(Level::Info, format!("detection: {runs} seeded run{}", if runs == 1 { "" } else { "s" }));
                } else {
                    s.log(Level::Error, format!("detection runs: {runs} is not between 1 and {}", state::MAX_DETECTION_RUNS));
                }
            }
            Command::DetectTypes(types) => {
                let known: Vec<String> = s.catalog.as_ref().map(|c| c.blocks.iter().map(|b| b.name.clone()).collect()).unwrap_or_default();
                match types.iter().find(|t| !known.contains(t)) {
                    Some(t) => s.log(Level::Error, format!("detect types: {t:?} is not a type of the open catalog")),
                    None => {
                        s.excluded_types = if types.is_empty() { Default::default() } else { known.into_iter().filter(|k| !types.contains(k)).collect() };
                        s.log(Level::Info, if types.is_empty() { "detect types: all of the catalog".to_string() } else { format!("detect types: {}", types.join(", ")) });
                    }
                }
            }
            Command::Cancel => {
                self.pending.clear();
                if let Some(j) = &self.job {
                    j.cancel();
                }
            }
            Command::Select(id) => s.select(id),
            Command::SetType(id, t) => {
                // Checked now, applied with its refit as one undo step when the fit is back.
                match Edit::set_type(&s.plan, id, &t, &s.type_names()) {
                    Ok(_) => self.queue_refit(id, Some(t), false),
                    Err(e) => s.log(Level::Error, format!("edit refused: {e}")),
                }
            }
            Command::Snap(id) => self.queue_refit(id, None, false),
            Command::Move(id, d) => {
                let e = Edit::translate(&s.plan, id, d);
                s.apply(e);
            }
            Command::Rotate(id, axis, deg) => {
                let e = Edit::rotate(&s.plan, id, axis, deg);
                s.apply(e);
            }
            Command::SetPose(id, p, r) => {
                let e = Edit::set_pose(&s.plan, id, p, r);
                s.apply(e);
            }
            Command::Delete(id) => {
                let e = Edit::delete(&s.plan, id);
                s.apply(e);
            }
            Command::Add(t, p) => {
                let known = s.type_names();
                if !known.is_empty() && !known.contains(&t) {
                    s.log(Level::Error, format!("add: unknown block type {t:?}"));
                } else {
                    let id = edit::next_id(&s.plan);
                    let e = Edit::add(&s.plan, crate::plan::Block::new(id, t, p, DMat3::IDENTITY));
                    if s.apply(e) {
                        s.select(Some(id));
                        self.queue_refit(id, None, true);
                    }
                }
            }
            Command::Mark(id, st) => {
                let e = Edit::set_status(&s.plan, id, st);
                s.apply(e);
            }
            Command::Undo => s.undo(),
            Command::Redo => s.redo(),
            Command::Export(kind, path) => match export::export(s, kind, &path) {
                Ok(m) => s.log(Level::Info, m),
                Err(e) => s.log(Level::Error, format!("export failed: {e:#}")),
            },
            Command::View(p) => self.viewport.preset(&self.session, p),
            Command::Fit => self.viewport.fit(&self.session),
            Command::PointColor(m) => self.viewport.point_color = m,
            Command::BlockColor(m) => self.viewport.block_color = m,
        }
    }

    /// Restores a saved or recovered session: the plan and history now, files in the background.
    pub fn restore(&mut self, f: SessionFile) {
        // Whatever was being opened would overwrite the restored session.
        self.pending.clear();
        if let Some(j) = &self.job {
            j.cancel();
        }
        let inputs = f.inputs();
        let catalog = f.catalog.clone();
        self.session.set_plan(f.plan, f.plan_path);
        self.session.history = f.history;
        self.session.select(f.selection);
        self.session.excluded_types = f.excluded_types;
        self.session.detection_runs = f.detection_runs.clamp(1, state::MAX_DETECTION_RUNS);
        if !inputs.is_empty() {
            self.execute(Command::OpenClouds(inputs));
        }
        if let Some(c) = catalog {
            self.execute(Command::OpenCatalog(c));
        }
        self.session.log(Level::Info, "session restored");
    }

    /// Takes files dropped on the window: clouds, or a plan / catalog / session by extension.
    fn dropped(&mut self, paths: Vec<PathBuf>) {
        let mut clouds = Vec::new();
        for p in paths {
            let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_ascii_lowercase();
            if ext == "toml" {
                self.commands.push(Command::OpenCatalog(p));
            } else if name.ends_with(".session.json") {
                self.commands.push(Command::OpenSession(p));
            } else if ext == "json" {
                self.commands.push(Command::OpenPlan(p));
            } else {
                clouds.push(Input { path: p, sensor: None });
            }
        }
        if !clouds.is_empty() {
            self.commands.push(Command::OpenClouds(clouds));
        }
    }

    /// One frame: jobs, shortcuts, panels, viewport, then the queued commands and autosave.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        if self.ctx.is_none() {
            self.ctx = Some(ui.ctx().clone());
        }
        self.pump_jobs();
        let dropped: Vec<PathBuf> = ui.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).collect());
        if !dropped.is_empty() {
            self.dropped(dropped);
        }
        self.shortcuts(ui);
        let s = &mut self.session;
        if let Some(before) = s.before.as_mut() {
            before.refresh(&s.plan, s.catalog.as_deref(), s.plan_generation);
        }
        panels::top_ui(self, ui);
        panels::bottom_ui(self, ui);
        panels::left_ui(self, ui);
        panels::right_ui(self, ui);
        egui::CentralPanel::default().frame(egui::Frame::NONE).show(ui, |ui| {
            let out = self.viewport.ui(ui, &self.session);
            if let Some(hit) = out.clicked {
                self.commands.push(Command::Select(hit));
            }
            panels::gizmo_ui(self, ui);
        });
        panels::recovery_ui(self, ui);
        let commands = std::mem::take(&mut self.commands);
        let had_edits = !commands.is_empty();
        for c in commands {
            self.execute(c);
        }
        self.pump_jobs();
        if self.busy() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(50));
        }
        let pointer_down = ui.input(|i| i.pointer.any_down());
        if let Some(a) = &mut self.autosave
            && let Some(Err(e)) = a.tick(&mut self.session, had_edits && !pointer_down)
        {
            self.session.log(Level::Error, format!("autosave failed: {e:#}"));
        }
    }

    fn shortcuts(&mut self, ui: &egui::Ui) {
        if ui.ctx().egui_wants_keyboard_input() {
            return;
        }
        use egui::{Key, KeyboardShortcut, Modifiers};
        let redo = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
        let undo = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
        let (do_redo, do_undo, del, fit, add) = ui.ctx().input_mut(|i| {
            let r = i.consume_shortcut(&redo);
            let u = i.consume_shortcut(&undo);
            let d = i.key_pressed(Key::Delete);
            let f = i.key_pressed(Key::F) && i.modifiers.is_none();
            let a = i.key_pressed(Key::A) && i.modifiers.is_none();
            (r, u, d, f, a)
        });
        // A: add a missed block at the point under the cursor, of the type chosen for new blocks.
        if add {
            match (self.viewport.hovered_point, self.panels.new_block_type(&self.session)) {
                (Some(p), Some(t)) => self.commands.push(Command::Add(t, p)),
                (None, _) => self.session.log(Level::Warn, "add block: hover over a point of the cloud first"),
                (_, None) => self.session.log(Level::Warn, "add block: open a catalog first"),
            }
        }
        if do_redo {
            self.commands.push(Command::Redo);
        } else if do_undo {
            self.commands.push(Command::Undo);
        }
        if del && let Some(id) = self.session.selection {
            self.commands.push(Command::Delete(id));
        }
        if fit {
            self.commands.push(Command::Fit);
        }
    }
}

/// Scripted actions for the real window (tests under Xvfb): applied one by one whenever no
/// job runs, through the same command queue as the widgets.
#[derive(Debug, Default)]
pub struct WindowScript {
    /// Actions still to do.
    pub actions: VecDeque<headless::Action>,
    /// Report written when the script is done.
    pub report: Option<PathBuf>,
    /// Close the window when done.
    pub exit_when_done: bool,
    done: bool,
}

impl WindowScript {
    /// A script.
    pub fn new(actions: Vec<headless::Action>, report: Option<PathBuf>, exit_when_done: bool) -> WindowScript {
        WindowScript { actions: actions.into(), report, exit_when_done, done: false }
    }
}

/// eframe shell: the window, the wgpu renderer, autosave and recovery.
pub struct WindowApp {
    /// The app.
    pub app: App,
    /// A script, when one was given.
    pub script: Option<WindowScript>,
}

impl WindowApp {
    fn drive_script(&mut self, ui: &egui::Ui, frame: &eframe::Frame) {
        let Some(script) = &mut self.script else { return };
        if script.done || self.app.busy() || !self.app.commands.is_empty() {
            return;
        }
        ui.ctx().request_repaint();
        if let Some(a) = script.actions.pop_front() {
            match headless::command_for(&self.app, &a) {
                Ok(c) => self.app.commands.push(c),
                Err(e) => self.app.session.log(Level::Error, format!("script: {e:#}")),
            }
            return;
        }
        script.done = true;
        if let Some(p) = &script.report {
            let adapter = frame.wgpu_render_state().map(|rs| rs.adapter.get_info().name).unwrap_or_default();
            if let Err(e) = headless::write_report(p, &headless::session_report(&self.app, &adapter)) {
                self.app.session.log(Level::Error, format!("report: {e:#}"));
            }
        }
        if script.exit_when_done {
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }
}

impl eframe::App for WindowApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.app.ui(ui);
        self.drive_script(ui, frame);
    }

    fn on_exit(&mut self) {
        if let Some(a) = &self.app.autosave
            && self.app.session.unsaved_edits == 0
            && let Err(e) = a.clear()
        {
            eprintln!("could not remove the autosave file {}: {e}", a.path.display());
        }
    }
}

/// What to open when the window starts.
#[derive(Clone, Debug, Default)]
pub struct OpenOptions {
    /// Clouds.
    pub clouds: Vec<Input>,
    /// Catalog.
    pub catalog: Option<PathBuf>,
    /// Plan.
    pub plan: Option<PathBuf>,
    /// A session file.
    pub session: Option<PathBuf>,
    /// Open the bundled sample when nothing else is given.
    pub sample_if_empty: bool,
}

impl App {
    /// Queues what `o` asks to open.
    pub fn open(&mut self, o: &OpenOptions) {
        if let Some(s) = &o.session {
            self.commands.push(Command::OpenSession(s.clone()));
            return;
        }
        if o.clouds.is_empty() && o.catalog.is_none() && o.plan.is_none() {
            if o.sample_if_empty {
                self.open_sample();
            }
            return;
        }
        if !o.clouds.is_empty() {
            self.commands.push(Command::OpenClouds(o.clouds.clone()));
        }
        // Clouds or a plan without a catalog are read with the built-in one.
        let catalog = o.catalog.clone().unwrap_or_else(|| PathBuf::from(crate::shipped::CATALOG_NAME));
        self.commands.push(Command::OpenCatalog(catalog));
        if let Some(p) = &o.plan {
            self.commands.push(Command::OpenPlan(p.clone()));
        }
    }
}

/// Opens the app window (blocks until it is closed).
pub fn run_window(open: OpenOptions, script: Option<WindowScript>) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1400.0, 900.0]).with_title("blockscan"),
        renderer: eframe::Renderer::Wgpu,
        // The viewport renderer blits into egui's pass: one sample, no depth buffer.
        multisampling: 0,
        depth_buffer: 0,
        ..Default::default()
    };
    eframe::run_native(
        "blockscan",
        options,
        Box::new(move |cc| {
            let (gpu, cpu) = match &cc.wgpu_render_state {
                Some(rs) => {
                    viewport::renderer::install(rs);
                    (true, rs.adapter.get_info().device_type == egui_wgpu::wgpu::DeviceType::Cpu)
                }
                None => (false, false),
            };
            let mut app = App::new(gpu);
            app.viewport.set_software_renderer(cpu);
            if cpu {
                app.session.log(
                    Level::Warn,
                    format!("software renderer: at most {} points drawn", viewport::SOFTWARE_STILL_BUDGET),
                );
            }
            if let Some(path) = autosave::Autosave::default_path() {
                match autosave::Autosave::leftover(&path) {
                    Some(Ok(f)) => app.recovery = Some(f),
                    Some(Err(e)) => app.session.log(Level::Warn, format!("autosave not readable: {e:#}")),
                    None => {}
                }
                app.recent = recent::Recent::load(path.with_file_name("recent.json"));
                app.autosave = Some(autosave::Autosave::new(path));
            }
            app.open(&open);
            Ok(Box::new(WindowApp { app, script }))
        }),
    )
    .map_err(|e| anyhow::anyhow!("could not open the window: {e}"))
}
