//! `hava train stage1|stage2`: train the paper's networks on a dataset.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};
use hava::model::ModelConfig;
use hava::train::{SplitChoice, Stage, TrainOptions};

#[derive(Clone, Copy, ValueEnum)]
pub enum StageArg {
    /// Face motion (ALM, AGM, MLM, FsM).
    Stage1,
    /// Head pose (PsM).
    Stage2,
}

#[derive(Args)]
pub struct TrainArgs {
    /// Which network to train.
    #[arg(value_enum)]
    pub stage: StageArg,
    /// The dataset folder.
    #[arg(long)]
    pub data: PathBuf,
    /// Model config (TOML); the built-in default when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder: checkpoints, metrics.jsonl, loss.png.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in OUT exactly where it stopped.
    #[arg(long)]
    pub resume: bool,
    /// Start from this checkpoint's weights (fine-tuning; a packed model works too)
    /// instead of random ones; the learning-rate schedule starts afresh.
    #[arg(long, conflicts_with = "resume")]
    pub init: Option<PathBuf>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the config's epochs.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Override the config's batch size.
    #[arg(long)]
    pub batch: Option<usize>,
    /// Override the config's learning rate.
    #[arg(long)]
    pub lr: Option<f64>,
    /// Split file (default: the standard VOCASET split, or a seeded held-out fraction for
    /// other datasets).
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// Mesh whose faces give the graph, when the dataset has no faces (FaceFormer layout).
    #[arg(long)]
    pub topology: Option<PathBuf>,
    /// The template's rig: its group `train.stage1.mouth_group` weighs the loss when
    /// `train.stage1.mouth_weight` is not 1 (default: the default face's rig for
    /// 468-vertex meshes).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Regions file the rig refers to (FLAME_masks.pkl for crates/synth/rigs/flame.toml).
    #[arg(long)]
    pub regions: Option<PathBuf>,
    /// Cache folder holding the speech model (see `hava setup`).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Stage 1: frames per forward/backward pass inside a batch (gradients summed before
    /// the step: the same update, less memory).
    #[arg(long)]
    pub micro_batch: Option<usize>,
    /// Save the resume state every this many steps (and at every epoch end): what a
    /// killed run loses at most (default 500).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub save_every: Option<u64>,
    /// Stage 1: compose GraphConv from candle ops (the reference) instead of the fused op.
    #[arg(long)]
    pub reference_graph_conv: bool,
}

pub fn run(args: &TrainArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => ModelConfig::load(path)?,
        None => ModelConfig::default(),
    };
    let stage = match args.stage {
        StageArg::Stage1 => Stage::Stage1,
        StageArg::Stage2 => Stage::Stage2,
    };
    let mut options = TrainOptions::new(stage, args.data.clone(), args.out.clone(), config);
    options.config_origin = args.config.as_ref().map(|p| p.display().to_string());
    options.resume = args.resume;
    options.init = args.init.clone();
    options.seed = args.seed;
    options.epochs = args.epochs;
    options.batch = args.batch;
    options.lr = args.lr;
    if let Some(file) = &args.split_file {
        options.split = SplitChoice::File(file.clone());
    }
    options.topology = args.topology.clone();
    options.rig = args.rig.clone();
    options.regions = args.regions.clone();
    options.cache_dir = args.cache_dir.clone();
    options.micro_batch = args.micro_batch;
    if let Some(steps) = args.save_every {
        options.save_every = steps;
    }
    options.fused_graph_conv = !args.reference_graph_conv;
    options.command_line = std::env::args().collect();
    let summary = hava::train::run(&options, &crate::progress::Terminal::new("train"))?;
    let best = summary
        .best_val
        .as_ref()
        .map_or("none".to_string(), |l| format!("{:.6}", l.total));
    println!(
        "{}: {} after {} steps, epoch {}/{}; validation loss best {best} (epoch {}), static baseline {:.6}; {:.1} frames/s",
        summary.run_dir.display(),
        if summary.finished {
            "finished"
        } else {
            "stopped"
        },
        summary.steps,
        summary.epochs_completed,
        summary.epochs,
        // Epochs count from 0 inside the run, from 1 in what people read.
        summary
            .best_epoch
            .map_or("-".to_string(), |e| (e + 1).to_string()),
        summary.baseline_val.total,
        summary.frames_per_second
    );
    println!("best checkpoint: {}", summary.best_checkpoint.display());
    if let Some(plot) = &summary.loss_plot {
        println!("loss curve: {}", plot.display());
    }
    Ok(())
}
