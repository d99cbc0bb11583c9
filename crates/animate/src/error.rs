//! The crate's error type: one variant per kind of failure, each a single line naming the
//! file it concerns (the errors of the crates underneath already name theirs).

use hava_io::one_line;
use std::path::PathBuf;

/// Result alias for this crate.
pub type Result<T, E = AnimateError> = std::result::Result<T, E>;

/// Everything `hava animate` can fail with.
#[derive(Debug, thiserror::Error)]
pub enum AnimateError {
    /// An option is out of range or contradicts another.
    #[error("invalid option: {0}")]
    Option(String),
    /// A file or folder could not be read, created or moved.
    #[error("{}: {what}: {source}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// No model was given and the default checkpoint is not installed.
    #[error(
        "no model checkpoint: the default {} does not exist; pass --model CKPT (train one with \
         `hava train --stage 1 ...` and `hava train --stage 2 ...`, see README), or get the \
         project's default checkpoint into assets/models/",
        path.display()
    )]
    NoModel { path: PathBuf },
    /// No template was given and the default face asset cannot be found.
    #[error(
        "no template mesh: the default face asset ({}) was not found next to the executable, in \
         $HAVA_ASSETS or in the source tree; pass --template MESH",
        tried
    )]
    NoTemplate { tried: String },
    /// ARKit output was asked for and the ICT head asset cannot be found.
    #[error(
        "no ICT head asset for the ARKit output: looked at {tried}; set $HAVA_ASSETS to a copy of \
         the repository's assets/ folder, or leave arkit out of --formats"
    )]
    NoHead { tried: String },
    /// The template mesh cannot drive the model (no faces, no edges).
    #[error("{}: template mesh: {}", path.display(), one_line(.message))]
    Template { path: PathBuf, message: String },
    /// The checkpoint was trained on another mesh topology than the template's.
    #[error(
        "{}: mesh of the wrong topology for checkpoint {}: {message}",
        template.display(),
        checkpoint.display()
    )]
    WrongTopology {
        template: PathBuf,
        checkpoint: PathBuf,
        message: String,
    },
    /// Pose `auto` was asked for but no checkpoint holds PsM (stage 2) weights.
    #[error(
        "{}: holds no pose-module (PsM, stage 2) weights: pass --pose-model CKPT, a pose file \
         (--pose FILE) or --pose none",
        path.display()
    )]
    NoPoseModel { path: PathBuf },
    /// A head-pose file is unreadable or malformed.
    #[error("{}: pose file: {}", path.display(), one_line(.message))]
    PoseFile { path: PathBuf, message: String },
    /// The speech-feature backend failed.
    #[error("{}: speech features ({backend}): {}", audio.display(), one_line(.message))]
    Features {
        audio: PathBuf,
        backend: String,
        message: String,
    },
    /// A network produced NaN or infinite values.
    #[error("{}: {what} produced a non-finite value at frame {frame} (a broken checkpoint?)", checkpoint.display())]
    NonFinite {
        checkpoint: PathBuf,
        what: &'static str,
        frame: usize,
    },
    #[error(transparent)]
    Audio(#[from] hava_audio::Error),
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),
    #[error(transparent)]
    Model(#[from] hava_model::ModelError),
    #[error("stage-1 engine: {0}")]
    Engine(#[from] hava_engine::EngineError),
    #[error("head pose: {0}")]
    Pose(#[from] hava_pose::PoseError),
    #[error(transparent)]
    Rig(#[from] hava_rig::RigError),
    #[error(transparent)]
    Export(#[from] hava_export::ExportError),
    #[error("ARKit output: {0}")]
    Arkit(#[from] hava_arkit::ArkitError),
    #[error(transparent)]
    Render(#[from] hava_render::RenderError),
}

impl AnimateError {
    pub(crate) fn io(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            what,
            source,
        }
    }
}
