//! Autosave: the session is written (atomically) after every batch of edits and every few
//! minutes while it has changes; a clean exit removes the file. A file left behind means the
//! app did not exit cleanly, and the next start offers to recover it.

use super::state::{Session, SessionFile};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How often a changed session is saved even without an edit batch ending.
pub const INTERVAL: Duration = Duration::from_secs(180);

/// The autosave file and when it was last written.
pub struct Autosave {
    /// Where the session is autosaved.
    pub path: PathBuf,
    last: Instant,
    saved_generation: u64,
}

impl Autosave {
    /// Autosaving to `path`.
    pub fn new(path: PathBuf) -> Autosave {
        Autosave { path, last: Instant::now(), saved_generation: 0 }
    }

    /// `$BLOCKSCAN_STATE_DIR/autosave.json`, else `$XDG_STATE_HOME/blockscan/…`, else
    /// `~/.local/state/blockscan/…`.
    pub fn default_path() -> Option<PathBuf> {
        let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
        let dir = var("BLOCKSCAN_STATE_DIR")
            .or_else(|| var("XDG_STATE_HOME").map(|d| d.join("blockscan")))
            .or_else(|| var("HOME").map(|h| h.join(".local/state/blockscan")))?;
        Some(dir.join("autosave.json"))
    }

    /// A session left by a run that did not exit cleanly, if any (unreadable ones are ignored
    /// and reported as `Err`).
    pub fn leftover(path: &Path) -> Option<anyhow::Result<SessionFile>> {
        path.is_file().then(|| SessionFile::read(path))
    }

    /// Saves if an edit batch ended (`batch_done`) or the interval passed with changes.
    /// Returns `Some` with the outcome when it wrote.
    pub fn tick(&mut self, session: &mut Session, batch_done: bool) -> Option<anyhow::Result<()>> {
        let changed = session.plan_generation != self.saved_generation && session.unsaved_edits > 0;
        let due = (batch_done && session.unsaved_edits > 0) || (changed && self.last.elapsed() >= INTERVAL);
        if !due {
            return None;
        }
        self.last = Instant::now();
        let r = session.to_file().write(&self.path);
        if r.is_ok() {
            session.unsaved_edits = 0;
            self.saved_generation = session.plan_generation;
        }
        Some(r)
    }

    /// Removes the file (clean exit, or the user discarded the recovery).
    pub fn clear(&self) -> std::io::Result<()> {
        match std::fs::remove_file(&self.path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::edit::Edit;
    use crate::plan::{Block, Plan};
    use glam::{DMat3, DVec3};

    #[test]
    fn an_edit_batch_is_saved_and_a_clean_exit_removes_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a/autosave.json");
        let mut a = Autosave::new(path.clone());
        let mut s = Session::default();
        let mut p = Plan::new(DVec3::ZERO, "");
        p.blocks.push(Block::new(1, "TP4", DVec3::ONE, DMat3::IDENTITY));
        s.set_plan(p, None);
        assert!(a.tick(&mut s, true).is_none(), "nothing to save yet");
        let e = Edit::delete(&s.plan, 1);
        s.apply(e);
        a.tick(&mut s, true).unwrap().unwrap();
        let left = Autosave::leftover(&path).unwrap().unwrap();
        assert!(left.plan.blocks.is_empty());
        assert_eq!(left.history.undo.len(), 1);
        a.clear().unwrap();
        assert!(Autosave::leftover(&path).is_none());
    }
}
