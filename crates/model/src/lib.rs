//! hava's networks, on candle: stage 1 (speech features -> per-vertex displacements:
//! ALM, AGM, MLM, FsM) and stage 2 (log-mel -> head rotation: PsM), their TOML config,
//! their safetensors checkpoint, and a size/cost summary.
//!
//! Each module of the paper has one home named after it ([`alm`], [`agm`], [`mlm`],
//! [`fsm`], [`psm`]); weights are named by where they live, so a checkpoint reads like the
//! model's outline. This crate knows no mesh, audio or feature file formats and no
//! terminal: callers hand it tensors, CSR neighbour lists and paths to its own files.

pub mod agm;
pub mod alm;
pub mod checkpoint;
pub mod config;
pub mod conv;
pub mod error;
pub mod fsm;
pub mod graph;
pub mod init;
pub mod mlm;
pub mod norm;
pub mod psm;
pub mod stage1;
pub mod summary;
pub mod train;

pub use candle_core::{DType, Device, Tensor};
pub use candle_nn::{VarBuilder, VarMap};
pub use checkpoint::{Checkpoint, CheckpointMeta, Expected};
pub use config::{LrSchedule, ModelConfig, Variant};
pub use error::{ModelError, Result};
pub use graph::{FusedFsm, NeighbourGraph};
pub use psm::{Psm, PsmState};
pub use stage1::Stage1;
pub use summary::ModelSummary;
