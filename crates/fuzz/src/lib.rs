//! hava's fuzz targets: every parser and decoder a stranger's file reaches, as a function of
//! bytes, with the properties each must keep.
//!
//! - The coverage-guided runs are cargo-fuzz's (libFuzzer), in the `fuzz/` folder at the
//!   repository root: each of its targets is one line calling [`run`] here, and
//!   `scripts/fuzz/run.sh` runs them all for a time budget.
//! - `cargo test -p hava-fuzz` replays the committed corpora (`fuzz/corpus/<target>/`, seeds
//!   from the fixtures and inputs the long runs found) and every input that once broke a
//!   target (`fuzz/regressions/<target>/`) through the same functions, on stable Rust.
//!
//! Properties, checked on every input (a violation panics, which libFuzzer reports as a
//! crash and the replay test as a failure):
//! - no panic inside hava's code;
//! - an error is one line that names the file (or the origin the caller gave);
//! - what loads is usable (finite values, indices in range, the rate asked for);
//! - memory: the peak of live heap bytes while a target runs stays under its
//!   [`MemoryBound`], a multiple of the input's size, whatever the headers claim;
//! - time: no input hangs (libFuzzer's `-timeout`; the replay test bounds each input too).

pub mod input;
pub mod memory;
pub mod properties;
pub mod seeds;
mod structured;
pub mod targets;

pub use memory::{MemoryBound, PeakAlloc};

/// One fuzz target.
pub struct Target {
    /// The name of its cargo-fuzz target and of its corpus folders.
    pub name: &'static str,
    /// What it feeds, in a few words.
    pub about: &'static str,
    pub fuzz: fn(&[u8]),
    pub memory: MemoryBound,
    /// Largest input libFuzzer makes for it (`-max_len`).
    pub max_len: usize,
    /// Seconds one input may take before libFuzzer calls it a hang (`-timeout`).
    pub timeout_s: u32,
}

/// The per-input time limit of most targets: far above what any input of theirs takes.
pub const DEFAULT_TIMEOUT_S: u32 = 10;

/// Every target, in the order the runner and the README list them.
pub const TARGETS: &[Target] = targets::ALL;

/// The target called `name`.
pub fn find(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

/// Runs `target` on `data` and checks its memory bound; panics on any violated property.
///
/// The binary must have [`PeakAlloc`] as its global allocator (checked), else the memory
/// property would pass unmeasured.
pub fn run(target: &Target, data: &[u8]) {
    let watch = memory::Watch::start();
    (target.fuzz)(data);
    let peak = watch.peak_bytes();
    let bound = target.memory.bytes_for(data.len());
    assert!(
        peak <= bound,
        "{}: an input of {} bytes held {} heap bytes at once, over its bound of {} ({})",
        target.name,
        data.len(),
        peak,
        bound,
        target.memory
    );
}

/// Runs the target called `name` (what each cargo-fuzz target calls).
pub fn run_named(name: &str, data: &[u8]) {
    let target = find(name).unwrap_or_else(|| panic!("no fuzz target named {name}"));
    run(target, data);
}
