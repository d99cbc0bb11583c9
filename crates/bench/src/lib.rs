//! hava-engine measured against its references, kept out of the engine's library.
//!
//! - [`inference`]: the side-by-side benchmark behind `hava bench` (the machine's GEMM
//!   rate, the fast stage 1, stage 2 and Whisper encoder beside candle and PyTorch, and
//!   every stage of `hava animate` per second of audio).
//! - [`train_step`]: one stage-1 training step with the fused FsM op, the composite candle
//!   layers and PyTorch.
//! - [`spread`]: the deciding ratios over repeated runs (`hava bench --repeat N`).
//! - [`reference`] and [`mesh`]: seeded reference models and inputs, and the meshes they
//!   run on (FLAME from the shared assets, or a generated grid of its size); the
//!   benchmarks check the fast paths against them, and so do the engine's tests.
//!
//! It never draws on a terminal: reports are values that print themselves.

pub mod error;
pub mod inference;
pub mod mesh;
pub mod reference;
pub mod spread;
pub mod train_step;
mod twin;

pub use error::{BenchError, Result};
