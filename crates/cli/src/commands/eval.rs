//! `hava eval`: the paper's metrics for checkpoints and baselines on a dataset split, and
//! `hava eval --table RUN...` to lay results out as the paper's tables.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use hava::eval::{EvalOptions, ModelChoice};

#[derive(Args)]
pub struct EvalArgs {
    /// The dataset folder.
    #[arg(long, required_unless_present = "table")]
    pub data: Option<PathBuf>,
    /// Models to evaluate: checkpoint paths, or the baselines `template` (static
    /// template) and `mean-offset` (mean training offset). Repeatable.
    #[arg(long = "model", required_unless_present = "table")]
    pub models: Vec<String>,
    /// Split to evaluate.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Split file (default: the standard VOCASET split).
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// Add white Gaussian noise at this SNR (dB) before feature extraction.
    #[arg(long)]
    pub noise_snr: Option<f64>,
    /// Seed of the noise.
    #[arg(long, default_value_t = 0)]
    pub noise_seed: u64,
    /// Region masks (FLAME_masks.pkl, or a regions.json); the default face's are built in.
    #[arg(long)]
    pub regions: Option<PathBuf>,
    /// Rig whose [landmarks] name the articulation metrics' vertices (lip gap, mouth
    /// width, inter-ocular scale); the default face's is built in. FLAME:
    /// crates/synth/rigs/flame.toml with --regions FLAME_masks.pkl.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Mesh whose faces give stage 1's graph (layouts that store no faces, e.g. FLAME's
    /// template for VOCASET); the default face's are built in.
    #[arg(long)]
    pub topology: Option<PathBuf>,
    /// Folder for results.json/csv/md, heatmaps and pose curves.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Lay out earlier results (results.json files or their folders) as the paper's tables.
    #[arg(long, num_args = 1.., conflicts_with_all = ["data", "models"])]
    pub table: Vec<PathBuf>,
}

pub fn run(args: &EvalArgs) -> Result<()> {
    if !args.table.is_empty() {
        let runs = hava::eval::tables::read_runs(&args.table)?;
        println!("{}", hava::eval::tables::paper_tables(&runs));
        return Ok(());
    }
    let Some(data) = &args.data else {
        bail!("--data is required");
    };
    let models = args
        .models
        .iter()
        .map(|m| ModelChoice::parse(m))
        .collect::<Vec<_>>();
    let mut options = EvalOptions::new(data, models);
    options.split = args.split.clone();
    options.split_file = args.split_file.clone();
    options.noise_snr_db = args.noise_snr;
    options.noise_seed = args.noise_seed;
    options.regions = args.regions.clone();
    options.rig = args.rig.clone();
    options.topology = args.topology.clone();
    options.out = args.out.clone();
    let report = hava::eval::run(&options, &())?;
    println!("{}", hava::eval::report::terminal_table(&report));
    if let Some(out) = &args.out {
        println!("results written to {}", out.display());
    }
    Ok(())
}
