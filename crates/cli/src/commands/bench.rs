//! `hava bench`: the fast stage-1, stage-2 and Whisper-encoder engines beside the generic
//! candle graphs, the machine's GEMM rate, (when PyTorch is installed) the PyTorch eager
//! twin, and every other stage of `hava animate` per second of audio with the end-to-end
//! sum, then one stage-1 training step with the fused FsM op, the composite candle layers
//! and PyTorch, in one run.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

#[derive(Args)]
pub struct BenchArgs {
    /// Skip the PyTorch twin.
    #[arg(long)]
    pub no_torch: bool,
    /// Only 1 s of audio in the scaling table, one timed Whisper window (candle; the fast
    /// encoder gets one more, the first warming up).
    #[arg(long)]
    pub quick: bool,
    /// Where `hava setup` put the Whisper weights (default: $HAVA_CACHE_DIR, else the
    /// XDG cache folder). Without them the encoder is reported as skipped.
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Skip the training-step comparison (fused FsM op, composite candle layers, PyTorch).
    #[arg(long, conflicts_with = "train_only")]
    pub no_train: bool,
    /// Only the training-step comparison.
    #[arg(long)]
    pub train_only: bool,
}

pub fn run(args: &BenchArgs) -> Result<()> {
    let mut options = hava::engine::bench::BenchOptions::standard()?;
    options.torch = !args.no_torch;
    if let Some(dir) = &args.cache_dir {
        options.whisper_cache_dir = Some(dir.clone());
    }
    if args.quick {
        options.seconds = vec![1.0];
        options.whisper_runs = 1;
    }
    if !args.train_only {
        let report = hava::engine::bench::run(&options).context("benchmark failed")?;
        println!("{report}");
    }
    if !args.no_train {
        let mut train = hava::engine::train_bench::TrainStepOptions::standard()?;
        train.torch = !args.no_torch;
        let report =
            hava::engine::train_bench::run(&train).context("training-step benchmark failed")?;
        println!("{report}");
    }
    Ok(())
}
