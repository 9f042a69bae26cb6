//! The session: what is open (clouds, catalog, plan), the selection, the edit history and
//! the log. Pure state and logic; the panels and the viewport read it every frame.

use super::edit::{Edit, EditError, History};
use crate::catalog::Catalog;
use crate::cloud::{Input, Scene, Sensor};
use crate::plan::Plan;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Format tag of session files.
pub const SESSION_FORMAT: &str = "blockscan-session/1";

/// How serious a log line is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Progress and results.
    Info,
    /// Something the user should look at.
    Warn,
    /// Something failed (the session is unchanged).
    Error,
}

/// One line of the log panel.
#[derive(Clone, Debug, PartialEq)]
pub struct LogLine {
    /// Severity.
    pub level: Level,
    /// The text.
    pub text: String,
}

/// The open session.
pub struct Session {
    /// The survey files the clouds came from (with the sensor chosen for each).
    pub inputs: Vec<Input>,
    /// The open clouds, if any.
    pub scene: Option<Arc<Scene>>,
    /// The catalog, if loaded.
    pub catalog: Option<Arc<Catalog>>,
    /// The plan being reviewed (empty when none is open).
    pub plan: Plan,
    /// Where the plan came from or was last exported to.
    pub plan_path: Option<PathBuf>,
    /// The selected block.
    pub selection: Option<u32>,
    /// Undo / redo.
    pub history: History,
    /// Log lines, oldest first.
    pub log: Vec<LogLine>,
    /// Bumped whenever the scene changes (the viewport re-uploads points).
    pub scene_generation: u64,
    /// Bumped whenever the plan, catalog or selection changes (the viewport rebuilds meshes).
    pub plan_generation: u64,
    /// Edits since the last autosave.
    pub unsaved_edits: usize,
    /// Catalog types left out of detection: the types not placed on this section (fewer
    /// candidates are faster and give fewer wrong types). None left out by default.
    pub excluded_types: std::collections::BTreeSet<String>,
    /// Seeded runs of pose and refinement per detection ([`crate::pipeline::DetectOptions::runs`]):
    /// 1 is fastest; 3 finds more of the partly seen (MBES) blocks for about 1.8 × the time.
    pub detection_runs: usize,
    /// An earlier survey's plan the plan under review is compared with.
    pub before: Option<super::compare::Before>,
    /// The design section the placement checks measure against.
    pub design: Option<crate::design::Design>,
}

/// The most seeded runs a detection may ask for.
pub const MAX_DETECTION_RUNS: usize = 9;

impl Default for Session {
    fn default() -> Self {
        Session {
            inputs: Vec::new(),
            scene: None,
            catalog: None,
            plan: Plan::new(DVec3::ZERO, ""),
            plan_path: None,
            selection: None,
            history: History::default(),
            log: Vec::new(),
            scene_generation: 1,
            plan_generation: 1,
            unsaved_edits: 0,
            excluded_types: Default::default(),
            detection_runs: 1,
            before: None,
            design: None,
        }
    }
}

impl Session {
    /// The candidate types of detection: `None` for every catalog type, else the catalog's
    /// types not left out ([`Session::excluded_types`]); an error when all are left out.
    pub fn detection_types(&self) -> Result<Option<Vec<String>>, String> {
        let Some(catalog) = &self.catalog else { return Ok(None) };
        if self.excluded_types.is_empty() {
            return Ok(None);
        }
        let kept: Vec<String> = catalog.blocks.iter().map(|b| b.name.clone()).filter(|n| !self.excluded_types.contains(n)).collect();
        if kept.is_empty() {
            return Err("every block type is left out of detection: tick at least one under Pipeline → Block types".to_string());
        }
        Ok(Some(kept))
    }

    /// Adds a log line.
    pub fn log(&mut self, level: Level, text: impl Into<String>) {
        self.log.push(LogLine { level, text: text.into() });
        const KEEP: usize = 5000;
        if self.log.len() > KEEP {
            self.log.drain(..self.log.len() - KEEP);
        }
    }

    /// The last error logged, if any.
    pub fn last_error(&self) -> Option<&str> {
        self.log.iter().rev().find(|l| l.level == Level::Error).map(|l| l.text.as_str())
    }

    /// The scene frame's origin: the clouds' origin, else the plan's.
    pub fn origin(&self) -> DVec3 {
        match &self.scene {
            Some(s) => s.origin,
            None => DVec3::from_array(self.plan.origin),
        }
    }

    /// Number of points open.
    pub fn points_len(&self) -> usize {
        self.scene.as_ref().map_or(0, |s| s.len())
    }

    /// The catalog's type names (empty without a catalog).
    pub fn type_names(&self) -> Vec<String> {
        self.catalog.as_ref().map(|c| c.blocks.iter().map(|b| b.name.clone()).collect()).unwrap_or_default()
    }

    /// Applies an edit; errors are logged and leave the plan as it was. Returns whether it applied.
    pub fn apply(&mut self, edit: Result<Edit, EditError>) -> bool {
        let result = edit.and_then(|e| {
            let label = e.label.clone();
            self.history.apply(&mut self.plan, e).map(|()| label)
        });
        match result {
            Ok(label) => {
                self.log(Level::Info, label);
                self.edited();
                true
            }
            Err(e) => {
                self.log(Level::Error, format!("edit refused: {e}"));
                false
            }
        }
    }

    /// Undoes the last edit.
    pub fn undo(&mut self) {
        match self.history.undo(&mut self.plan) {
            Ok(Some(e)) => {
                let text = format!("undo: {}", e.label);
                self.log(Level::Info, text);
                self.edited();
            }
            Ok(None) => self.log(Level::Warn, "nothing to undo"),
            Err(e) => self.log(Level::Error, format!("undo failed: {e}")),
        }
    }

    /// Redoes the last undone edit.
    pub fn redo(&mut self) {
        match self.history.redo(&mut self.plan) {
            Ok(Some(e)) => {
                let text = format!("redo: {}", e.label);
                self.log(Level::Info, text);
                self.edited();
            }
            Ok(None) => self.log(Level::Warn, "nothing to redo"),
            Err(e) => self.log(Level::Error, format!("redo failed: {e}")),
        }
    }

    fn edited(&mut self) {
        self.unsaved_edits += 1;
        self.plan_generation += 1;
        if let Some(id) = self.selection
            && self.plan.block(id).is_none()
        {
            self.selection = None;
        }
    }

    /// Selects a block (or nothing).
    pub fn select(&mut self, id: Option<u32>) {
        if self.selection != id {
            self.selection = id.filter(|id| self.plan.block(*id).is_some());
            self.plan_generation += 1;
        }
    }

    /// Takes in new clouds.
    pub fn set_scene(&mut self, inputs: Vec<Input>, scene: Scene) {
        self.inputs = inputs;
        self.scene = Some(Arc::new(scene));
        self.scene_generation += 1;
        self.plan_generation += 1;
    }

    /// Takes in a catalog.
    pub fn set_catalog(&mut self, catalog: Catalog) {
        let missing: Vec<String> = self
            .plan
            .blocks
            .iter()
            .filter(|b| catalog.get(&b.type_name).is_none())
            .map(|b| b.type_name.clone())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        if !missing.is_empty() {
            self.log(Level::Warn, format!("types in the plan but not in the catalog: {}", missing.join(", ")));
        }
        self.catalog = Some(Arc::new(catalog));
        self.plan_generation += 1;
    }

    /// Takes in a plan (a new review: the history starts empty).
    pub fn set_plan(&mut self, plan: Plan, path: Option<PathBuf>) {
        self.plan = plan;
        self.plan_path = path;
        self.history.clear();
        self.selection = None;
        self.plan_generation += 1;
    }

    /// The session as a file: inputs, catalog path, the plan and its edit history.
    pub fn to_file(&self) -> SessionFile {
        SessionFile {
            format: SESSION_FORMAT.to_string(),
            clouds: self
                .inputs
                .iter()
                .map(|i| SessionCloud { path: i.path.clone(), sensor: i.sensor })
                .collect(),
            catalog: self.catalog.as_ref().map(|c| c.path.clone()),
            plan_path: self.plan_path.clone(),
            plan: self.plan.clone(),
            history: self.history.clone(),
            selection: self.selection,
            excluded_types: self.excluded_types.clone(),
            detection_runs: self.detection_runs,
        }
    }
}

/// One cloud of a session file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SessionCloud {
    /// The survey file.
    pub path: PathBuf,
    /// The sensor, when the user chose one.
    pub sensor: Option<Sensor>,
}

/// A saved session (`blockscan-session/1`, JSON): the files, the plan with every
/// correction, and the undo history, so that a reopened session can still undo.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SessionFile {
    /// Always [`SESSION_FORMAT`].
    pub format: String,
    /// The clouds to open.
    pub clouds: Vec<SessionCloud>,
    /// The catalog.
    pub catalog: Option<PathBuf>,
    /// Where the plan came from.
    pub plan_path: Option<PathBuf>,
    /// The plan as edited.
    pub plan: Plan,
    /// Its edit history.
    #[serde(default)]
    pub history: History,
    /// The selected block.
    #[serde(default)]
    pub selection: Option<u32>,
    /// Catalog types left out of detection ([`Session::excluded_types`]).
    #[serde(default)]
    pub excluded_types: std::collections::BTreeSet<String>,
    /// Seeded runs per detection ([`Session::detection_runs`]).
    #[serde(default = "one_run")]
    pub detection_runs: usize,
}

fn one_run() -> usize {
    1
}

impl SessionFile {
    /// Reads and checks a session file.
    pub fn read(path: &Path) -> anyhow::Result<SessionFile> {
        use anyhow::Context;
        let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
        let s: SessionFile =
            serde_json::from_str(&text).with_context(|| format!("{}: not a session file", path.display()))?;
        if s.format != SESSION_FORMAT {
            anyhow::bail!("{}: expected format {SESSION_FORMAT:?}, found {:?}", path.display(), s.format);
        }
        s.plan.validate().map_err(|m| anyhow::anyhow!("{}: plan: {m}", path.display()))?;
        Ok(s)
    }

    /// Writes it atomically.
    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        use anyhow::Context;
        let mut text = serde_json::to_string_pretty(self)?;
        text.push('\n');
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        }
        crate::fs::write_bytes_atomic(path, text.as_bytes()).with_context(|| format!("{}", path.display()))
    }

    /// The clouds as reader inputs.
    pub fn inputs(&self) -> Vec<Input> {
        self.clouds.iter().map(|c| Input { path: c.path.clone(), sensor: c.sensor }).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Block;
    use glam::DMat3;

    fn session() -> Session {
        let mut s = Session::default();
        let mut p = Plan::new(DVec3::new(100.0, 200.0, 0.0), "");
        p.blocks.push(Block::new(1, "TP4", DVec3::new(101.0, 201.0, 0.0), DMat3::IDENTITY));
        p.blocks.push(Block::new(2, "TP4", DVec3::new(102.0, 201.0, 0.0), DMat3::IDENTITY));
        s.set_plan(p, None);
        s
    }

    #[test]
    fn deleting_the_selected_block_clears_the_selection() {
        let mut s = session();
        s.select(Some(2));
        assert_eq!(s.selection, Some(2));
        let e = Edit::delete(&s.plan, 2);
        assert!(s.apply(e));
        assert_eq!(s.selection, None);
        s.undo();
        assert!(s.plan.block(2).is_some());
    }

    #[test]
    fn a_refused_edit_is_logged_and_changes_nothing() {
        let mut s = session();
        let before = s.plan.clone();
        let e = Edit::delete(&s.plan, 7);
        assert!(!s.apply(e));
        assert_eq!(s.plan, before);
        assert!(s.last_error().is_some_and(|m| m.contains("no block with id 7")));
    }

    #[test]
    fn session_files_round_trip() {
        let mut s = session();
        let e = Edit::delete(&s.plan, 1);
        s.apply(e);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.json");
        s.to_file().write(&path).unwrap();
        let back = SessionFile::read(&path).unwrap();
        assert_eq!(back, s.to_file());
        assert_eq!(back.history.undo.len(), 1);
    }
}
