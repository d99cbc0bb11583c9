//! hava's experiments: the paper's protocol reproduced end to end on the synthetic corpus
//! of a template (by default the project's 468-vertex face), as `hava experiment synth`.
//!
//! [`run`] does, into one folder:
//!
//! 1. `corpus/`: a hava-synth corpus laid out by [`plan::CorpusPlan`] (training voices,
//!    held-out voices, held-out sentences, cross-language voices, unseen head shapes) and
//!    `split.txt`, the split file hava-train and hava-eval read;
//! 2. `corpus/features/<backend>/`: the speech-content features, precomputed once
//!    (Whisper base, the project's speech model, unless asked otherwise);
//! 3. `runs/<variant>/`: stage 1 trained four times, the paper's ablations (LG-GCN, L-GCN,
//!    G-GCN, LG-MLP), and `runs/pose/`: stage 2 (PsM);
//! 4. `models/`: the checkpoints evaluated, `lg-gcn.safetensors` holding stage 1 and PsM
//!    (the full model, as `hava animate --model` takes it);
//! 5. `eval/<condition>/<noise>/`: hava-eval on each held-out condition, noiseless and at
//!    20 dB and 10 dB SNR, for the four variants and the baselines (static template, mean
//!    training offset): results, heatmaps, pose curves;
//! 6. `report.md` (tables, figures, the command, corpus facts) and `report.json`.
//!
//! Whatever the numbers are is what the report says. Progress goes through the
//! [`hava_progress::Progress`] it is handed; this crate prints nothing.
//!
//! Resuming ([`ExperimentOptions::resume`]) continues an interrupted run in the same folder
//! with the same settings (`experiment.json` holds them): a finished corpus
//! (`corpus.json`) is kept, features already written are skipped, each training resumes
//! from its last epoch (a finished one is read back as it is), and evaluation and the
//! report are redone.

mod checkpoint;
mod error;
mod features;
mod folder;
mod options;
mod outcome;
pub mod plan;
pub mod report;
mod run;

pub use checkpoint::assemble_checkpoint;
pub use error::{ExperimentError, Result};
pub use features::{FeatureChoice, choose_features};
pub use options::{ExperimentOptions, NOISE_SNR_DB, VARIANTS, noise_slug};
pub use outcome::{EvaluationRecord, ExperimentSummary, Outcome, TrainingRecord};
pub use plan::{Condition, CorpusPlan, Sizes};
pub use run::run;
