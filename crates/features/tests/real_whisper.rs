//! Proof that the installed Whisper base weights and our network are real: transcripts of
//! espeak-ng speech and of a real recording have a low word error rate; plus seamless
//! stitching on real encoder states and precomputation through the real backend.
//!
//! These tests need `hava setup` (CI runs it first); without the weights they skip LOUDLY.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use candle_core::Device;
use hava_features::transcribe::{transcribe, word_error_rate};
use hava_features::whisper::{StitchConfig, WhisperModel};

fn model() -> Option<&'static WhisperModel> {
    static MODEL: OnceLock<Option<WhisperModel>> = OnceLock::new();
    MODEL
        .get_or_init(|| {
            let dir = hava_features::setup::whisper_base_dir(
                &hava_features::setup::resolve_cache_dir(None).ok()?,
            );
            hava_features::setup::installed(&dir)?;
            Some(WhisperModel::load(&dir, &Device::Cpu).expect("installed weights load"))
        })
        .as_ref()
        .or_else(|| {
            hava_testkit::skip(
                "Whisper base weights not installed: run `hava setup` (or set HAVA_CACHE_DIR)",
            );
            None
        })
}

fn asset(name: &str) -> Option<PathBuf> {
    hava_testkit::shared_asset_or_skip(&format!("speech/{name}"), "speech asset")
}

fn load_16k(path: &Path) -> Vec<f32> {
    hava_audio::load_mono(path, Some(16000)).unwrap().samples
}

#[test]
fn transcribes_espeak_speech() {
    let Some(model) = model() else { return };
    let sentence = "The weather is lovely today, so we are going to walk to the park.";
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("sentence.wav");
    let status = std::process::Command::new("espeak-ng")
        .args(["-v", "en-us", "-w"])
        .arg(&wav)
        .arg(sentence)
        .status();
    if !matches!(status, Ok(s) if s.success()) {
        hava_testkit::skip("espeak-ng is not installed (apt-get install -y espeak-ng)");
        return;
    }
    let transcript = transcribe(model, &load_16k(&wav)).unwrap();
    let wer = word_error_rate(sentence, &transcript.text);
    println!(
        "espeak-ng: {:?} -> {:?}: WER {:.1}%",
        sentence,
        transcript.text,
        100.0 * wer
    );
    assert!(
        wer <= 0.30,
        "WER {wer} on espeak-ng speech: {:?}",
        transcript.text
    );
}

#[test]
fn transcribes_the_faceformer_recording() {
    let Some(model) = model() else { return };
    let Some(path) = asset("faceformer_test.wav") else {
        return;
    };
    // President Obama's 2011 Thanksgiving address, its opening sentence.
    let spoken = "Today, like millions of other families across America, Michelle, Malia, Sasha and I \
                  will sit down to share a Thanksgiving filled with family and friends, and a few \
                  helpings of food and football too.";
    let transcript = transcribe(model, &load_16k(&path)).unwrap();
    let wer = word_error_rate(spoken, &transcript.text);
    println!(
        "faceformer_test.wav -> {:?}: WER {:.1}%",
        transcript.text,
        100.0 * wer
    );
    assert!(wer <= 0.20, "WER {wer}: {:?}", transcript.text);
}

#[test]
fn stitched_states_of_long_speech_have_no_seams() {
    let Some(model) = model() else { return };
    let names = [
        "codetalker_man.wav",
        "faceformer_test.wav",
        "voca_test_sentence.wav",
        "meshtalk_example.wav",
    ];
    let mut samples = Vec::new();
    for name in names {
        let Some(path) = asset(name) else { return };
        samples.extend(load_16k(&path));
    }
    assert!(samples.len() > 32 * 16000, "the clip must need two windows");
    let stitch = StitchConfig::default();
    let out = model.encode(&samples, &stitch).unwrap();
    let starts = stitch.window_starts(out.frames());
    assert_eq!(starts.len(), 2);
    let hop = stitch.hop();
    let first = model.encode_window(&samples[..1500 * 320], 1500).unwrap();
    let second = model
        .encode_window(
            &samples[hop * 320..(samples.len()).min((hop + 1500) * 320)],
            1500,
        )
        .unwrap();

    let distance = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f32>()
            .sqrt()
    };
    let norm = |a: &[f32]| a.iter().map(|x| x * x).sum::<f32>().sqrt();
    // Where the windows overlap, away from their edges, both see the same speech: their
    // states must agree better than states of other speech at the same positions. (Whisper's
    // states are strongly contextual: in raw L2 even these differ by most of their norm.)
    let margin = stitch.overlap_frames / 4;
    let (mut diff, mut total) = (0.0f32, 0.0f32);
    for f in hop + margin..hop + stitch.overlap_frames - margin {
        diff += distance(first.row(f), second.row(f - hop)).powi(2);
        total += norm(first.row(f)).powi(2);
    }
    let overlap_disagreement = (diff / total).sqrt();
    // The same positions with different speech, for scale: Whisper's states carry their
    // absolute position strongly, so the two comparisons show which dominates.
    let (mut diff_pos, mut total_pos) = (0.0f32, 0.0f32);
    for f in margin..stitch.overlap_frames - margin {
        diff_pos += distance(first.row(f), second.row(f)).powi(2);
        total_pos += norm(first.row(f)).powi(2);
    }
    let other_speech_same_position = (diff_pos / total_pos).sqrt();
    println!(
        "same speech, other position: {:.1}%; other speech, same position: {:.1}%",
        100.0 * overlap_disagreement,
        100.0 * other_speech_same_position
    );
    // Steps between consecutive output frames: those in the cross-fade must look like the
    // steps elsewhere (no jump at the seam).
    let steps: Vec<f32> = (1..out.frames())
        .map(|f| distance(out.row(f), out.row(f - 1)))
        .collect();
    let seam = hop + margin..hop + stitch.overlap_frames - margin;
    let seam_max = steps[seam.start - 1..seam.end]
        .iter()
        .cloned()
        .fold(0.0, f32::max);
    let mut elsewhere: Vec<f32> = steps
        .iter()
        .enumerate()
        .filter(|(i, _)| !seam.contains(&(i + 1)))
        .map(|(_, s)| *s)
        .collect();
    elsewhere.sort_by(f32::total_cmp);
    let p99 = elsewhere[elsewhere.len() * 99 / 100];
    println!(
        "{} frames, windows at {starts:?}: overlap disagreement {:.1}%, largest step in the cross-fade {seam_max:.2}, 99th percentile elsewhere {p99:.2}",
        out.frames(),
        100.0 * overlap_disagreement
    );
    assert!(
        overlap_disagreement < other_speech_same_position,
        "same speech disagrees by {overlap_disagreement}, other speech by {other_speech_same_position}"
    );
    assert!(
        seam_max <= 1.1 * p99,
        "step {seam_max} at the seam, p99 elsewhere {p99}"
    );
    // Outside the cross-fade the output is exactly one window's states.
    assert_eq!(out.row(100), first.row(100));
    assert_eq!(
        out.row(out.frames() - 1),
        second.row(out.frames() - 1 - hop)
    );
}

#[test]
fn whisper_features_precompute_into_npy() {
    let Some(model) = model() else { return };
    let Some(path) = asset("voca_test_sentence.wav") else {
        return;
    };
    let backend =
        hava_features::backends::WhisperBase::from_model(model.clone(), StitchConfig::default())
            .unwrap();
    let out = tempfile::tempdir().unwrap();
    let jobs = vec![hava_features::precompute::FeatureJob {
        name: "voca_test".into(),
        audio: hava_features::precompute::AudioSource::File(path.clone()),
    }];
    hava_features::precompute::precompute(&backend, &jobs, out.path(), &()).unwrap();
    let array = hava_io::NpyArray::read(out.path().join("voca_test.npy")).unwrap();
    let samples = load_16k(&path);
    assert_eq!(array.shape(), [samples.len().div_ceil(320), 512]);
    use hava_features::SpeechFeatures;
    assert_eq!(
        array.to_f32_vec().unwrap(),
        backend.extract(&samples).unwrap().into_vec()
    );
}
