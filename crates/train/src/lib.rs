//! hava's training: stage 1 (speech features -> vertices) and stage 2 (log-mel -> head
//! pose) on any dataset hava-data opens, with the paper's losses and schedule (Adam, lr
//! 1e-4; stage 1: batches of 64 consecutive frames, 50 epochs; stage 2: 8 windows of 30
//! frames, 1 epoch; all from the model config, all overridable).
//!
//! A run lives in one folder:
//!
//! | file | what |
//! |------|------|
//! | `best.safetensors` | hava-model checkpoint of the epoch with the lowest validation loss |
//! | `last.safetensors` | checkpoint after the latest epoch |
//! | `state.safetensors` | resume state: weights, Adam moments and step, epoch/batch position, metrics so far |
//! | `metrics.jsonl` | one JSON object per line: `start`, `step` (every `log_every` steps), `epoch`, `resume` |
//! | `loss.png` | train / validation loss per epoch |
//! | `config.toml` | the effective model config |
//! | `cache/` | network inputs too large for memory (features, mels), one `.npy` per sequence |
//!
//! Training is deterministic for a seed: weights come from hava-model's seeded
//! initialiser, each epoch's batch order from the seed and the epoch number alone, and
//! `--resume` after a kill continues from the last saved state to the same weights as a
//! run that was never interrupted.
//!
//! Data is streamed: vertex frames are read per batch from the dataset's memory-mapped
//! arrays; speech features are computed once per run (or read from the dataset's
//! `features/<backend>/` folder that `hava features` fills) and kept in memory only when
//! they fit [`TrainOptions::memory_budget`]. [`TrainOptions::micro_batch`] splits each
//! stage-1 batch into parts whose gradients are summed before the step, so the paper's
//! batch of 64 FLAME frames fits in memory.
//!
//! Stage 2's input is defined once, in [`inputs::psm_input`]: inference feeds a stage-2
//! checkpoint through the same function.
//!
//! Stage 1's loop is `face_training`, stage 2's `pose_training`; the losses, seeded
//! initialiser and Adam they step with are hava-model's. A run reports to the
//! [`Progress`] it is handed (a phase per epoch, a step per batch with its loss and speed,
//! a note per finished epoch) and draws nothing itself: the CLI does.

mod error;
mod face_training;
pub mod inputs;
mod options;
mod plan;
mod pose_training;
mod run;
pub mod state;

use std::path::Path;

pub use error::{Result, TrainError};
pub use options::{Losses, RunSummary, SplitChoice, Stage, TrainOptions};
// The progress sink `run` and `evaluate` report to, so callers need not name hava-progress.
pub use face_training::{Topology, topology};
pub use hava_progress::Progress;

/// The seed of a run: the one asked for, else the saved one when resuming, else 0.
fn seed_of(options: &TrainOptions) -> Result<u64> {
    if !options.resume {
        return Ok(options.seed.unwrap_or(0));
    }
    let path = options.out.join(state::STATE_FILE);
    let saved = state::load_state(&path, &candle_core::Device::Cpu)?
        .position
        .seed;
    match options.seed {
        Some(s) if s != saved => Err(TrainError::Resume {
            path,
            message: format!("the run was started with seed {saved}, not {s}"),
        }),
        _ => Ok(saved),
    }
}

/// Trains (or, with [`TrainOptions::resume`], continues) the stage `options.stage` and
/// says how it went.
pub fn run(options: &TrainOptions, progress: &dyn Progress) -> Result<RunSummary> {
    let seed = seed_of(options)?;
    match options.stage {
        Stage::Stage1 => face_training::train(options, seed, progress),
        Stage::Stage2 => pose_training::train(options, seed, progress),
    }
}

/// Validation losses of `checkpoint` on the validation split `options` select, computed
/// exactly as a run computes them for its epochs.
pub fn evaluate(
    options: &TrainOptions,
    checkpoint: &Path,
    progress: &dyn Progress,
) -> Result<Losses> {
    let seed = options.seed.unwrap_or(0);
    match options.stage {
        Stage::Stage1 => face_training::evaluate(options, seed, checkpoint, progress),
        Stage::Stage2 => pose_training::evaluate(options, seed, checkpoint, progress),
    }
}
