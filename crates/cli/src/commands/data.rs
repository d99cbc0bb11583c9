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
    /// Make a training dataset (FaceFormer layout) from talking-head videos named
    /// SPEAKER_SENTENCE.mp4: soundtracks, tracked faces without head pose, head poses,
    /// per-speaker neutral templates.
    #[cfg(feature = "track")]
    FromVideo(FromVideoArgs),
    /// Join FaceFormer-layout datasets (disjoint subjects, one frame rate) into a new folder:
    /// files hard-linked, templates united, precomputed features kept.
    Merge(MergeArgs),
}

#[derive(Args)]
pub struct MergeArgs {
    /// The datasets to join (two or more).
    #[arg(required = true, num_args = 2..)]
    pub inputs: Vec<PathBuf>,
    /// The new dataset folder.
    #[arg(long)]
    pub out: PathBuf,
}

#[cfg(feature = "track")]
#[derive(Args)]
pub struct FromVideoArgs {
    /// Folder of videos (mp4, mov, mkv, avi, webm, m4v), or video files.
    #[arg(required = true)]
    pub videos: Vec<PathBuf>,
    /// The dataset folder to write.
    #[arg(long)]
    pub out: PathBuf,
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
        #[cfg(feature = "track")]
        DataCommand::FromVideo(args) => run_from_video(args),
        DataCommand::Merge(args) => run_merge(args),
    }
}

fn run_merge(args: &MergeArgs) -> Result<()> {
    let summary = hava::data::merge(&args.inputs, &args.out)?;
    println!(
        "{}: {} subjects, {} sequences at {} fps ({} files linked)",
        args.out.display(),
        summary.subjects,
        summary.sequences,
        summary.fps,
        summary.files
    );
    Ok(())
}

#[cfg(feature = "track")]
fn run_from_video(args: &FromVideoArgs) -> Result<()> {
    let mut videos = Vec::new();
    for path in &args.videos {
        if path.is_dir() {
            videos.extend(super::augment::videos_in(path)?);
        } else {
            videos.push(path.clone());
        }
    }
    let models = hava::track::FaceModels::load(&super::track::default_models_dir()?)?;
    let bar = crate::progress::bar(videos.len() as u64, "from-video");
    let summary = hava::track::dataset::from_videos(
        &models,
        &videos,
        &args.out,
        &Default::default(),
        |done, _, file| {
            bar.set_position(done as u64);
            bar.set_message(file.display().to_string());
        },
    )?;
    bar.finish_and_clear();
    println!(
        "{}: {} sequences of {} speaker(s) ({}), {} frames at {:.3} fps, {} filled from neighbours",
        args.out.display(),
        summary.sequences,
        summary.speakers.len(),
        summary.speakers.join(", "),
        summary.frames,
        summary.fps,
        summary.filled_frames
    );
    Ok(())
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
