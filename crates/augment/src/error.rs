//! The crate's error type: every error about a file names the file and the problem in one
//! line.

use hava_io::one_line;
use std::path::{Path, PathBuf};

use hava_pose::PoseError;

/// Errors from importing pose tracks and writing them into a dataset.
#[derive(Debug, thiserror::Error)]
pub enum AugmentError {
    /// A pose track file (or folder of per-frame files) cannot be used.
    #[error("{}: {}", path.display(), one_line(.message))]
    Track { path: PathBuf, message: String },
    /// The rotations of a track are invalid (non-finite, not a rotation, ...).
    #[error("{}: {source}", path.display())]
    Pose {
        path: PathBuf,
        #[source]
        source: PoseError,
    },
    /// Reading or writing a file or folder failed.
    #[error("{}: cannot {action}: {source}", path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// An npy/npz file could not be read or written (the error names the file).
    #[error(transparent)]
    Npy(#[from] hava_io::Error),
    /// The dataset could not be opened (the error names the file).
    #[error(transparent)]
    Data(#[from] hava_data::DataError),
    /// A plot could not be drawn or written.
    #[error("{}: cannot write the pose plot: {source}", path.display())]
    Plot {
        path: PathBuf,
        #[source]
        source: hava_render::RenderError,
    },
    /// The options contradict each other or are out of range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
}

pub type Result<T, E = AugmentError> = std::result::Result<T, E>;

impl AugmentError {
    pub(crate) fn track(path: &Path, message: impl Into<String>) -> Self {
        AugmentError::Track {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    pub(crate) fn pose(path: &Path, source: PoseError) -> Self {
        AugmentError::Pose {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn io(path: &Path, action: &'static str, source: std::io::Error) -> Self {
        AugmentError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }

    /// The file the error concerns, when it concerns one of the inputs or outputs.
    pub fn path(&self) -> Option<&Path> {
        match self {
            AugmentError::Track { path, .. }
            | AugmentError::Pose { path, .. }
            | AugmentError::Io { path, .. }
            | AugmentError::Plot { path, .. } => Some(path),
            _ => None,
        }
    }
}
