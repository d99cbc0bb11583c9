//! The crate's error type: one line naming the file and what is wrong with it.

use std::path::{Path, PathBuf};

/// Errors from reading or writing npy, npz and pickle files.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The operating system refused an operation on the file.
    #[error("{}: {source}", shown(.path))]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not a valid `.npy` file (bad magic, header, length, ...).
    #[error("{}: invalid npy file: {}", shown(.path), one_line(.message))]
    Npy { path: PathBuf, message: String },
    /// The file is not a valid `.npz` archive, or a member is missing.
    #[error("{}: invalid npz archive: {}", shown(.path), one_line(.message))]
    Npz { path: PathBuf, message: String },
    /// The file is not a pickle this reader understands, or is corrupt or truncated.
    #[error("{}: invalid pickle: {}", shown(.path), one_line(.message))]
    Pickle { path: PathBuf, message: String },
    /// The pickle names a Python global outside the whitelist (it could run code).
    #[error("{}: pickle refers to the Python global {}.{}, which is not allowed (only numpy arrays, numpy scalars and plain containers are decoded; nothing is executed)", shown(.path), one_line(.module), one_line(.name))]
    ForbiddenGlobal {
        path: PathBuf,
        module: String,
        name: String,
    },
    /// The array's element type is not one this crate decodes.
    #[error("{}: unsupported numpy dtype {descr:?} (supported: bool, int8-64, uint8-64, float32, float64)", shown(.path))]
    UnsupportedDtype { path: PathBuf, descr: String },
    /// An array's values cannot be converted to the requested type.
    #[error("{}: {}", shown(.path), one_line(.message))]
    Conversion { path: PathBuf, message: String },
    /// An array was built from a shape and data that do not agree.
    #[error("invalid array: {}", one_line(.0))]
    InvalidArray(String),
    /// Data handed to a writer is inconsistent (e.g. shape does not match length).
    #[error("{}: cannot write: {}", shown(.path), one_line(.message))]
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

/// A path in a message: one line even when it holds a member name read from an archive.
fn shown(path: &Path) -> String {
    one_line(&path.display().to_string())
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
