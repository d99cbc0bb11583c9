//! The crate's error type; errors about a file name the file.

use hava_io::one_line;
use std::path::PathBuf;

/// The Debian/Ubuntu packages that provide espeak-ng's run-time library and its data.
pub const DEBIAN_PACKAGES: &str = "libespeak-ng1 espeak-ng-data (or simply espeak-ng)";

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// libespeak-ng could not be loaded or initialised.
    #[error(
        "espeak-ng is not available ({reason}); install the Debian/Ubuntu packages {DEBIAN_PACKAGES}, or point HAVA_ESPEAK_LIB at libespeak-ng.so.1"
    )]
    EspeakUnavailable { reason: String },
    #[error("espeak-ng: {0}")]
    EspeakFailed(String),
    #[error(transparent)]
    Rig(#[from] hava_rig::RigError),
    #[error("{}: corpus: {}", path.display(), one_line(.message))]
    Corpus { path: PathBuf, message: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: cannot write wav: {}", path.display(), one_line(.message))]
    Wav { path: PathBuf, message: String },
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),
    #[error(transparent)]
    Data(#[from] hava_io::Error),
    #[error("pose: {0}")]
    Pose(#[from] hava_pose::PoseError),
    #[error("ICT head: {0}")]
    Arkit(#[from] hava_arkit::ArkitError),
    #[error("invalid synthesis options: {0}")]
    InvalidOptions(String),
}

impl SynthError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SynthError::Io {
            path: path.into(),
            source,
        }
    }
}

pub type Result<T, E = SynthError> = std::result::Result<T, E>;
