//! The `hava` command: wires the library's pipeline to subcommands and turns errors into
//! one clear message and a non-zero exit. No pipeline logic lives here.

mod commands;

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
    /// Describe files: audio, meshes, npy/npz arrays, pickles.
    Info(commands::info::InfoArgs),
    /// Dataset tools: check.
    Data(commands::data::DataArgs),
    /// Model tools: summary.
    Model(commands::model::ModelArgs),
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
    let cli = Cli::parse();
    init_logging(cli.verbose);
    let result = match cli.command {
        Command::Info(args) => commands::info::run(&args),
        Command::Data(args) => commands::data::run(&args),
        Command::Model(args) => commands::model::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
