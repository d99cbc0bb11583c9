//! Runs the side-by-side stage-1 benchmark and prints its report.
//! `hava-engine-bench [--no-torch] [--quick]` (`--quick`: 1 and 10 s only).

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut opts = match hava_bench::inference::BenchOptions::standard() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    for a in &args {
        match a.as_str() {
            "--no-torch" => opts.torch = false,
            "--quick" => {
                opts.seconds = vec![1.0, 10.0];
                opts.whisper_runs = 1;
            }
            other => {
                eprintln!("error: unknown argument '{other}' (use --no-torch, --quick)");
                std::process::exit(2);
            }
        }
    }
    match hava_bench::inference::run(&opts) {
        Ok(report) => print!("{report}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
