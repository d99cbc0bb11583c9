//! `hava data ...`: dataset tools.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, Subcommand};

#[derive(Args)]
pub struct DataArgs {
    #[command(subcommand)]
    pub command: DataCommand,
}

#[derive(Subcommand)]
pub enum DataCommand {
    /// Validate a dataset (VOCASET, FaceFormer/CodeTalker or MeshTalk layout) and report
    /// subjects, sequences, frames, missing files, duration and vertex-count mismatches, NaNs.
    Check(CheckArgs),
    /// Generate a synthetic talking-head corpus (FaceFormer layout plus pose tracks).
    Synth(super::synth::SynthArgs),
}

#[derive(Args)]
pub struct CheckArgs {
    /// The dataset folder.
    pub dir: PathBuf,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Mesh frame rate, when it differs from the layout's default.
    #[arg(long)]
    pub fps: Option<f64>,
}

pub fn run(args: &DataArgs) -> Result<()> {
    match &args.command {
        DataCommand::Check(check) => run_check(check),
        DataCommand::Synth(synth) => super::synth::run(synth),
    }
}

fn run_check(args: &CheckArgs) -> Result<()> {
    let mut options = hava::data::CheckOptions::default();
    options.open.fps = args.fps;
    let report = hava::data::check_with(&args.dir, &options);
    if args.json {
        println!("{}", report.to_json());
    } else {
        println!("{report}");
    }
    if !report.is_ok() {
        bail!(
            "{}: the dataset has {} error(s)",
            args.dir.display(),
            report.errors
        );
    }
    Ok(())
}
