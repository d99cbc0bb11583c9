//! The library's errors.

use std::path::PathBuf;

/// What can stop the server from starting or serving.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Loading the model, template or character failed.
    #[error(transparent)]
    Animate(#[from] hava_animate::AnimateError),
    /// An option is out of range.
    #[error("invalid option: {0}")]
    Option(String),
    /// Installing the viewer's three.js failed.
    #[error("viewer setup: {0}")]
    Setup(String),
    /// Binding or serving the socket failed.
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    /// A file the server needs could not be read.
    #[error("{}: {source}", path.display())]
    File {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

pub type Result<T, E = ServeError> = std::result::Result<T, E>;
