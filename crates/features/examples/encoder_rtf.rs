//! Real-time factor of the Whisper base encoder (feature extraction) on this machine:
//! `cargo run --release -p hava-features --example encoder_rtf [SECONDS]` after `hava setup`.
//! Prints the time per 30-second window and seconds of compute per second of audio.

use std::time::Instant;

use hava_features::whisper::{StitchConfig, WhisperModel};

fn main() {
    let seconds: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let cache = hava_features::setup::resolve_cache_dir(None).expect("cache dir");
    let dir = hava_features::setup::whisper_base_dir(&cache);
    let model = WhisperModel::load(&dir, &candle_core::Device::Cpu).unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(1)
    });
    // Speech-like test signal: amplitude-modulated harmonics (content does not change cost).
    let samples: Vec<f32> = (0..seconds * 16000)
        .map(|i| {
            let t = i as f32 / 16000.0;
            let envelope = 0.5 + 0.5 * (2.0 * std::f32::consts::PI * 3.0 * t).sin();
            envelope
                * (0..5)
                    .map(|h| {
                        (2.0 * std::f32::consts::PI * 150.0 * (h + 1) as f32 * t).sin()
                            / (h + 1) as f32
                    })
                    .sum::<f32>()
                * 0.1
        })
        .collect();
    let window = &samples[..samples.len().min(480_000)];
    model.encode_window(window, 1500).expect("warm-up");
    let start = Instant::now();
    model.encode_window(window, 1500).expect("encode");
    let per_window = start.elapsed().as_secs_f64();
    let stitch = StitchConfig::default();
    let start = Instant::now();
    let features = model.encode(&samples, &stitch).expect("encode");
    let total = start.elapsed().as_secs_f64();
    println!(
        "one 30 s window: {per_window:.2} s (RTF {:.3})",
        per_window / 30.0
    );
    println!(
        "{seconds} s of audio -> {} x {} features in {total:.2} s: RTF {:.3} ({} windows, overlap {} frames)",
        features.frames(),
        features.dim(),
        total / seconds as f64,
        stitch.window_starts(features.frames()).len(),
        stitch.overlap_frames
    );
}
