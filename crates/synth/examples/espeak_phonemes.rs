//! Prints the phoneme timings espeak-ng gives for a text, to inspect a language's mnemonics:
//! `cargo run -p hava-synth --example espeak_phonemes -- fr-fr "Bonjour à tous"`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let voice = args.next().unwrap_or_else(|| "en-us".into());
    let text = args.collect::<Vec<_>>().join(" ");
    let voice = hava_synth::espeak::Voice {
        name: voice,
        rate_wpm: 175,
        pitch: 50,
        range: 50,
    };
    let u = hava_synth::espeak::synthesize(&text, &voice)?;
    println!(
        "{} samples at {} Hz ({:.2} s)",
        u.samples.len(),
        u.sample_rate,
        u.duration_s()
    );
    for p in &u.phonemes {
        println!("{:>7.3} {:>7.3}  {:8}", p.start_s, p.end_s, p.name);
    }
    Ok(())
}
