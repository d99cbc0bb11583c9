//! `hava bench`: the fast stage-1 engine beside the generic candle graph, the machine's
//! GEMM rate and (when PyTorch is installed) the PyTorch eager twin, in one run.

use anyhow::Result;
use clap::Args;

#[derive(Args)]
pub struct BenchArgs {
    /// Skip the PyTorch twin.
    #[arg(long)]
    pub no_torch: bool,
    /// Only 1 s of audio in the scaling table.
    #[arg(long)]
    pub quick: bool,
}

pub fn run(args: &BenchArgs) -> Result<()> {
    let mut options = hava::engine::bench::BenchOptions::standard()?;
    options.torch = !args.no_torch;
    if args.quick {
        options.seconds = vec![1.0];
    }
    let report = hava::engine::bench::run(&options)?;
    println!("{report}");
    Ok(())
}
