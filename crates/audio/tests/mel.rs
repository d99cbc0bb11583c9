//! Log-mel spectrograms against librosa 0.11 and Whisper's front end against a numpy
//! re-implementation of whisper/audio.py (scripts/fixtures/librosa_mel.py).

mod common;

use common::{librosa_fixtures, manifest, max_abs_diff, read_npy, signal};
use hava_audio::mel::{self, MelConfig, MelExtractor, PadMode};

#[test]
fn log_mel_matches_librosa() {
    let manifest = manifest(&librosa_fixtures());
    let cases = manifest["mel"].as_array().unwrap();
    assert!(cases.len() >= 4, "manifest lists too few mel cases");
    let mut speech_cases = 0;
    for case in cases {
        let name = case["case"].as_str().unwrap();
        let signal_name = case["signal"].as_str().unwrap();
        let Some(mut samples) = signal(signal_name) else {
            continue;
        };
        if signal_name == "faceformer" {
            samples.truncate(manifest["faceformer"]["mel_input_frames"].as_u64().unwrap() as usize);
            speech_cases += 1;
        }
        let config = MelConfig {
            sample_rate: case["sample_rate"].as_u64().unwrap() as u32,
            n_fft: case["n_fft"].as_u64().unwrap() as usize,
            hop_length: case["hop"].as_u64().unwrap() as usize,
            win_length: case["win"].as_u64().unwrap() as usize,
            n_mels: case["n_mels"].as_u64().unwrap() as usize,
            fmin: case["fmin"].as_f64().unwrap(),
            fmax: case["fmax"].as_f64(),
            center: true,
            pad_mode: match case["pad_mode"].as_str().unwrap() {
                "constant" => PadMode::Zeros,
                "reflect" => PadMode::Reflect,
                other => panic!("{name}: unknown pad mode {other}"),
            },
            power: 2.0,
        };
        let ours = mel::log_mel(&samples, &config).unwrap();
        let (shape, expected) =
            read_npy(&librosa_fixtures().join(case["output"].as_str().unwrap()));
        assert_eq!(vec![ours.frames(), ours.dim()], shape, "{name}: shape");
        let diff = max_abs_diff(ours.as_slice(), &expected);
        eprintln!(
            "{name}: {} x {} frames, max |diff| {diff:.2e}",
            shape[0], shape[1]
        );
        assert!(diff <= 1e-3, "{name}: max |log-mel diff| {diff:e} > 1e-3");
    }
    if speech_cases == 0 {
        hava_testkit::skip_optional("speech log-mel cases (asset or fixtures absent)");
    }
}

#[test]
fn pad_modes_differ_only_at_the_edges() {
    // Guards against a pad mode being silently ignored: zero vs reflect padding must change
    // the first and last frames and nothing in between.
    let samples = signal("chirp_16k").unwrap();
    let zeros = mel::log_mel(&samples[..8000], &MelConfig::default()).unwrap();
    let reflect = mel::log_mel(
        &samples[..8000],
        &MelConfig {
            pad_mode: PadMode::Reflect,
            ..MelConfig::default()
        },
    )
    .unwrap();
    let n = zeros.frames();
    assert!(max_abs_diff(zeros.row(0), reflect.row(0)) > 1e-2);
    assert!(max_abs_diff(zeros.row(n - 1), reflect.row(n - 1)) > 1e-2);
    for t in 2..n - 2 {
        assert!(
            max_abs_diff(zeros.row(t), reflect.row(t)) < 1e-9,
            "frame {t}"
        );
    }
}

#[test]
fn extractor_reuse_gives_identical_results() {
    let samples = signal("chirp_16k").unwrap();
    let extractor = MelExtractor::new(MelConfig::default()).unwrap();
    let first = extractor.log_mel(&samples).unwrap();
    assert_eq!(first, extractor.log_mel(&samples).unwrap());
    let power = extractor.mel_power(&samples).unwrap();
    for (p, l) in power.as_slice().iter().zip(first.as_slice()) {
        assert!((f64::from(*p).max(1e-10).ln() - f64::from(*l)).abs() < 1e-4);
    }
}

#[test]
fn whisper_log_mel_matches_numpy_reference() {
    let manifest = manifest(&librosa_fixtures());
    for case in manifest["whisper"].as_array().unwrap() {
        let samples = signal(case["signal"].as_str().unwrap()).unwrap();
        let ours = mel::whisper_log_mel(&samples, 0).unwrap();
        let (shape, expected) =
            read_npy(&librosa_fixtures().join(case["output"].as_str().unwrap()));
        assert_eq!(vec![ours.frames(), ours.dim()], shape);
        assert_eq!(ours.frames(), samples.len() / 160);
        let diff = max_abs_diff(ours.as_slice(), &expected);
        eprintln!("whisper {}: max |diff| {diff:.2e}", case["signal"]);
        assert!(diff <= 1e-4, "whisper log-mel max |diff| {diff:e}");
    }
}
