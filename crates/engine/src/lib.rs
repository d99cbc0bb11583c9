//! hava's dedicated CPU inference path. The generic candle graph in `hava-model` is the
//! reference; this crate runs the same networks (stage 1 in [`face_engine`], the pose
//! module in [`pose_engine`], hava-features' Whisper base encoder in [`whisper`]) as
//! hand-arranged kernels over plain f32 buffers (fused GraphConv layers on a tuned GEMM,
//! CSR neighbour sums, precomputed per-template terms, rayon over frames, reused buffers,
//! chunked streaming). The same GraphConv kernel ([`graph_conv`]) also runs stage 1's
//! fusion module for training, as a candle op with its own backward
//! ([`fsm_training_op`]). hava-bench measures all of it against the references.
//!
//! It knows no file formats except the weights it is handed; it never depends on a
//! terminal.

pub mod error;
pub mod face_engine;
pub mod fsm_training_op;
pub mod graph_conv;
pub mod kernels;
pub mod pose_engine;
pub mod weights;
pub mod whisper;

pub use error::{EngineError, Result};
pub use face_engine::{Stage1Engine, Stage1Timings, Workspace};
pub use fsm_training_op::FusedFsmOp;
pub use pose_engine::{PsmEngine, PsmStream};
pub use weights::NamedWeights;
pub use whisper::{FastWhisperBase, WhisperEncoderEngine, WhisperWorkspace};
