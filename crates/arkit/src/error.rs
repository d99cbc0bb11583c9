//! The one error type of this crate; errors about a file name the file.

use hava_io::one_line;
use std::path::{Path, PathBuf};

pub type Result<T, E = ArkitError> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum ArkitError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {}", path.display(), one_line(.message))]
    Format { path: PathBuf, message: String },
    /// Inputs that do not fit together (vertex counts, non-finite values, a bad rate).
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),
}

impl ArkitError {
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
