//! Typed errors of the engine. Errors about files name the file.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while building or running the fast paths.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// A weight the configuration needs is missing or has another shape.
    #[error("weights: {0}")]
    Weights(String),

    /// The mesh neighbour lists are inconsistent.
    #[error("invalid neighbour graph: {0}")]
    Graph(String),

    /// Input buffers have the wrong length or hold non-finite values.
    #[error("invalid input: {0}")]
    Input(String),

    /// The configuration is not one the engine can run.
    #[error("model config: {0}")]
    Config(String),

    /// Reading or writing a file failed.
    #[error("{}: {what}: {err}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        err: std::io::Error,
    },

    /// The reference (candle) model failed.
    #[error(transparent)]
    Model(#[from] hava_model::ModelError),

    /// A tensor operation failed while reading weights or running the reference.
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),

    /// Neighbour lists could not be taken into hava-mesh's CSR.
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),

    /// The Whisper encoder's weights or a speech-feature extractor failed.
    #[error(transparent)]
    Features(#[from] hava_features::Error),
}

impl EngineError {
    /// A weights error with the checkpoint it came from in front; others unchanged.
    pub(crate) fn in_checkpoint(self, path: &Path) -> Self {
        match self {
            EngineError::Weights(m) => EngineError::Weights(format!("{}: {m}", path.display())),
            other => other,
        }
    }
}

/// Result with [`EngineError`].
pub type Result<T, E = EngineError> = std::result::Result<T, E>;
