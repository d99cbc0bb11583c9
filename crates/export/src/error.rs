//! The crate's error type: one line naming the file (when there is one) and the problem.

use std::path::{Path, PathBuf};

/// Shorthand for results with this crate's [`ExportError`].
pub type Result<T, E = ExportError> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The operating system refused an operation on the file or folder.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// What was handed to an exporter cannot be written to this file (wrong lengths,
    /// non-finite values, a format limit).
    #[error("{}: cannot write: {message}", path.display())]
    InvalidOutput { path: PathBuf, message: String },
    /// The animation itself is inconsistent (no file involved yet).
    #[error("invalid animation: {0}")]
    InvalidAnimation(String),
    /// Reading a frame from its source failed (for example a memory-mapped npy file).
    #[error(transparent)]
    Source(#[from] hava_io::Error),
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),
    #[error("head pose: {0}")]
    Pose(#[from] hava_pose::PoseError),
}

impl ExportError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn output(path: &Path, message: impl Into<String>) -> Self {
        Self::InvalidOutput {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// Attaches `path` to an error raised before the file was known.
    pub(crate) fn in_file(self, path: &Path) -> Self {
        match self {
            Self::InvalidAnimation(message) => Self::output(path, message),
            Self::Pose(e) => Self::output(path, format!("head pose: {e}")),
            other => other,
        }
    }
}
