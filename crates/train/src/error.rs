//! Typed errors of the training crate. Every error about a file names the file.

use std::path::PathBuf;

/// Everything that can stop a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Options that cannot work together or hold nonsense values.
    #[error("invalid training options: {0}")]
    Options(String),

    /// The dataset cannot be trained on as asked (no sequences in a split, no pose, ...).
    #[error("{}: {message}", path.display())]
    Dataset { path: PathBuf, message: String },

    /// Reading or writing a file failed at the OS level.
    #[error("{}: {what}: {err}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        err: std::io::Error,
    },

    /// A run folder's resume state is missing, corrupt or belongs to another run.
    #[error("{}: cannot resume: {message}", path.display())]
    Resume { path: PathBuf, message: String },

    /// The speech feature backend cannot be opened or fails on a sequence.
    #[error("feature backend '{backend}': {message}")]
    Features { backend: String, message: String },

    /// The rig (mouth loss weights) could not be read or resolved (the message names it).
    #[error(transparent)]
    Rig(#[from] hava_rig::RigError),

    /// The loss curve could not be drawn or written.
    #[error("{}: cannot draw the loss curve: {message}", path.display())]
    Plot { path: PathBuf, message: String },

    /// Training diverged (a loss became NaN or infinite).
    #[error("training diverged at step {step}: loss is {loss}")]
    Diverged { step: u64, loss: f32 },

    #[error(transparent)]
    Data(#[from] hava_data::DataError),

    #[error(transparent)]
    Audio(#[from] hava_audio::Error),

    #[error(transparent)]
    NumpyIo(#[from] hava_io::Error),

    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),

    #[error(transparent)]
    Model(#[from] hava_model::ModelError),

    #[error(transparent)]
    Engine(#[from] hava_engine::EngineError),

    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),
}

impl TrainError {
    pub(crate) fn io(path: impl Into<PathBuf>, what: &'static str, err: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            what,
            err,
        }
    }
}

/// Result with [`TrainError`].
pub type Result<T, E = TrainError> = std::result::Result<T, E>;
