//! The recent-files list of the File menu, kept beside the autosave file.

use crate::cloud::Input;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How many entries are kept.
pub const KEEP: usize = 10;

/// Something that was opened.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Entry {
    /// Survey clouds opened together.
    Clouds {
        /// The files.
        paths: Vec<PathBuf>,
    },
    /// A plan.
    Plan {
        /// The file.
        path: PathBuf,
    },
    /// A session.
    Session {
        /// The file.
        path: PathBuf,
    },
}

impl Entry {
    /// Menu text.
    pub fn label(&self) -> String {
        let name = |p: &Path| p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
        match self {
            Entry::Clouds { paths } => format!("clouds: {}", paths.iter().map(|p| name(p)).collect::<Vec<_>>().join(", ")),
            Entry::Plan { path } => format!("plan: {}", name(path)),
            Entry::Session { path } => format!("session: {}", name(path)),
        }
    }

    /// The entry for clouds opened from inputs.
    pub fn clouds(inputs: &[Input]) -> Entry {
        Entry::Clouds { paths: inputs.iter().map(|i| i.path.clone()).collect() }
    }
}

/// The list and its file.
#[derive(Debug, Default)]
pub struct Recent {
    /// Most recent first.
    pub entries: Vec<Entry>,
    path: Option<PathBuf>,
}

impl Recent {
    /// Reads the list from `path` (a missing or unreadable file gives an empty list).
    pub fn load(path: PathBuf) -> Recent {
        let entries = std::fs::read_to_string(&path).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default();
        Recent { entries, path: Some(path) }
    }

    /// Puts an entry first and saves; the error says why saving failed.
    pub fn push(&mut self, e: Entry) -> std::io::Result<()> {
        self.entries.retain(|x| *x != e);
        self.entries.insert(0, e);
        self.entries.truncate(KEEP);
        let Some(path) = &self.path else { return Ok(()) };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let text = serde_json::to_string_pretty(&self.entries).map_err(std::io::Error::other)?;
        crate::fs::write_bytes_atomic(path, text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn most_recent_first_without_duplicates_and_persisted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("recent.json");
        let mut r = Recent::load(path.clone());
        r.push(Entry::Plan { path: "a.json".into() }).unwrap();
        r.push(Entry::Plan { path: "b.json".into() }).unwrap();
        r.push(Entry::Plan { path: "a.json".into() }).unwrap();
        let back = Recent::load(path);
        assert_eq!(back.entries, vec![Entry::Plan { path: "a.json".into() }, Entry::Plan { path: "b.json".into() }]);
        assert_eq!(back.entries[0].label(), "plan: a.json");
    }
}
