//! What a training run is asked to do ([`TrainOptions`]) and what it reports back
//! ([`RunSummary`], [`Losses`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hava_data::OpenOptions;
use hava_model::{Device, ModelConfig};
use serde::Serialize;

/// Which network a run trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Speech features -> per-vertex displacements (ALM, AGM, MLM, FsM).
    Stage1,
    /// Log-mel -> head rotation (PsM).
    Stage2,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Stage1 => "stage1",
            Stage::Stage2 => "stage2",
        }
    }
}

/// Which sequences train and which validate.
#[derive(Debug, Clone, PartialEq)]
pub enum SplitChoice {
    /// VOCASET's standard split (`train` / `val`, via hava-data). When the dataset has no
    /// sequence in either (its subjects are not VOCASET's, e.g. the synthetic corpus), a
    /// held-out fraction of [`TrainOptions::holdout_fraction`] of the sequences, chosen
    /// by the run's seed, validates instead; a warning says so.
    Auto,
    /// A split file (hava-data's text or JSON format); the splits named
    /// [`TrainOptions::train_split`] and [`TrainOptions::val_split`] are used and must
    /// not be empty.
    File(PathBuf),
    /// Hold out a fraction of the sequences (seeded) regardless of their subjects.
    Holdout,
}

/// Everything a run needs. [`TrainOptions::new`] fills the defaults; every field is public
/// so a command line can override any of them.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub stage: Stage,
    /// Dataset folder (any layout hava-data opens).
    pub data: PathBuf,
    pub data_options: OpenOptions,
    /// The model configuration (widths, features, training defaults).
    pub config: ModelConfig,
    /// Where the config came from (a path, or a note), for provenance.
    pub config_origin: Option<String>,
    /// Run folder: checkpoints, metrics, resume state.
    pub out: PathBuf,
    /// Continue the run in `out` from its saved state instead of starting afresh.
    pub resume: bool,
    /// A new run starts from this checkpoint's weights (fine-tuning) instead of random
    /// ones: every weight the stage trains must be there with the same shape; others
    /// (a packed model's other stage) are ignored. The optimizer and schedule start afresh.
    pub init: Option<PathBuf>,
    /// Seed of weight initialisation, shuffling and the hold-out split. `None`: 0 for a
    /// new run, the saved seed when resuming.
    pub seed: Option<u64>,
    /// Overrides `train.stageN.epochs` of the config.
    pub epochs: Option<usize>,
    /// Overrides `train.stageN.batch` (stage 1: frames; stage 2: sequences).
    pub batch: Option<usize>,
    /// Overrides `train.stageN.lr`.
    pub lr: Option<f64>,
    /// Overrides `train.stage2.seq_len`.
    pub seq_len: Option<usize>,
    /// Stage 1: frames per forward/backward pass inside a batch. The gradients of the
    /// parts are summed before the Adam step, and the parts' losses add up to the whole
    /// batch's (velocity pairs across part boundaries included), so the update is the
    /// batch's; only peak memory shrinks (FLAME at batch 64 needs more than 16 GB in one
    /// pass). `None`: the whole batch at once.
    pub micro_batch: Option<usize>,
    /// Stage 1's GraphConv layers as hava-engine's fused op (forward and backward in one
    /// pass each, CPU only); `false`, or a non-CPU device: composed from candle ops, the
    /// reference the fused op is tested against.
    pub fused_graph_conv: bool,
    pub split: SplitChoice,
    pub train_split: String,
    pub val_split: String,
    /// Fraction of sequences held out for validation when [`SplitChoice::Holdout`] applies.
    pub holdout_fraction: f64,
    /// Mesh file (PLY/OBJ) whose faces give stage 1's graph; `None`: the dataset's own
    /// faces (MeshTalk layout). VOCASET and FaceFormer layouts store no faces, so stage 1
    /// on them needs this (FLAME's template for VOCASET).
    pub topology: Option<PathBuf>,
    /// The template's rig (hava-synth's format): its groups give the mouth loss weights
    /// (`train.stage1.mouth_weight`); `None`: the default face's for 468-vertex meshes.
    pub rig: Option<PathBuf>,
    /// Regions file the rig refers to (FLAME_masks.pkl for FLAME's rig).
    pub regions: Option<PathBuf>,
    /// Where `hava setup` put model weights (Whisper), for feature backends that need them.
    pub cache_dir: Option<PathBuf>,
    /// Inputs (features, mels) above this many bytes are cached on disk under `RUN/cache/`
    /// instead of in memory.
    pub memory_budget: usize,
    /// Resume state is saved every this many steps (and at every epoch end).
    pub save_every: u64,
    /// A metrics line for training is written every this many steps.
    pub log_every: u64,
    /// Stop after this many steps in total, saving the resume state (a graceful kill).
    pub stop_after: Option<u64>,
    pub device: Device,
    /// The command line that started the run, for provenance.
    pub command_line: Vec<String>,
    /// Git revision of the code; `None`: asked of git in the source tree, if there is one.
    pub git_revision: Option<String>,
}

impl TrainOptions {
    /// Defaults: the paper's schedule from `config`, VOCASET's split with the hold-out
    /// fallback, 10% held out, 512 MiB of inputs in memory, state saved every 500 steps,
    /// a metrics line every 10 steps, CPU.
    pub fn new(
        stage: Stage,
        data: impl AsRef<Path>,
        out: impl AsRef<Path>,
        config: ModelConfig,
    ) -> Self {
        Self {
            stage,
            data: data.as_ref().to_path_buf(),
            data_options: OpenOptions::default(),
            config,
            config_origin: None,
            out: out.as_ref().to_path_buf(),
            resume: false,
            init: None,
            seed: None,
            epochs: None,
            batch: None,
            lr: None,
            seq_len: None,
            micro_batch: None,
            fused_graph_conv: true,
            split: SplitChoice::Auto,
            train_split: "train".into(),
            val_split: "val".into(),
            holdout_fraction: 0.1,
            topology: None,
            rig: None,
            regions: None,
            cache_dir: None,
            memory_budget: 512 << 20,
            save_every: 500,
            log_every: 10,
            stop_after: None,
            device: Device::Cpu,
            command_line: Vec::new(),
            git_revision: None,
        }
    }

    /// The config with the command-line overrides applied.
    pub fn effective_config(&self) -> ModelConfig {
        let mut cfg = self.config.clone();
        match self.stage {
            Stage::Stage1 => {
                let t = &mut cfg.train.stage1;
                if let Some(e) = self.epochs {
                    t.epochs = e;
                }
                if let Some(b) = self.batch {
                    t.batch = b;
                }
                if let Some(lr) = self.lr {
                    t.lr = lr;
                }
            }
            Stage::Stage2 => {
                let t = &mut cfg.train.stage2;
                if let Some(e) = self.epochs {
                    t.epochs = e;
                }
                if let Some(b) = self.batch {
                    t.batch = b;
                }
                if let Some(lr) = self.lr {
                    t.lr = lr;
                }
                if let Some(l) = self.seq_len {
                    t.seq_len = l;
                }
            }
        }
        cfg
    }
}

/// A loss and its named parts, averaged over a set of batches (or a validation pass).
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Losses {
    /// The trained objective (stage 1: `reconstruction + lambda * velocity`; stage 2:
    /// squared L2 of the rotation vector).
    pub total: f64,
    /// Stage 1: `reconstruction` (mean |error| per coordinate, dataset units), `velocity`,
    /// and in validation `mve_mm` (mean vertex distance, mm). Stage 2 in validation:
    /// `angle_deg` (mean angle between predicted and true rotation, degrees).
    pub parts: BTreeMap<String, f64>,
}

impl Losses {
    pub fn part(&self, name: &str) -> Option<f64> {
        self.parts.get(name).copied()
    }
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub stage: Stage,
    pub run_dir: PathBuf,
    /// All epochs done (false after [`TrainOptions::stop_after`]).
    pub finished: bool,
    /// Adam steps in total, over every session of the run.
    pub steps: u64,
    pub epochs_completed: u64,
    pub epochs: u64,
    pub seed: u64,
    /// How the sequences were split (e.g. `vocaset standard`, `held out 10% (seed 3)`).
    pub split: String,
    pub train_sequences: usize,
    pub val_sequences: usize,
    pub train_frames: usize,
    /// Validation losses of the trivial prediction: the static template (stage 1) or the
    /// zero pose (stage 2).
    pub baseline_val: Losses,
    /// Validation losses of the best epoch so far (lowest `total`), and which it was.
    pub best_val: Option<Losses>,
    pub best_epoch: Option<u64>,
    pub last_val: Option<Losses>,
    /// Training throughput of this session: mesh frames per second of step time.
    pub frames_per_second: f64,
    pub best_checkpoint: PathBuf,
    pub last_checkpoint: PathBuf,
    pub metrics: PathBuf,
    /// The loss curve, when it could be drawn.
    pub loss_plot: Option<PathBuf>,
}
