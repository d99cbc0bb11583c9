//! The crate's error type: one line naming the file (where there is one) and the problem.

use hava_io::one_line;
use std::path::{Path, PathBuf};

/// Result alias for this crate.
pub type Result<T, E = EvalError> = std::result::Result<T, E>;

/// Everything that can go wrong evaluating a model or laying out reports.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A dataset could not be opened or read (the message names the file).
    #[error(transparent)]
    Data(#[from] hava_data::DataError),
    /// A mesh or region file could not be read (the message names the file).
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),
    /// A checkpoint could not be loaded or run (the message names the file).
    #[error(transparent)]
    Model(#[from] hava_model::ModelError),
    /// Audio could not be processed (noise, resampling).
    #[error(transparent)]
    Audio(#[from] hava_audio::Error),
    /// A picture could not be rendered or written (the message names the file).
    #[error(transparent)]
    Render(#[from] hava_render::RenderError),
    /// A rig (articulation landmarks) could not be read or resolved (the message names it).
    #[error(transparent)]
    Rig(#[from] hava_rig::RigError),
    /// Tensor arithmetic failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// The speech-feature backend failed.
    #[error("features ({backend}): {}", one_line(.message))]
    Features { backend: String, message: String },
    /// A pose track was unusable.
    #[error("{context}: {source}")]
    Pose {
        context: String,
        #[source]
        source: hava_pose::PoseError,
    },
    /// The operating system refused to read or write a file.
    #[error("{}: {what}: {source}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A file parsed but its content is not what this crate expects.
    #[error("{}: {}", path.display(), one_line(.message))]
    Format { path: PathBuf, message: String },
    /// Arrays handed to a metric disagree in size, or hold NaN / infinite values.
    #[error("{0}")]
    Input(String),
    /// An option value that cannot work.
    #[error("invalid option: {0}")]
    Options(String),
}

impl EvalError {
    pub(crate) fn io(path: &Path, what: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            what,
            source,
        }
    }

    pub(crate) fn format(path: &Path, message: impl Into<String>) -> Self {
        Self::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    pub(crate) fn pose(context: impl Into<String>, source: hava_pose::PoseError) -> Self {
        Self::Pose {
            context: context.into(),
            source,
        }
    }
}
