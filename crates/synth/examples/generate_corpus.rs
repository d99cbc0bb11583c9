//! Generates a corpus and prints its speed:
//! `cargo run --release -p hava-synth --example generate_corpus -- TEMPLATE RIG OUT [SENTENCES] [REGIONS]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        return Err("usage: generate_corpus TEMPLATE RIG OUT [SENTENCES] [REGIONS]".into());
    }
    let mut options = hava_synth::SynthOptions::new(&args[0], &args[1], &args[2]);
    if let Some(n) = args.get(3) {
        options.sentences = n.parse()?;
    }
    options.regions = args.get(4).map(Into::into);
    let summary = hava_synth::generate(&options, &EveryTenth)?;
    println!(
        "{} subjects, {} sequences, {:.1} s of speech, {} frames in {:.2} s: {:.1}x real time ({:.0} frames/s; espeak-ng {:.2} s)",
        summary.subjects.len(),
        summary.sequences,
        summary.audio_seconds,
        summary.frames,
        summary.elapsed_seconds,
        summary.realtime_factor(),
        summary.frames as f64 / summary.elapsed_seconds,
        summary.speech_seconds
    );
    Ok(())
}

/// Prints every tenth sequence and the last.
struct EveryTenth;

impl hava_progress::Progress for EveryTenth {
    fn step(&self, done: u64, total: u64, item: &str) {
        if done.is_multiple_of(10) || done == total {
            eprintln!("{done}/{total} {item}");
        }
    }
}
