//! hava's networks, on candle: stage 1 (speech features -> per-vertex displacements:
//! ALM, AGM, MLM, FsM) and stage 2 (log-mel -> head rotation: PsM), their TOML config,
//! their safetensors checkpoint, a size/cost summary, and what training them takes (seeded
//! initial weights, the paper's losses, Adam).
//!
//! Each module of the paper has one home named after it ([`alm`], [`agm`], [`mlm`],
//! [`fsm`], [`psm`]), and [`face_network`] assembles stage 1 from its four; weights are
//! named by where they live, so a checkpoint reads like the model's outline. This crate knows no mesh, audio or feature file formats and no
//! terminal: callers hand it tensors, CSR neighbour lists and paths to its own files.

pub mod adam;
pub mod agm;
pub mod alm;
pub mod checkpoint;
pub mod config;
pub mod conv;
pub mod error;
pub mod face_network;
pub mod fsm;
pub mod graph;
pub mod init;
mod linear;
pub mod mlm;
pub mod norm;
pub mod psm;
pub mod summary;
pub mod train;

pub use candle_core::{DType, Device, Tensor};
pub use candle_nn::{VarBuilder, VarMap};
pub use checkpoint::{Checkpoint, CheckpointMeta, Expected};
pub use config::{LrSchedule, ModelConfig, Variant};
pub use error::{ModelError, Result};
pub use face_network::Stage1;
pub use graph::{FusedFsm, GraphConv, NeighbourGraph};
pub use psm::{Psm, PsmState};
pub use summary::ModelSummary;
