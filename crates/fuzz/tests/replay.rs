//! Replays every committed corpus input and every past finding through its target, on
//! stable Rust, so `cargo test` keeps what the fuzzer established (`fuzz/corpus/<target>/`,
//! `fuzz/regressions/<target>/`). One test, so the heap accounting sees one input at a time.

use std::time::{Duration, Instant};

#[global_allocator]
static ALLOC: hava_fuzz::PeakAlloc = hava_fuzz::PeakAlloc;

/// Far above any input's time (milliseconds, under a debug build's opt-level 1); a hang
/// shows as this, not as a stuck test.
const PER_INPUT: Duration = Duration::from_secs(20);

#[test]
fn every_corpus_and_regression_input_keeps_the_properties() {
    let fuzz = hava_fuzz::seeds::repo().join("fuzz");
    let mut replayed = 0;
    for target in hava_fuzz::TARGETS {
        let mut inputs = Vec::new();
        for folder in ["corpus", "regressions"] {
            let dir = fuzz.join(folder).join(target.name);
            if let Ok(entries) = std::fs::read_dir(&dir) {
                inputs.extend(
                    entries
                        .filter_map(|e| e.ok())
                        .map(|e| e.path())
                        .filter(|p| p.is_file()),
                );
            }
        }
        inputs.sort();
        assert!(
            !inputs.is_empty() || target.name.ends_with("_structured"),
            "{}: no corpus (run `cargo run -p hava-fuzz -- seeds`)",
            target.name
        );
        for path in inputs {
            let data = std::fs::read(&path).unwrap();
            let start = Instant::now();
            let outcome = std::panic::catch_unwind(|| hava_fuzz::run(target, &data));
            if let Err(panic) = outcome {
                let message = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                panic!("{} on {}: {message}", target.name, path.display());
            }
            let took = start.elapsed();
            assert!(
                took < PER_INPUT,
                "{} on {} took {took:?}",
                target.name,
                path.display()
            );
            replayed += 1;
        }
    }
    println!(
        "replayed {replayed} inputs through {} targets",
        hava_fuzz::TARGETS.len()
    );
    assert!(replayed > 0);
}
