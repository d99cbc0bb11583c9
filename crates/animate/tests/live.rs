//! A live session's frames equal the offline run's, whatever pieces the audio arrives in,
//! and each frame leaves within the look-ahead of its audio.

mod common;

use common::*;
use hava_animate::{Animator, Finished, Frame, FrameSink, Output};
use hava_rng::SplitMix64;

/// Every frame's values, as a sink sees them.
#[derive(Default)]
struct Collect {
    indices: Vec<usize>,
    face: Vec<f32>,
    arkit: Vec<f32>,
    posed: Vec<f32>,
    pose: Vec<f64>,
}

impl FrameSink for Collect {
    fn frame(&mut self, frame: &Frame) -> hava_animate::Result<()> {
        self.indices.push(frame.index);
        self.face.extend_from_slice(frame.face);
        self.arkit.extend(frame.arkit.into_iter().flatten());
        self.posed.extend_from_slice(frame.posed);
        self.pose.extend(frame.pose.into_iter().flatten());
        Ok(())
    }
    fn finish(self: Box<Self>, _: &mut Finished) -> hava_animate::Result<Vec<Output>> {
        Ok(Vec::new())
    }
}

fn offline(animator: &Animator, speech: &std::path::Path) -> Collect {
    let speech = animator.decode(speech).unwrap();
    let mut take = animator.start(&speech, &()).unwrap();
    let mut sink = Collect::default();
    take.play(&mut [&mut sink], &()).unwrap();
    sink
}

/// The live frames of `samples` sent in random pieces of 1..=`max_piece` samples; checks
/// the frames come out in order and within the look-ahead.
fn live(animator: &Animator, samples: &[f32], max_piece: u64, seed: u64) -> Collect {
    let mut session = animator.live(None).unwrap();
    let lookahead = session.lookahead_s();
    let mut sink = Collect::default();
    let mut rng = SplitMix64::new(seed);
    let mut at = 0;
    let mut early = 0;
    while at < samples.len() {
        let piece = (1 + rng.below(max_piece) as usize).min(samples.len() - at);
        early += session
            .push(&samples[at..at + piece], &mut [&mut sink])
            .unwrap();
        at += piece;
    }
    assert_eq!(early, session.frames_sent());
    session.finish(&mut [&mut sink]).unwrap();
    assert!(early > 0, "no frame before the end of the audio");
    let piece_s = max_piece as f64 / 16000.0;
    assert!(
        session.max_lag_s() <= lookahead + piece_s + 1e-9,
        "lag {} s beyond the look-ahead {lookahead} s",
        session.max_lag_s()
    );
    assert!(sink.indices.iter().enumerate().all(|(i, &k)| i == k));
    sink
}

fn assert_same(live: &Collect, offline: &Collect, what: &str) {
    assert_eq!(live.indices.len(), offline.indices.len(), "{what}: frames");
    for (name, a, b) in [
        ("face", &live.face, &offline.face),
        ("arkit", &live.arkit, &offline.arkit),
        ("posed", &live.posed, &offline.posed),
    ] {
        assert_eq!(a.len(), b.len(), "{what}: {name}");
        let diff = max_abs_diff(a, b);
        assert!(diff <= 1e-5, "{what}: {name} differs by {diff}");
    }
    assert_eq!(live.pose.len(), offline.pose.len(), "{what}: pose");
    let diff = hava_testkit::max_abs_diff_f64(&live.pose, &offline.pose);
    assert!(diff <= 1e-6, "{what}: pose differs by {diff}");
}

#[test]
fn live_frames_equal_the_offline_run_in_any_pieces() {
    let dir = tempfile::tempdir().unwrap();
    let template = hava_mesh::Mesh::load(default_face()).unwrap();
    let model = dir.path().join("model.safetensors");
    make_checkpoint(&model, &template, &tiny_config(), 3, true);
    // The same with the stage-1 window centred ahead of its frame: a longer look-ahead.
    let lead_model = dir.path().join("lead.safetensors");
    let lead_config = hava_testkit::tiny_config("[features]\nwindow_lead = 4");
    make_checkpoint(&lead_model, &template, &lead_config, 3, true);
    let speech = speech_file(dir.path(), "speech", 2.7, 11);
    let samples = hava_audio::load_mono(&speech, Some(16000)).unwrap().samples;
    for (fps, scale, model) in [
        (60.0, 1.0, &model),
        (25.0, 0.5, &model),
        (60.0, 1.0, &lead_model),
    ] {
        let mut options = quick_options(&speech, model, &dir.path().join("out"));
        options.fps = fps;
        options.pose_scale = scale;
        // The ICT head as the character: ARKit weights solved frame by frame.
        options.head = hava_animate::HeadChoice::Ict;
        let animator = Animator::new(&options).unwrap();
        let reference = offline(&animator, &speech);
        assert!(!reference.pose.is_empty() && !reference.arkit.is_empty());
        for (piece, seed) in [(4000, 1), (320, 2), (37, 3)] {
            let got = live(&animator, &samples, piece, seed);
            assert_same(
                &got,
                &reference,
                &format!("{fps} fps, {}, pieces up to {piece}", model.display()),
            );
        }
    }
}

#[test]
fn a_window_lead_adds_its_frames_to_the_look_ahead() {
    let dir = tempfile::tempdir().unwrap();
    let template = hava_mesh::Mesh::load(default_face()).unwrap();
    let speech = speech_file(dir.path(), "speech", 1.0, 5);
    let lookahead = |lead: usize| {
        let model = dir.path().join(format!("lead{lead}.safetensors"));
        let config = hava_testkit::tiny_config(&format!("[features]\nwindow_lead = {lead}"));
        make_checkpoint(&model, &template, &config, 3, false);
        let mut options = quick_options(&speech, &model, &dir.path().join("out"));
        // Stage 1's look-ahead alone (the pose network's could be the longer one).
        options.pose = hava_animate::PoseSource::None;
        let animator = Animator::new(&options).unwrap();
        animator.live(None).unwrap().lookahead_s()
    };
    let extra = lookahead(6) - lookahead(0);
    assert!((extra - 0.1).abs() < 1e-9, "6 frames at 60 fps: {extra} s");
}

#[test]
fn live_sessions_refuse_what_cannot_be_live() {
    let dir = tempfile::tempdir().unwrap();
    let template = hava_mesh::Mesh::load(default_face()).unwrap();
    let model = dir.path().join("model.safetensors");
    make_checkpoint(&model, &template, &tiny_config(), 3, true);
    let speech = speech_file(dir.path(), "speech", 0.5, 1);
    let mut options = quick_options(&speech, &model, &dir.path().join("out"));
    options.pose_smooth = Some(2.0);
    let animator = Animator::new(&options).unwrap();
    let err = animator.live(None).err().unwrap().to_string();
    assert!(err.contains("smoothing"), "{err}");
    let options = quick_options(&speech, &model, &dir.path().join("out"));
    let animator = Animator::new(&options).unwrap();
    let mut session = animator.live(None).unwrap();
    let err = session.finish(&mut []).unwrap_err().to_string();
    assert!(err.contains("<live audio>"), "{err}");
    let err = animator.live(Some(0.0)).err().unwrap().to_string();
    assert!(err.contains("fps"), "{err}");
    let mut session = animator.live(None).unwrap();
    let err = session
        .push(&[0.1, f32::INFINITY], &mut [])
        .unwrap_err()
        .to_string();
    assert!(err.contains("not finite"), "{err}");
}

/// The inner-lip gap (vertices 13 / 14, mm) of each frame of `face` (468 x 3 per frame).
fn lip_gap_mm(face: &[f32]) -> Vec<f64> {
    face.chunks_exact(468 * 3)
        .map(|f| {
            let d: f32 = (0..3)
                .map(|k| (f[13 * 3 + k] - f[14 * 3 + k]).powi(2))
                .sum();
            f64::from(d.sqrt()) * 1000.0
        })
        .collect()
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// The shipped model live on real speech (CMU ARCTIC, committed) in 20-100 ms pieces, with
/// short Whisper windows: the frames equal `hava animate --feature-window W`'s, and how far
/// that definition is from the model's own (30 s windows fitted to the clip) is printed.
#[test]
fn the_default_model_live_equals_offline_with_short_windows() {
    if !hava_features::setup::whisper_base_installed() {
        hava_testkit::skip("Whisper base weights not installed: run `hava setup`");
        return;
    }
    let speech = hava_testkit::repo().join("assets/speech/arctic_a0007.wav");
    let samples = hava_audio::load_mono(&speech, Some(16000)).unwrap().samples;
    let dir = tempfile::tempdir().unwrap();
    let mut options = hava_animate::AnimateOptions::new(&speech);
    options.out = dir.path().join("out");
    options.formats = hava_animate::Format::parse_list("npy").unwrap();
    let own = offline(&Animator::new(&options).unwrap(), &speech);
    for window in [100, 50, 24] {
        options.feature_window = Some(window);
        let animator = Animator::new(&options).unwrap();
        let reference = offline(&animator, &speech);
        let mut session = animator.live(None).unwrap();
        let lookahead = session.lookahead_s();
        let mut got = Collect::default();
        let mut rng = SplitMix64::new(7);
        let (mut at, mut lags) = (0, Vec::new());
        while at < samples.len() {
            let piece = (320 + rng.below(1281) as usize).min(samples.len() - at);
            let first = session.frames_sent();
            let sent = session
                .push(&samples[at..at + piece], &mut [&mut got])
                .unwrap();
            at += piece;
            lags.extend((first..first + sent).map(|i| at as f64 / 16000.0 - i as f64 / 60.0));
        }
        session.finish(&mut [&mut got]).unwrap();
        assert_same(
            &got,
            &reference,
            &format!("default model, {window}-frame windows"),
        );
        lags.sort_by(f64::total_cmp);
        let (short, long) = (lip_gap_mm(&got.face), lip_gap_mm(&own.face));
        let r = correlation(&short, &long);
        let mean_abs = short
            .iter()
            .zip(&long)
            .map(|(a, b)| (a - b).abs())
            .sum::<f64>()
            / short.len() as f64;
        println!(
            "live, {window}-frame windows: look-ahead {:.0} ms, lag p50 {:.0} ms, max {:.0} ms; \
             against the model's own windows: lip gap r {r:.3}, mean |difference| {mean_abs:.2} mm",
            lookahead * 1000.0,
            lags[lags.len() / 2] * 1000.0,
            session.max_lag_s() * 1000.0,
        );
        assert!(session.max_lag_s() <= lookahead + 0.1 + 1e-9);
        // Short windows change the features; the lips must still follow the same speech.
        assert!(
            r > 0.8,
            "{window}-frame windows: lip gap r {r} against the model's own"
        );
    }
}
