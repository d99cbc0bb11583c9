//! hava's dedicated CPU inference path. The generic candle graph in `hava-model` is the
//! reference; this crate runs the same networks (stage 1 in [`stage1`], the pose module in
//! [`stage2`], hava-features' Whisper base encoder in [`whisper`]) as hand-arranged kernels
//! over plain f32
//! buffers (fused GraphConv layers on a tuned GEMM, CSR neighbour sums, precomputed
//! per-template terms, rayon over frames, reused buffers, chunked streaming), and measures
//! itself against the reference, the machine's GEMM rate and PyTorch in one run
//! ([`bench`]).
//!
//! It knows no file formats except the weights it is handed and the mesh it may load for a
//! benchmark; it never depends on a terminal.

pub mod bench;
pub mod error;
pub mod fsm_op;
pub mod fused;
pub mod kernels;
pub mod mesh;
pub mod stage1;
pub mod stage2;
pub mod testing;
pub mod train_bench;
pub mod weights;
pub mod whisper;

pub use error::{EngineError, Result};
pub use stage1::{Stage1Engine, Stage1Timings, Workspace};
pub use stage2::{PsmEngine, PsmStream};
pub use weights::NamedWeights;
pub use whisper::{FastWhisperBase, WhisperEncoderEngine, WhisperWorkspace};
