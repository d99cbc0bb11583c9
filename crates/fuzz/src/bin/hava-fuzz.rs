//! `hava-fuzz seeds`: writes the seed corpora to `fuzz/corpus/<target>/` (see
//! `hava_fuzz::seeds`). `hava-fuzz list`: one line per target, `name max_len timeout_s`, for
//! `scripts/fuzz/run.sh`.

use std::process::ExitCode;

fn write_seeds() -> Result<(), String> {
    let corpus = hava_fuzz::seeds::repo().join("fuzz/corpus");
    let seeds = hava_fuzz::seeds::all()?;
    for seed in &seeds {
        let dir = corpus.join(seed.target);
        let path = dir.join(&seed.name);
        std::fs::create_dir_all(&dir)
            .and_then(|()| std::fs::write(&path, &seed.bytes))
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    for target in hava_fuzz::TARGETS {
        let n = seeds.iter().filter(|s| s.target == target.name).count();
        println!("{:<24} {n} seeds", target.name);
    }
    Ok(())
}

fn main() -> ExitCode {
    let result = match std::env::args().nth(1).as_deref() {
        Some("seeds") => write_seeds(),
        Some("list") => {
            for target in hava_fuzz::TARGETS {
                println!("{} {} {}", target.name, target.max_len, target.timeout_s);
            }
            Ok(())
        }
        _ => Err("usage: hava-fuzz seeds | list".into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
