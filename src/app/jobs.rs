//! Background jobs: opening files and running the pipeline off the UI thread.
//!
//! A job is a closure run on its own thread with a [`Reporter`]: it names each stage,
//! reports progress within it, writes log lines and checks for cancellation. The UI polls
//! [`Job::poll`] once per frame, so it never blocks; results are [`JobOutput`]s the session
//! takes in when they arrive. A failed or cancelled job changes nothing in the session.

use crate::catalog::Catalog;
use crate::cloud::{Input, PlanDensity, Scene, SensorSource};
use crate::plan::Plan;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::Arc;

/// What a finished job hands to the session.
#[derive(Debug)]
pub enum JobOutput {
    /// Survey files read into a scene (replaces the open clouds).
    Clouds {
        /// The files as asked for.
        inputs: Vec<Input>,
        /// The scene.
        scene: Scene,
        /// How each file's sensor was chosen.
        sources: Vec<SensorSource>,
    },
    /// A catalog loaded.
    Catalog(Catalog),
    /// A plan read from a file.
    Plan(Plan, PathBuf),
    /// An earlier survey's plan read from a file, to compare with.
    BeforePlan(Plan, PathBuf),
    /// A plan whose blocks are to be added to the plan under review.
    ImportedBlocks(Plan, PathBuf),
    /// A design section read from a file.
    Design(crate::design::Design),
    /// A pipeline run's results.
    Pipeline(PipelineOutput),
    /// A block refitted (snap, type change, added block).
    Refit {
        /// The block.
        id: u32,
        /// The type asked for (a type change when it differs from the block's).
        type_name: String,
        /// What was done, for the undo menu.
        label: String,
        /// The fit (position in the survey frame); `None` when it could not be made.
        fit: Option<Box<crate::pipeline::snap::Snapped>>,
        /// Why there is no fit.
        note: Option<String>,
    },
}

/// How a block is to be refitted.
#[derive(Clone, Debug)]
pub enum RefitRequest {
    /// ICP of `type_name` from the given pose (survey frame).
    Snap {
        /// Type to fit.
        type_name: String,
        /// Start position.
        position: glam::DVec3,
        /// Start rotation.
        rotation: glam::DMat3,
    },
    /// A full fit of `type_name` at a survey position.
    At {
        /// Type to fit.
        type_name: String,
        /// Where the user clicked.
        position: glam::DVec3,
    },
}

/// Refits block `id` on the open scene (see [`RefitRequest`]); the PPF model comes from the
/// user cache (built once per type). A fit that cannot be made is not an error: the output
/// says why, and a type change still applies.
pub fn refit(scene: Arc<Scene>, catalog: Arc<Catalog>, id: u32, request: RefitRequest, r: &Reporter) -> Result<JobOutput, JobError> {
    use crate::pipeline::snap::{fit_at, snap};
    let (type_name, label) = match &request {
        RefitRequest::Snap { type_name, .. } => (type_name.clone(), format!("fit block {id} ({type_name}) to the points")),
        RefitRequest::At { type_name, .. } => (type_name.clone(), format!("fit added block {id} ({type_name})")),
    };
    let none = |note: String| Ok(JobOutput::Refit { id, type_name: type_name.clone(), label: label.clone(), fit: None, note: Some(note) });
    r.stage(0, 2, "PPF model");
    let params = crate::pose::ModelParams::default();
    let models = match crate::pose::batch::load_models(&catalog, Some(std::slice::from_ref(&type_name)), &params, &crate::pose::batch::default_cache_dir()) {
        Ok(m) => m,
        Err(e) => return none(format!("no PPF model: {e:#}")),
    };
    let Some(model) = models.first() else { return none(format!("no PPF model for {type_name}")) };
    r.check_cancel()?;
    r.stage(1, 2, "fit");
    let (points, sensor) = crate::pipeline::survey_points(&scene);
    let Some(survey) = crate::pipeline::refine::Survey::new(&points, &sensor) else { return none("the scene has no points".into()) };
    let local = |p: glam::DVec3| p - scene.origin;
    let found = match request {
        RefitRequest::Snap { position, rotation, .. } => snap(&survey, model, rotation, local(position)),
        RefitRequest::At { position, .. } => fit_at(&survey, &[model], local(position).as_vec3(), id as u64),
    };
    let Some(mut fit) = found else { return none("too few points near the block to fit it".into()) };
    fit.position += scene.origin;
    r.log(format!("{label}: fitness {:.3}, rmse {:.1} mm over {} points", fit.fitness, 1000.0 * fit.rmse, fit.points));
    Ok(JobOutput::Refit { id, type_name, label, fit: Some(Box::new(fit)), note: None })
}

/// What the pipeline run produced (the stages that exist today).
#[derive(Debug, Default)]
pub struct PipelineOutput {
    /// Plan-area density of each cloud, in scene order.
    pub density: Vec<(PathBuf, PlanDensity)>,
    /// A plan, when a stage produced one (none yet: detection is not implemented).
    pub plan: Option<Plan>,
}

/// Why a job ended without output.
#[derive(Debug, Clone, PartialEq)]
pub enum JobError {
    /// The user cancelled it.
    Cancelled,
    /// It failed; the message names the file or stage.
    Failed(String),
    /// Its thread panicked (a bug); the session is untouched.
    Panicked,
}

impl std::fmt::Display for JobError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JobError::Cancelled => f.write_str("cancelled"),
            JobError::Failed(m) => f.write_str(m),
            JobError::Panicked => f.write_str("internal error (the job's thread panicked)"),
        }
    }
}

impl From<anyhow::Error> for JobError {
    fn from(e: anyhow::Error) -> Self {
        JobError::Failed(format!("{e:#}"))
    }
}

enum Message {
    Stage { index: usize, count: usize, name: String },
    Fraction(f32),
    Log(String),
}

/// Handed to a job's closure: reports progress and tells about cancellation.
pub struct Reporter {
    tx: Sender<Message>,
    cancel: Arc<AtomicBool>,
    repaint: Option<egui::Context>,
}

impl Reporter {
    fn send(&self, m: Message) {
        // The receiver is gone only when the job was dropped; then nobody listens.
        let _ = self.tx.send(m);
        if let Some(ctx) = &self.repaint {
            ctx.request_repaint();
        }
    }

    /// Starts stage `index` (0-based) of `count`.
    pub fn stage(&self, index: usize, count: usize, name: impl Into<String>) {
        self.send(Message::Stage { index, count, name: name.into() });
    }

    /// Progress within the current stage, 0..=1.
    pub fn fraction(&self, f: f32) {
        self.send(Message::Fraction(f.clamp(0.0, 1.0)));
    }

    /// A line for the log panel.
    pub fn log(&self, line: impl Into<String>) {
        self.send(Message::Log(line.into()));
    }

    /// `Err(Cancelled)` once the user asked to cancel; call between units of work.
    pub fn check_cancel(&self) -> Result<(), JobError> {
        if self.cancel.load(Ordering::Relaxed) { Err(JobError::Cancelled) } else { Ok(()) }
    }
}

/// Where a job stands, for the progress bar.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Progress {
    /// Current stage name.
    pub stage: String,
    /// Current stage, 0-based.
    pub index: usize,
    /// Number of stages.
    pub count: usize,
    /// Progress within the stage.
    pub fraction: f32,
}

impl Progress {
    /// Overall progress 0..=1.
    pub fn overall(&self) -> f32 {
        if self.count == 0 { 0.0 } else { (self.index as f32 + self.fraction) / self.count as f32 }
    }
}

/// What [`Job::poll`] returns.
pub enum Poll {
    /// Still running.
    Running,
    /// Finished: its result.
    Done(Result<JobOutput, JobError>),
}

/// A running job.
pub struct Job {
    /// What it does, for the UI ("open clouds", "run pipeline").
    pub name: String,
    /// Its progress so far.
    pub progress: Progress,
    cancel: Arc<AtomicBool>,
    rx: Receiver<Message>,
    thread: Option<std::thread::JoinHandle<Result<JobOutput, JobError>>>,
}

impl Job {
    /// Runs `work` on a new thread. `repaint` (the egui context) is woken on each report.
    pub fn spawn<F>(name: impl Into<String>, repaint: Option<egui::Context>, work: F) -> Result<Job, JobError>
    where
        F: FnOnce(&Reporter) -> Result<JobOutput, JobError> + Send + 'static,
    {
        let name = name.into();
        let (tx, rx) = mpsc::channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let reporter = Reporter { tx, cancel: cancel.clone(), repaint };
        let thread = std::thread::Builder::new()
            .name(format!("blockscan job: {name}"))
            .spawn(move || {
                let r = work(&reporter);
                if let Some(ctx) = &reporter.repaint {
                    ctx.request_repaint();
                }
                r
            })
            .map_err(|e| JobError::Failed(format!("could not start a thread: {e}")))?;
        Ok(Job { name, progress: Progress::default(), cancel, rx, thread: Some(thread) })
    }

    /// Asks the job to stop at its next check.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Whether cancel was asked for.
    pub fn cancelling(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Takes in reports (log lines go to `log`) and, once the thread has ended, its result.
    pub fn poll(&mut self, log: &mut dyn FnMut(String)) -> Poll {
        loop {
            match self.rx.try_recv() {
                Ok(Message::Stage { index, count, name }) => {
                    self.progress = Progress { stage: name, index, count, fraction: 0.0 };
                }
                Ok(Message::Fraction(f)) => self.progress.fraction = f,
                Ok(Message::Log(line)) => log(line),
                Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => break,
            }
        }
        if self.thread.as_ref().is_some_and(|t| t.is_finished()) {
            let result = match self.thread.take().map(|t| t.join()) {
                Some(Ok(r)) => r,
                Some(Err(_)) | None => Err(JobError::Panicked),
            };
            // Reports sent just before the end.
            while let Ok(m) = self.rx.try_recv() {
                if let Message::Log(line) = m {
                    log(line);
                }
            }
            return Poll::Done(result);
        }
        Poll::Running
    }
}

/// Reads survey files (the "open" job).
pub fn open_clouds(inputs: Vec<Input>, r: &Reporter) -> Result<JobOutput, JobError> {
    r.stage(0, 1, "read clouds");
    let names: Vec<String> = inputs.iter().map(|i| i.path.display().to_string()).collect();
    r.log(format!("reading {}", names.join(", ")));
    let start = std::time::Instant::now();
    let (scene, sources) = Scene::read(&inputs).map_err(|e| JobError::Failed(e.to_string()))?;
    r.check_cancel()?;
    r.fraction(1.0);
    r.log(format!("read {} points in {} clouds ({:.2} s)", scene.len(), scene.clouds.len(), start.elapsed().as_secs_f64()));
    Ok(JobOutput::Clouds { inputs, scene, sources })
}

/// Loads a catalog (the "open catalog" job).
pub fn open_catalog(path: PathBuf, r: &Reporter) -> Result<JobOutput, JobError> {
    r.stage(0, 1, "load catalog");
    let c = crate::shipped::load_catalog(Some(&path)).map_err(|e| JobError::Failed(e.to_string()))?;
    r.log(format!("catalog {}: {} block types", path.display(), c.blocks.len()));
    Ok(JobOutput::Catalog(c))
}

/// Reads an earlier survey's plan, JSON or CSV by extension (the "open before plan" job).
pub fn open_before_plan(path: PathBuf, r: &Reporter) -> Result<JobOutput, JobError> {
    match open_plan(path, r)? {
        JobOutput::Plan(plan, path) => Ok(JobOutput::BeforePlan(plan, path)),
        other => Ok(other),
    }
}

/// Reads a design section (the "open design" job).
pub fn open_design(path: PathBuf, r: &Reporter) -> Result<JobOutput, JobError> {
    r.stage(0, 1, "read design");
    let d = crate::design::Design::read(&path).map_err(|e| JobError::Failed(e.to_string()))?;
    Ok(JobOutput::Design(d))
}

/// Reads a plan whose blocks are to be added to the plan under review.
pub fn open_imported_blocks(path: PathBuf, r: &Reporter) -> Result<JobOutput, JobError> {
    match open_plan(path, r)? {
        JobOutput::Plan(plan, path) => {
            for line in supplement_summary_lines(&path) {
                r.log(line);
            }
            Ok(JobOutput::ImportedBlocks(plan, path))
        }
        other => Ok(other),
    }
}

/// What the `summary` of a supplemental plan (`blockscan supplement`'s JSON) says is still
/// missing: one line for the count and one per 5 m bin that still lacks blocks; nothing for a
/// file without a summary (any other plan).
fn supplement_summary_lines(path: &std::path::Path) -> Vec<String> {
    let Some(summary) = std::fs::read_to_string(path)
        .ok()
        .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
        .and_then(|json| json.get("summary").cloned())
    else {
        return Vec::new();
    };
    let count = summary.get("count").and_then(|c| c.as_u64()).unwrap_or(0);
    let type_name = summary.get("type").and_then(|t| t.as_str()).unwrap_or("?");
    let mut lines = vec![format!("supplement: {count} new blocks of {type_name}")];
    let bins = summary.get("per_5m").and_then(|b| b.as_array()).cloned().unwrap_or_default();
    let lacking: Vec<String> = bins
        .iter()
        .filter_map(|b| {
            let still = b.get("still_lacking")?.as_f64()?;
            (still >= 0.5).then(|| {
                let from = b.get("from_m").and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
                let to = b.get("to_m").and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
                format!("supplement: chainage {from:.1}–{to:.1} m still lacks {still:.0} blocks of the design packing (no room or no drop came to rest there)")
            })
        })
        .collect();
    if lacking.is_empty() && bins.iter().any(|b| b.get("still_lacking").is_some()) {
        lines.push("supplement: every 5 m of chainage holds the design packing".into());
    }
    lines.extend(lacking);
    lines
}

/// Reads a plan, JSON or CSV by extension (the "open plan" job).
pub fn open_plan(path: PathBuf, r: &Reporter) -> Result<JobOutput, JobError> {
    r.stage(0, 1, "read plan");
    let is_csv = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let plan = if is_csv { crate::plan::read_plan_csv(&path) } else { crate::plan::read_plan(&path) }
        .map_err(|e| JobError::Failed(e.to_string()))?;
    r.log(format!("plan {}: {} blocks", path.display(), plan.blocks.len()));
    Ok(JobOutput::Plan(plan, path))
}

/// The pipeline on the open scene: (1) cloud statistics, then [`crate::pipeline::detect`]
/// — (2) segmentation by the built-in network and (3) pose and type by PPF + ICP — the same function as
/// `blockscan detect`. Without a catalog only the statistics run.
pub fn run_pipeline(scene: Arc<Scene>, catalog: Option<Arc<Catalog>>, types: Option<Vec<String>>, runs: usize, r: &Reporter) -> Result<JobOutput, JobError> {
    use crate::pipeline::{DetectOptions, Segmentation, Stage};
    use std::sync::atomic::AtomicU8;
    const STAGES: usize = 3;
    let mut out = PipelineOutput::default();
    r.stage(0, STAGES, "cloud statistics");
    let n = scene.clouds.len().max(1);
    for (i, cloud) in scene.clouds.iter().enumerate() {
        r.check_cancel()?;
        let d = crate::cloud::plan_density(cloud);
        r.log(format!(
            "{} ({}): {} points, {:.0} points/m² over {:.0} m² occupied ({} m cells)",
            cloud.path.display(),
            cloud.sensor,
            cloud.len(),
            d.per_m2,
            d.area_m2,
            d.cell_m
        ));
        out.density.push((cloud.path.clone(), d));
        r.fraction((i + 1) as f32 / n as f32);
    }
    r.check_cancel()?;
    let Some(catalog) = catalog else {
        r.log("detection skipped: open a block catalog first");
        return Ok(JobOutput::Pipeline(out));
    };
    let model = crate::shipped::ModelSource::BuiltIn;
    r.log(format!("segmentation: {} network ({})", model.name(), model.hash().unwrap_or_default()));
    let segmentation = Segmentation::Network(model);
    if runs > 1 {
        r.log(format!("pose and refinement: {runs} seeded runs, merged"));
    }
    let options = DetectOptions {
        segmentation,
        types,
        screen_types: true,
        model_cache: crate::pose::batch::default_cache_dir(),
        seed: 1,
        min_points: 50,
        refine: Some(Default::default()),
        clustering: None,
        runs,
    };
    r.stage(1, STAGES, "segment blocks");
    let current = AtomicU8::new(1);
    let progress = |stage: Stage, f: f32| {
        let index = if stage == Stage::Segment { 1 } else { 2 };
        if current.swap(index, Ordering::Relaxed) != index {
            r.stage(index as usize, STAGES, if index == 1 { "segment blocks" } else { "fit poses and types" });
        }
        r.fraction(f);
    };
    let catalog_ref = catalog.path.display().to_string();
    // The survey conditioned on a copy, as `blockscan detect` does: the open scene stays as read.
    let aligned = crate::pipeline::needs_conditioning(&scene).then(|| {
        let mut copy = (*scene).clone();
        for (_, line) in crate::pipeline::condition_survey(&mut copy, crate::pipeline::Conditioning::default()) {
            r.log(line);
        }
        copy
    });
    let d = crate::pipeline::detect(aligned.as_ref().unwrap_or(&scene), &catalog, &catalog_ref, &options, &progress, &r.cancel).map_err(|e| {
        if r.cancel.load(Ordering::Relaxed) { JobError::Cancelled } else { JobError::Failed(format!("detect: {e:#}")) }
    })?;
    r.log(format!(
        "detect: {} segments, {} blocks ({:.1} s segmenting, {:.1} s models, {:.1} s pose)",
        d.segments,
        d.plan.blocks.len(),
        d.times.segment.as_secs_f64(),
        d.times.models.as_secs_f64(),
        d.times.pose.as_secs_f64()
    ));
    if let Some(screen) = &d.screen {
        r.log(screen.summary("Pipeline ▸ Block types to choose"));
    }
    for s in d.skipped.iter().take(20) {
        r.log(format!("  skipped: {s}"));
    }
    out.plan = Some(d.plan);
    Ok(JobOutput::Pipeline(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wait(mut job: Job) -> (Result<JobOutput, JobError>, Vec<String>) {
        let mut log = Vec::new();
        loop {
            if let Poll::Done(r) = job.poll(&mut |l| log.push(l)) {
                return (r, log);
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    #[test]
    fn a_job_reports_and_returns() {
        let job = Job::spawn("t", None, |r| {
            r.stage(0, 2, "a");
            r.log("hello");
            Ok(JobOutput::Pipeline(PipelineOutput::default()))
        })
        .unwrap();
        let (res, log) = wait(job);
        assert!(matches!(res, Ok(JobOutput::Pipeline(_))));
        assert_eq!(log, vec!["hello".to_string()]);
    }

    #[test]
    fn cancel_stops_a_job() {
        let job = Job::spawn("t", None, |r| loop {
            r.check_cancel()?;
            std::thread::sleep(std::time::Duration::from_millis(1));
        })
        .unwrap();
        job.cancel();
        assert_eq!(wait(job).0.err(), Some(JobError::Cancelled));
    }

    #[test]
    fn a_panicking_job_is_an_error_not_a_crash() {
        let job = Job::spawn("t", None, |_| -> Result<JobOutput, JobError> { panic!("bug") }).unwrap();
        assert_eq!(wait(job).0.err(), Some(JobError::Panicked));
    }

    #[test]
    fn a_missing_file_fails_with_its_name() {
        let inputs = vec![Input { path: PathBuf::from("/nonexistent/x.ply"), sensor: None }];
        let job = Job::spawn("open", None, move |r| open_clouds(inputs, r)).unwrap();
        match wait(job).0 {
            Err(JobError::Failed(m)) => assert!(m.contains("/nonexistent/x.ply"), "{m}"),
            other => panic!("{other:?}"),
        }
    }
}
