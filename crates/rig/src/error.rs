//! The crate's error type; errors about a file name the file.

use hava_io::one_line;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// A rig file is malformed or its rules cannot be resolved on the template.
    #[error("{}: rig: {}", path.display(), one_line(.message))]
    Rig { path: PathBuf, message: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),
    #[error(transparent)]
    Data(#[from] hava_io::Error),
    /// A resolved rig used on meshes it was not resolved for.
    #[error("rig: {0}")]
    Mismatch(String),
}

impl RigError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RigError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn rig(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        RigError::Rig {
            path: path.into(),
            message: message.into(),
        }
    }
}

pub type Result<T, E = RigError> = std::result::Result<T, E>;
