use std::path::{Path, PathBuf};

/// Why a cloud file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CloudError {
    /// The operating system refused to open, read or write the file.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// The content is malformed; `place` names where (line, byte offset, point index).
    #[error("{}: {place}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Where in the file, e.g. "line 12" or "byte 4096".
        place: String,
        /// What is wrong.
        message: String,
    },
    /// The file holds no usable point (empty, header only, or every point non-finite).
    #[error("{}: no points{}", path.display(), if *skipped > 0 { format!(" ({skipped} skipped for NaN/infinite coordinates)") } else { String::new() })]
    Empty {
        /// The file.
        path: PathBuf,
        /// Points skipped for non-finite coordinates.
        skipped: usize,
    },
    /// Neither the content nor the extension says which format the file is.
    #[error("{}: unknown point-cloud format (expected .ply, .las, .laz, .xyz, .txt or .csv)", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// An error reported by the LAS/LAZ library.
    #[error("{}: {message}", path.display())]
    Las {
        /// The file.
        path: PathBuf,
        /// The library's message.
        message: String,
    },
}

impl CloudError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> CloudError {
        CloudError::Io { path: path.to_path_buf(), cause: source }
    }

    pub(crate) fn parse(path: &Path, place: impl Into<String>, message: impl Into<String>) -> CloudError {
        CloudError::Parse { path: path.to_path_buf(), place: place.into(), message: message.into() }
    }
}
