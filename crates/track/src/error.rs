//! The crate's one error type. Every error that concerns a file names the file.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// Reading or writing `path` failed.
    #[error("{path}: {what}: {source}")]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A model or geometry file is missing, unreadable or not what hava-track expects.
    #[error("{path}: {message}")]
    Model { path: PathBuf, message: String },
    /// The video could not be decoded (no video stream, a still image, a corrupt file,
    /// ffmpeg missing or failing).
    #[error("{path}: {message}")]
    Video { path: PathBuf, message: String },
    /// Bad input from the caller (sizes, non-finite values).
    #[error("invalid tracking input: {0}")]
    Invalid(String),
    #[error(transparent)]
    Npy(#[from] hava_io::Error),
    #[error(transparent)]
    Render(#[from] hava_render::RenderError),
}

impl TrackError {
    pub(crate) fn io(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            what,
            source,
        }
    }

    pub(crate) fn video(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Video {
            path: path.into(),
            message: message.into(),
        }
    }
}

pub type Result<T, E = TrackError> = std::result::Result<T, E>;
