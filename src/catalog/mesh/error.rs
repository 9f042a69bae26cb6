use std::path::{Path, PathBuf};

/// Why a mesh file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The operating system refused to open, read or write the file.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// The content is malformed; `place` says where ("line 12", "byte 84", "face 7", "header").
    #[error("{}: {place}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Where in the file.
        place: String,
        /// What is wrong.
        message: String,
    },
    /// The extension is not .ply, .obj or .stl.
    #[error("{}: unknown mesh format (expected .ply, .obj or .stl)", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// The file parsed but holds no triangle.
    #[error("{}: no triangles", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
}

impl MeshError {
    pub(crate) fn io(path: &Path, error: std::io::Error) -> MeshError {
        MeshError::Io {
            path: path.to_path_buf(),
            error,
        }
    }

    pub(crate) fn parse(
        path: &Path,
        place: impl Into<String>,
        message: impl Into<String>,
    ) -> MeshError {
        MeshError::Parse {
            path: path.to_path_buf(),
            place: place.into(),
            message: message.into(),
        }
    }
}
