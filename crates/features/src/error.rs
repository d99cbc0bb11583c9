//! Typed errors of the feature crate. Every error about a file names the file.

use hava_io::one_line;
use std::path::PathBuf;

/// Result alias for this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong while setting up, loading or running a feature extractor.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed at the OS level.
    #[error("{}: {what}: {source}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A model file (CTranslate2 `model.bin`, converted safetensors) is truncated or corrupt.
    #[error("{}: bad model file: {}", .path.display(), one_line(.message))]
    ModelFile { path: PathBuf, message: String },
    /// The Whisper weights have not been installed: says what to run.
    #[error(
        "Whisper base weights not found in {}: run `hava setup` (or pass --cache-dir / set HAVA_CACHE_DIR to where they are)",
        dir.display()
    )]
    WeightsMissing { dir: PathBuf },
    /// `hava setup` failed (pip, wheel contents, checksum).
    #[error("setup: {0}")]
    Setup(String),
    /// A precomputed feature file is missing, malformed or does not match the backend.
    #[error("{}: {}", .path.display(), one_line(.message))]
    FeatureFile { path: PathBuf, message: String },
    /// A feature configuration is wrong (unknown backend, bad setting, dim mismatch).
    #[error("feature config: {0}")]
    Config(String),
    /// An argument is out of range (empty audio, NaN samples, bad sizes).
    #[error("invalid input: {0}")]
    Input(String),
    /// The audio front end failed.
    #[error(transparent)]
    Audio(#[from] hava_audio::Error),
    /// Writing or reading an array file failed.
    #[error(transparent)]
    Array(#[from] hava_io::Error),
    /// An error inside the tensor library.
    #[error("tensor error: {0}")]
    Tensor(#[from] candle_core::Error),
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            what,
            source,
        }
    }

    pub(crate) fn model_file(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::ModelFile {
            path: path.into(),
            message: message.into(),
        }
    }
}
