//! The crate's one error type. Every error that concerns a file names the file.

use std::path::PathBuf;

/// Errors from rendering, PNG writing, charts and video encoding.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Reading or writing `path` failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The PNG encoder rejected the image written to `path`.
    #[error("{path}: PNG encoding failed: {message}")]
    Png { path: PathBuf, message: String },
    /// Bad input from the caller (sizes, counts, non-finite values, empty data).
    #[error("invalid render input: {0}")]
    Invalid(String),
    /// ffmpeg ran but did not produce `path`; `stderr` is what it said.
    #[error("{path}: ffmpeg failed ({status}): {stderr}")]
    Ffmpeg {
        path: PathBuf,
        status: String,
        stderr: String,
    },
}

impl RenderError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        Self::Invalid(message.into())
    }
}

pub type Result<T, E = RenderError> = std::result::Result<T, E>;
