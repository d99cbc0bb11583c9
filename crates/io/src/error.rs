//! The crate's error type: one line naming the file and what is wrong with it.

use std::path::{Path, PathBuf};

/// Errors from reading or writing npy, npz and pickle files.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The operating system refused an operation on the file.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not a valid `.npy` file (bad magic, header, length, ...).
    #[error("{}: invalid npy file: {}", .path.display(), one_line(.message))]
    Npy { path: PathBuf, message: String },
    /// The file is not a valid `.npz` archive, or a member is missing.
    #[error("{}: invalid npz archive: {}", .path.display(), one_line(.message))]
    Npz { path: PathBuf, message: String },
    /// The file is not a pickle this reader understands, or is corrupt or truncated.
    #[error("{}: invalid pickle: {}", .path.display(), one_line(.message))]
    Pickle { path: PathBuf, message: String },
    /// The pickle names a Python global outside the whitelist (it could run code).
    #[error("{}: pickle refers to the Python global {}.{}, which is not allowed (only numpy arrays, numpy scalars and plain containers are decoded; nothing is executed)", .path.display(), one_line(.module), one_line(.name))]
    ForbiddenGlobal {
        path: PathBuf,
        module: String,
        name: String,
    },
    /// The array's element type is not one this crate decodes.
    #[error("{}: unsupported numpy dtype {descr:?} (supported: bool, int8-64, uint8-64, float32, float64)", path.display())]
    UnsupportedDtype { path: PathBuf, descr: String },
    /// An array's values cannot be converted to the requested type.
    #[error("{}: {}", .path.display(), one_line(.message))]
    Conversion { path: PathBuf, message: String },
    /// An array was built from a shape and data that do not agree.
    #[error("invalid array: {}", one_line(.0))]
    InvalidArray(String),
    /// Data handed to a writer is inconsistent (e.g. shape does not match length).
    #[error("{}: cannot write: {}", .path.display(), one_line(.message))]
    InvalidInput { path: PathBuf, message: String },
}

/// `text` with its control characters (newlines, tabs, ...) escaped, so that a message
/// quoting a file's bytes stays one line.
pub fn one_line(text: &str) -> String {
    if !text.chars().any(char::is_control) {
        return text.to_owned();
    }
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// Shorthand for results with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn npy(path: &Path, message: impl Into<String>) -> Self {
        Error::Npy {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}
