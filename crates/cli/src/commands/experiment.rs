//! `hava experiment synth`: the paper's protocol end to end on the synthetic corpus of the
//! default face (corpus, features, the four stage-1 variants and the pose module, every
//! held-out condition with and without noise, the report).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use hava::experiment::ExperimentOptions;

use crate::progress::Terminal;

#[derive(Args)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub command: ExperimentCommand,
}

#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Corpus, features, training (4 stage-1 variants + pose), evaluation, report.
    Synth(SynthExperimentArgs),
}

#[derive(Args)]
pub struct SynthExperimentArgs {
    /// Every condition on a tiny corpus with few epochs (minutes; what CI runs).
    #[arg(long)]
    pub quick: bool,
    /// Output folder (empty or absent unless --resume): report.md, report.json and the work.
    #[arg(long, default_value = "experiment-synth")]
    pub out: PathBuf,
    /// Speech-content features: whisper-base (default) or log-mel (faster). Without the
    /// Whisper weights a --quick run falls back to log-mel and says so.
    #[arg(long)]
    pub features: Option<String>,
    /// Base template mesh (default: the project's default face, found like `hava animate`
    /// finds it, from any working directory).
    #[arg(long)]
    pub template: Option<PathBuf>,
    /// The template's rig (default: the default face's rig.toml).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Seed of the corpus, the weights, the batch order and the noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Cache folder holding the speech model (see `hava setup`).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Continue an interrupted run in --out (same settings): the corpus, features and
    /// finished epochs are kept; evaluation and the report are redone.
    #[arg(long)]
    pub resume: bool,
}

pub fn run(args: &ExperimentArgs) -> Result<()> {
    match &args.command {
        ExperimentCommand::Synth(a) => synth(a),
    }
}

fn synth(args: &SynthExperimentArgs) -> Result<()> {
    use hava::animate::template;
    let template_path = match &args.template {
        Some(p) => p.clone(),
        None => template::default_template_path()?,
    };
    let rig = match &args.rig {
        Some(p) => p.clone(),
        None => template_path.with_file_name("rig.toml"),
    };
    let mut options = ExperimentOptions::new(&args.out, &template_path, &rig, args.quick);
    options.features = args.features.clone();
    options.seed = args.seed;
    options.cache_dir = args.cache_dir.clone();
    options.command_line = std::env::args().collect();
    options.resume = args.resume;
    let terminal = Terminal::new("experiment");
    let summary = hava::experiment::run(&options, &terminal)
        .with_context(|| format!("experiment into {}", args.out.display()))?;
    terminal.finish();
    let v = hava::experiment::report::verdict(&summary.outcome.evaluations);
    println!(
        "report: {} ({} evaluations, {:.1} min); LG-GCN lowest E_vl of the variants in {} of {} settings",
        summary.report_md.display(),
        summary.outcome.evaluations.len(),
        summary.outcome.total_seconds / 60.0,
        v.lg_gcn_best_e_vl,
        v.settings
    );
    Ok(())
}
