//! Greedy Whisper base transcription of speech files (the weights check, as `hava
//! transcribe` would do it): `cargo run -p hava-features --example transcribe FILE...`.

fn main() {
    let cache = hava_features::setup::resolve_cache_dir(None).expect("cache dir");
    let dir = hava_features::setup::whisper_base_dir(&cache);
    let model = hava_features::whisper::WhisperModel::load(&dir, &candle_core::Device::Cpu)
        .unwrap_or_else(|e| {
            eprintln!("error: {e}");
            std::process::exit(1)
        });
    for path in std::env::args().skip(1) {
        let audio = hava_audio::load_mono(&path, Some(16000)).unwrap_or_else(|e| {
            eprintln!("error: {e}");
            std::process::exit(1)
        });
        let start = std::time::Instant::now();
        match hava_features::transcribe::transcribe(&model, &audio.samples) {
            Ok(t) => println!(
                "{path} ({:.1} s): {}",
                start.elapsed().as_secs_f64(),
                t.text
            ),
            Err(e) => eprintln!("{path}: error: {e}"),
        }
    }
}
