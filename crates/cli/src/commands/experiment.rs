//! `hava experiment synth`: the paper's protocol end to end on the synthetic corpus of the
//! default face (corpus, features, the four stage-1 variants and the pose module, every
//! held-out condition with and without noise, the report).

use std::cell::RefCell;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use hava::experiment::{ExperimentOptions, Progress};
use indicatif::ProgressBar;

use crate::progress;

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

/// Phases as lines on stderr, items on a bar.
struct Terminal {
    bar: RefCell<Option<ProgressBar>>,
    started: Instant,
}

impl Terminal {
    fn finish(&self) {
        if let Some(bar) = self.bar.borrow_mut().take() {
            bar.finish_and_clear();
        }
    }
}

impl Progress for Terminal {
    fn phase(&self, name: &str) {
        self.finish();
        eprintln!("[{:>6.0} s] {name}", self.started.elapsed().as_secs_f64());
    }
    fn step(&self, done: usize, total: usize, item: &str) {
        // Made on the first item, so phases that draw their own bars (training) get none.
        let mut slot = self.bar.borrow_mut();
        let bar = slot.get_or_insert_with(|| progress::bar(0, "experiment"));
        if total > 0 {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        } else {
            bar.inc(1);
        }
        bar.set_message(item.to_string());
    }
    fn note(&self, text: &str) {
        match self.bar.borrow().as_ref() {
            Some(bar) => bar.suspend(|| eprintln!("  {text}")),
            None => eprintln!("  {text}"),
        }
    }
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
    options.train_progress = hava::train::Progress::terminal();
    options.command_line = std::env::args().collect();
    options.resume = args.resume;
    let terminal = Terminal {
        bar: RefCell::new(None),
        started: Instant::now(),
    };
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
