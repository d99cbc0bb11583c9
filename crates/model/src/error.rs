//! Typed errors of the model crate. Every error about a file names the file.

use hava_io::one_line;
use std::path::PathBuf;

/// Everything that can go wrong while configuring, building, running or (de)serialising
/// the networks.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A configuration is malformed (TOML syntax, unknown key) or holds nonsense values.
    /// `origin` is the file path, or `<string>` for in-memory text.
    #[error("{origin}: invalid model config: {}", one_line(.message))]
    Config { origin: String, message: String },

    /// Reading or writing a file failed at the OS level.
    #[error("{}: {what}: {err}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        err: std::io::Error,
    },

    /// A checkpoint file is truncated, corrupt, or does not hold what the model needs.
    #[error("{}: bad checkpoint: {}", .path.display(), one_line(.message))]
    Checkpoint { path: PathBuf, message: String },

    /// A checkpoint is intact but was made for something else than what the caller expects
    /// (another mesh topology, another feature backend, ...).
    #[error("{}: checkpoint does not match: {}", .path.display(), one_line(.message))]
    Mismatch { path: PathBuf, message: String },

    /// The neighbour structure given to the constructor is inconsistent.
    #[error("invalid neighbour graph: {0}")]
    Graph(String),

    /// A tensor handed to a forward pass has the wrong shape or holds non-finite values.
    #[error("invalid input: {0}")]
    Input(String),

    /// Saved optimiser state does not fit the variables it is loaded for.
    #[error("invalid optimiser state: {0}")]
    Optimiser(String),

    /// An error inside the tensor library.
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),
}

/// Result with [`ModelError`].
pub type Result<T, E = ModelError> = std::result::Result<T, E>;
