//! The crate's error type: one line naming the file (where there is one) and the problem.

use hava_io::one_line;
use std::path::{Path, PathBuf};

/// Result alias for this crate.
pub type Result<T, E = DataError> = std::result::Result<T, E>;

/// Everything that can go wrong opening or reading a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The operating system refused to read a file or list a folder.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An npy or pickle file could not be read (the message names the file).
    #[error(transparent)]
    Array(#[from] hava_io::Error),
    /// An audio file could not be decoded or resampled (the message names the file).
    #[error(transparent)]
    Audio(#[from] hava_audio::Error),
    /// A mesh file could not be read (the message names the file).
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),
    /// A pose track file holds invalid values.
    #[error("{}: invalid pose track: {source}", path.display())]
    Pose {
        path: PathBuf,
        #[source]
        source: hava_pose::PoseError,
    },
    /// A file parsed but its content is not what the layout prescribes.
    #[error("{}: {}", path.display(), one_line(.message))]
    Format { path: PathBuf, message: String },
    /// The folder does not look like any supported dataset layout.
    #[error("{}: not a recognised dataset: {}", path.display(), one_line(.reason))]
    UnknownLayout { path: PathBuf, reason: String },
    /// A split file line is malformed.
    #[error("{}:{line}: {}", path.display(), one_line(.message))]
    SplitSyntax {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// A split name that the split specification does not define.
    #[error("no split named {name:?} (defined: {})", defined.join(", "))]
    UnknownSplit { name: String, defined: Vec<String> },
    /// A sequence index or frame range out of range, or an output buffer of the wrong size.
    #[error("{0}")]
    OutOfRange(String),
    /// An option value that cannot work (fps <= 0, frame stride 0, ...).
    #[error("invalid option: {0}")]
    InvalidOption(String),
}

impl DataError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn format(path: &Path, message: impl Into<String>) -> Self {
        Self::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}
