//! Live features equal the offline extraction of the whole audio, whatever the pieces the
//! audio arrives in: Whisper's stitched windows (on the tiny random-weight model of
//! `scripts/fixtures/whisper_tiny.py`) and log-mel.

use std::path::Path;

use candle_core::Device;
use hava_features::SpeechFeatures;
use hava_features::backends::{LogMel, WhisperBase};
use hava_features::whisper::{StitchConfig, WhisperModel, convert};
use hava_rng::SplitMix64;

fn tiny_whisper(stitch: StitchConfig) -> (tempfile::TempDir, WhisperBase) {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/whisper_tiny");
    let dir = tempfile::tempdir().unwrap();
    convert::convert_file(
        &fixtures.join("model.bin"),
        &dir.path().join("model.safetensors"),
    )
    .unwrap();
    for f in ["vocabulary.txt", "config.json"] {
        std::fs::copy(fixtures.join(f), dir.path().join(f)).unwrap();
    }
    let model = WhisperModel::load(dir.path(), &Device::Cpu).unwrap();
    let backend = WhisperBase::from_model(model, stitch).unwrap();
    (dir, backend)
}

fn signal(samples: usize) -> Vec<f32> {
    (0..samples)
        .map(|i| ((i as f32 * 0.013).sin() + (i as f32 * 0.0007).cos()) * 0.2)
        .collect()
}

/// The live rows of `samples` pushed in random pieces of 1..=`max_piece` samples, and the
/// number of rows handed out before `finish`.
fn live_rows(
    backend: &dyn SpeechFeatures,
    samples: &[f32],
    max_piece: u64,
    seed: u64,
) -> (Vec<f32>, usize) {
    let mut live = backend.live().unwrap().expect("a live backend");
    let mut rng = SplitMix64::new(seed);
    let mut rows = Vec::new();
    let mut at = 0;
    while at < samples.len() {
        let piece = (1 + rng.below(max_piece) as usize).min(samples.len() - at);
        live.push(&samples[at..at + piece], &mut rows).unwrap();
        at += piece;
        // Rows never run ahead of the audio by less than the look-ahead allows.
        let dim = backend.dim();
        assert!(rows.len() / dim <= at.div_ceil(320).max(at / 160 + 1));
    }
    let before_finish = rows.len() / backend.dim();
    live.finish(&mut rows).unwrap();
    (rows, before_finish)
}

#[test]
fn whisper_live_rows_equal_the_stitched_extraction() {
    for (stitch, seconds) in [
        // Overlapping windows with a cross-fade, the last one fitted.
        (
            StitchConfig {
                window_frames: 60,
                overlap_frames: 30,
                fit_frames: 10,
            },
            5.37,
        ),
        // No overlap, padded windows.
        (
            StitchConfig {
                window_frames: 50,
                overlap_frames: 0,
                fit_frames: 0,
            },
            3.01,
        ),
        // A small overlap (a one-row ramp) and audio shorter than one window.
        (
            StitchConfig {
                window_frames: 64,
                overlap_frames: 6,
                fit_frames: 16,
            },
            1.1,
        ),
        (
            StitchConfig {
                window_frames: 64,
                overlap_frames: 6,
                fit_frames: 16,
            },
            4.0,
        ),
    ] {
        let (_dir, backend) = tiny_whisper(stitch);
        let samples = signal((seconds * 16000.0) as usize);
        let offline = backend.extract(&samples).unwrap();
        for (piece, seed) in [(320 * 7, 1), (4000, 2), (50, 3)] {
            let (rows, early) = live_rows(&backend, &samples, piece, seed);
            assert_eq!(rows.len(), offline.as_slice().len(), "{stitch:?}");
            // Bit for bit: the same windows, weights and order of additions.
            assert_eq!(rows, offline.as_slice(), "{stitch:?} pieces up to {piece}");
            if samples.len() >= 2 * stitch.window_frames * 320 {
                assert!(early > 0, "{stitch:?}: no row before the end");
            }
        }
    }
}

#[test]
fn log_mel_live_rows_equal_one_pass() {
    let backend = LogMel::pose_input(80).unwrap();
    for seconds in [0.05, 0.7, 3.3] {
        let samples = signal((seconds * 16000.0) as usize + 17);
        let offline = backend.extract(&samples).unwrap();
        for (piece, seed) in [(160, 4), (3000, 5), (7, 6)] {
            let (rows, _) = live_rows(&backend, &samples, piece, seed);
            assert_eq!(rows.len(), offline.as_slice().len());
            let diff = rows
                .iter()
                .zip(offline.as_slice())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(diff < 1e-5, "{seconds} s, pieces up to {piece}: {diff}");
        }
    }
}

#[test]
fn live_input_errors_are_clear() {
    let backend = LogMel::pose_input(80).unwrap();
    let mut live = backend.live().unwrap().unwrap();
    let mut rows = Vec::new();
    let err = live.finish(&mut rows).unwrap_err().to_string();
    assert!(err.contains("no audio"), "{err}");
    let mut live = backend.live().unwrap().unwrap();
    let err = live
        .push(&[0.0, f32::NAN], &mut rows)
        .unwrap_err()
        .to_string();
    assert!(err.contains("sample 1 is not finite"), "{err}");
}
