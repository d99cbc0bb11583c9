//! Typed errors of the benchmarks and reference models. Errors about files name the file.

use std::path::PathBuf;

/// Everything that can stop a benchmark or the building of a reference model.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The fast path under test failed.
    #[error(transparent)]
    Engine(#[from] hava_engine::EngineError),

    /// The reference (candle) model failed.
    #[error(transparent)]
    Model(#[from] hava_model::ModelError),

    /// A tensor operation failed while building or running the reference.
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),

    /// A mesh could not be read or its topology built.
    #[error(transparent)]
    Mesh(#[from] hava_mesh::MeshError),

    /// A speech-feature extractor failed.
    #[error(transparent)]
    Features(#[from] hava_features::Error),

    /// Posing a mesh failed.
    #[error(transparent)]
    Pose(#[from] hava_pose::PoseError),

    /// Writing an export failed.
    #[error(transparent)]
    Export(#[from] hava_export::ExportError),

    /// Reading or writing a file failed.
    #[error("{}: {what}: {err}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        err: std::io::Error,
    },
}

/// Result with [`BenchError`].
pub type Result<T, E = BenchError> = std::result::Result<T, E>;
