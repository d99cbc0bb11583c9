//! The one error type of this crate. Errors about a file name the file (and the line, for
//! text formats) in a single line of text.

use hava_io::one_line;
use std::path::{Path, PathBuf};

pub type Result<T, E = MeshError> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A text line (OBJ line, PLY header line) is malformed or refers to missing data.
    #[error("{}:{line}: {}", path.display(), one_line(.message))]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// The file is malformed somewhere that has no line number (binary PLY body, a file
    /// shorter than its header says, a mesh that fails validation after reading).
    #[error("{}: {}", path.display(), one_line(.message))]
    Format { path: PathBuf, message: String },
    #[error("{}: unsupported mesh file extension (expected .obj or .ply)", path.display())]
    UnsupportedExtension { path: PathBuf },
    /// A mesh in memory breaks an invariant (see `Mesh::validate`).
    #[error("invalid mesh: {}", one_line(.message))]
    Invalid { message: String },
    /// A numpy file or archive could not be read (the message names it).
    #[error(transparent)]
    Data(#[from] hava_io::Error),
    /// Two meshes were expected to share a topology and do not.
    #[error("mesh of the wrong topology: {}", one_line(.message))]
    TopologyMismatch { message: String },
}

impl MeshError {
    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        Self::Invalid {
            message: message.into(),
        }
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn parse(path: &Path, line: usize, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            line,
            message: message.into(),
        }
    }

    pub(crate) fn format(path: &Path, message: impl Into<String>) -> Self {
        Self::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// Attaches `path` to an error raised without one (validation after reading a file).
    pub(crate) fn in_file(self, path: &Path) -> Self {
        match self {
            Self::Invalid { message } => Self::format(path, message),
            other => other,
        }
    }
}
