//! The `hava` command: wires the library's pipeline to subcommands and turns errors into
//! one clear message and a non-zero exit. No pipeline logic lives here.

mod commands;
mod progress;

use std::io::IsTerminal;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "hava",
    version,
    about = "Speech in, an animated 3D talking head with controllable head pose out",
    propagate_version = true
)]
struct Cli {
    /// More log output on stderr (-v: debug, -vv: trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,

    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Animate a talking head from speech: mesh sequences, npy, GLB, preview video.
    Animate(commands::animate::AnimateArgs),
    /// Describe files: audio, meshes, npy/npz arrays, pickles.
    Info(commands::info::InfoArgs),
    /// Fetch and verify the pretrained speech model (Whisper base) into the cache.
    Setup(commands::setup::SetupArgs),
    /// Dataset tools: check, synth.
    Data(commands::data::DataArgs),
    /// Train stage 1 (face motion) or stage 2 (head pose) on a dataset.
    Train(commands::train::TrainArgs),
    /// Attach head pose tracks from 2D face trackers to a dataset (pose augmentation).
    AugmentPose(commands::augment::AugmentArgs),
    /// Precompute speech-content features for a dataset.
    Features(commands::features::FeaturesArgs),
    /// Evaluate checkpoints and baselines with the paper's metrics.
    Eval(commands::eval::EvalArgs),
    /// Compare a model's lips with real people's: track talking-head videos, animate their speech.
    #[cfg(feature = "track")]
    EvalVideo(commands::eval_video::EvalVideoArgs),
    /// Reproduce the paper's experiments end to end (synth: on the synthetic corpus).
    Experiment(commands::experiment::ExperimentArgs),
    /// Model tools: summary.
    Model(commands::model::ModelArgs),
    /// Benchmark the inference engine against the generic path and PyTorch.
    Bench(commands::bench::BenchArgs),
    /// ARKit-52 weights from tracked or animated face motion (compared with MediaPipe's scores).
    Arkit(commands::arkit::ArkitArgs),
    /// Track faces in talking-head video: landmarks, head pose, blendshapes (MediaPipe in-process).
    #[cfg(feature = "track")]
    Track(commands::track::TrackArgs),
    /// Transcribe speech with Whisper base (checks the speech model).
    Transcribe(commands::transcribe::TranscribeArgs),
    /// Serve live animation over WebSocket, and the viewer page (docs/serve.md).
    Serve(commands::serve::ServeArgs),
}

fn init_logging(verbose: u8) {
    let default_level = match verbose {
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("HAVA_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .without_time()
        .init();
}

fn main() -> ExitCode {
    // Output piped into `head` and closed early ends the program quietly, as Unix tools
    // do, instead of a panic on the next print.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of a signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    init_logging(cli.verbose);
    let result = match cli.command {
        Command::Animate(args) => commands::animate::run(&args),
        Command::Info(args) => commands::info::run(&args),
        Command::Setup(args) => commands::setup::run(&args),
        Command::Data(args) => commands::data::run(&args),
        Command::Train(args) => commands::train::run(&args),
        Command::AugmentPose(args) => commands::augment::run(&args),
        Command::Features(args) => commands::features::run(&args),
        Command::Eval(args) => commands::eval::run(&args),
        #[cfg(feature = "track")]
        Command::EvalVideo(args) => commands::eval_video::run(&args),
        Command::Experiment(args) => commands::experiment::run(&args),
        Command::Model(args) => commands::model::run(&args),
        Command::Bench(args) => commands::bench::run(&args),
        #[cfg(feature = "track")]
        Command::Track(args) => commands::track::run(&args),
        Command::Arkit(args) => commands::arkit::run(&args),
        Command::Transcribe(args) => commands::transcribe::run(&args),
        Command::Serve(args) => commands::serve::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", error_line(&err));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, each cause once: library errors often name
/// their source in their own message too (`file: No such file or directory`).
fn error_line(err: &anyhow::Error) -> String {
    let mut line = err.to_string();
    for cause in err.chain().skip(1) {
        let text = cause.to_string();
        if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
    }
    line
}
