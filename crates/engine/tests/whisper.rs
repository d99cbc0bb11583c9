//! The fast Whisper encoder against hava-features' candle `WhisperModel` (the reference):
//! a small random-weight encoder over one window, odd window lengths and stitched audio,
//! the element-wise functions against libm, the backend plug-in, and (when `hava setup`
//! has run) the real Whisper base weights on a real recording through the stitched path.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use hava_bench::reference::{max_abs_diff, pseudo_random};
use hava_engine::whisper::{erf_f32, exp_f32, gelu_f32};
use hava_engine::{FastWhisperBase, NamedWeights, WhisperEncoderEngine};
use hava_features::SpeechFeatures;
use hava_features::whisper::{StitchConfig, Vocabulary, WhisperDims, WhisperModel};

/// Largest |value|: the scale differences are judged against.
fn spread(v: &[f32]) -> f32 {
    v.iter().fold(0f32, |a, x| a.max(x.abs()))
}

/// Odd sizes everywhere: width 48 in 3 heads of 16, 2 layers, a 300-frame (6 s) context.
fn small_dims() -> WhisperDims {
    WhisperDims {
        n_mels: 80,
        n_audio_ctx: 300,
        n_audio_state: 48,
        n_audio_head: 3,
        n_audio_layer: 2,
        n_vocab: 8,
        n_text_ctx: 4,
        n_text_state: 48,
        n_text_head: 3,
        n_text_layer: 1,
    }
}

/// Random tensors with OpenAI's names, drawn in a fixed order from one seed.
struct RandomWeights {
    tensors: HashMap<String, Tensor>,
    seed: u64,
    drawn: u64,
    d: usize,
}

impl RandomWeights {
    fn add(&mut self, name: String, shape: &[usize], scale: f32, offset: f32) {
        self.drawn += 1;
        let n: usize = shape.iter().product();
        let values: Vec<f32> = pseudo_random(n, self.seed.wrapping_mul(1000) + self.drawn)
            .into_iter()
            .map(|v| offset + scale * v)
            .collect();
        let t = Tensor::from_vec(values, shape, &Device::Cpu).unwrap();
        self.tensors.insert(name, t);
    }

    /// Unit-gain fan-in scale, small biases.
    fn linear(&mut self, p: &str, i: usize, o: usize, bias: bool) {
        self.add(format!("{p}.weight"), &[o, i], (3.0 / i as f32).sqrt(), 0.0);
        if bias {
            self.add(format!("{p}.bias"), &[o], 0.1, 0.0);
        }
    }

    /// Near the identity.
    fn norm(&mut self, p: &str) {
        let d = self.d;
        self.add(format!("{p}.weight"), &[d], 0.2, 1.0);
        self.add(format!("{p}.bias"), &[d], 0.1, 0.0);
    }

    fn attention(&mut self, p: &str, key_bias: bool) {
        let d = self.d;
        self.linear(&format!("{p}.query"), d, d, true);
        self.linear(&format!("{p}.key"), d, d, key_bias);
        self.linear(&format!("{p}.value"), d, d, true);
        self.linear(&format!("{p}.out"), d, d, true);
    }

    fn block(&mut self, p: &str, key_bias: bool, cross: bool) {
        let d = self.d;
        self.norm(&format!("{p}.attn_ln"));
        self.attention(&format!("{p}.attn"), key_bias);
        if cross {
            self.norm(&format!("{p}.cross_attn_ln"));
            self.attention(&format!("{p}.cross_attn"), false);
        }
        self.norm(&format!("{p}.mlp_ln"));
        self.linear(&format!("{p}.mlp.0"), d, 4 * d, true);
        self.linear(&format!("{p}.mlp.2"), 4 * d, d, true);
    }
}

/// Random weights for the encoder and the decoder (the candle model builds both): unit-gain
/// fan-in scales, layer norms near identity, positions O(1). Odd encoder blocks' keys have
/// a bias, even ones none (as in Whisper).
fn random_tensors(dims: &WhisperDims, seed: u64) -> HashMap<String, Tensor> {
    let d = dims.n_audio_state;
    let mut w = RandomWeights {
        tensors: HashMap::new(),
        seed,
        drawn: 0,
        d,
    };
    let m = dims.n_mels;
    w.add(
        "encoder.conv1.weight".into(),
        &[d, m, 3],
        (1.0 / m as f32).sqrt(),
        0.0,
    );
    w.add("encoder.conv1.bias".into(), &[d], 0.1, 0.0);
    w.add(
        "encoder.conv2.weight".into(),
        &[d, d, 3],
        (1.0 / d as f32).sqrt(),
        0.0,
    );
    w.add("encoder.conv2.bias".into(), &[d], 0.1, 0.0);
    w.add(
        "encoder.positional_embedding".into(),
        &[dims.n_audio_ctx, d],
        0.5,
        0.0,
    );
    for i in 0..dims.n_audio_layer {
        w.block(&format!("encoder.blocks.{i}"), i % 2 == 1, false);
    }
    w.norm("encoder.ln_post");
    w.add(
        "decoder.token_embedding.weight".into(),
        &[dims.n_vocab, d],
        0.5,
        0.0,
    );
    w.add(
        "decoder.positional_embedding".into(),
        &[dims.n_text_ctx, d],
        0.5,
        0.0,
    );
    for i in 0..dims.n_text_layer {
        w.block(&format!("decoder.blocks.{i}"), false, true);
    }
    w.norm("decoder.ln");
    w.tensors
}

/// The special tokens a vocabulary must hold, then filler tokens up to `n_vocab`.
fn vocabulary_lines(n_vocab: usize) -> Vec<String> {
    let mut tokens: Vec<String> = [
        "<|endoftext|>",
        "<|startoftranscript|>",
        "<|en|>",
        "<|transcribe|>",
        "<|notimestamps|>",
    ]
    .map(String::from)
    .to_vec();
    tokens.extend((tokens.len()..n_vocab).map(|i| format!("t{i}")));
    tokens
}

/// The candle reference and the fast engine on the same random weights.
fn small_models(seed: u64) -> (WhisperModel, WhisperEncoderEngine) {
    let dims = small_dims();
    let tensors = random_tensors(&dims, seed);
    let engine = WhisperEncoderEngine::new(&dims, &NamedWeights::new(tensors.clone())).unwrap();
    let vocabulary =
        Vocabulary::from_lines(vocabulary_lines(dims.n_vocab), Path::new("test vocabulary"))
            .unwrap();
    let model = WhisperModel::from_tensors(dims, tensors, vocabulary, &Device::Cpu).unwrap();
    (model, engine)
}

/// Speech-like audio: a gliding harmonic tone under a syllable envelope plus a little noise.
fn speechy(samples: usize, seed: u64) -> Vec<f32> {
    let noise = pseudo_random(samples, seed);
    (0..samples)
        .map(|i| {
            let t = i as f32 / 16000.0;
            let f0 = 120.0 + 30.0 * (std::f32::consts::TAU * 0.7 * t).sin();
            let envelope = 0.5 + 0.5 * (std::f32::consts::TAU * 4.0 * t).sin();
            let voice: f32 = (1..=4)
                .map(|h| (std::f32::consts::TAU * f0 * h as f32 * t).sin() / h as f32)
                .sum();
            0.2 * envelope * voice + 0.01 * noise[i]
        })
        .collect()
}

const TOL: f32 = 1e-4;

#[test]
fn one_window_and_odd_windows_match_candle() {
    let (model, engine) = small_models(3);
    // (window frames, samples): the full context; odd windows, partly and fully filled;
    // a one-frame window; a window of a few samples.
    let cases = [
        (300, 300 * 320),
        (300, 95_001),
        (137, 137 * 320),
        (137, 20_011),
        (51, 3_333),
        (1, 320),
        (2, 17),
    ];
    for (frames, samples) in cases {
        let audio = speechy(samples, frames as u64);
        let want = model.encode_window(&audio, frames).unwrap();
        let got = engine.encode_window(&audio, frames).unwrap();
        assert_eq!(got.shape(), want.shape(), "{frames} frames");
        assert_eq!(got.shape(), (frames, 48));
        let scale = spread(want.as_slice());
        let diff = max_abs_diff(got.as_slice(), want.as_slice());
        eprintln!(
            "{frames} frames, {samples} samples: max |fast - candle| = {diff:.3e}, max |state| = {scale:.3}, relative {:.2e}",
            diff / scale
        );
        assert!(scale > 0.5, "states are trivially small ({scale})");
        assert!(
            diff <= TOL * scale,
            "{frames} frames: {diff:e} vs scale {scale}"
        );
    }
    // Rejected like the reference: too many samples, too long a window, no frames.
    assert!(engine.encode_window(&vec![0.1; 321], 1).is_err());
    assert!(engine.encode_window(&[0.1; 100], 301).is_err());
    assert!(engine.encode_window(&[0.1; 100], 0).is_err());
}

#[test]
fn stitched_audio_through_the_backend_matches_candle() {
    let (model, engine) = small_models(5);
    let stitch = StitchConfig {
        window_frames: 101,
        overlap_frames: 40,
        fit_frames: 0,
    };
    // 7.3 s: five overlapping windows, the last one partial.
    let audio = speechy(116_807, 11);
    // Fitted windows (the last one cut to the audio) agree between the engines too.
    let fitted = StitchConfig {
        fit_frames: 8,
        ..stitch
    };
    let want_fitted = model.encode(&audio, &fitted).unwrap();
    let fitted_backend = FastWhisperBase::from_engine(small_models(5).1, fitted).unwrap();
    assert_eq!(fitted_backend.settings()["fit_frames"], 8);
    let got_fitted = fitted_backend.extract(&audio).unwrap();
    let diff = max_abs_diff(got_fitted.as_slice(), want_fitted.as_slice());
    assert!(
        diff <= TOL * spread(want_fitted.as_slice()),
        "fitted: {diff:e}"
    );
    let want = model.encode(&audio, &stitch).unwrap();
    let backend = FastWhisperBase::from_engine(engine, stitch).unwrap();
    assert_eq!(backend.backend(), "whisper-base");
    assert_eq!((backend.dim(), backend.fps()), (48, 50.0));
    assert_eq!(backend.settings()["window_frames"], 101);
    assert_eq!(backend.settings()["overlap_frames"], 40);
    assert!(backend.settings().get("fit_frames").is_none());
    let got = backend.extract(&audio).unwrap();
    assert_eq!(got.shape(), want.shape());
    assert_eq!(got.frames(), 116_807usize.div_ceil(320));
    let scale = spread(want.as_slice());
    let diff = max_abs_diff(got.as_slice(), want.as_slice());
    eprintln!("stitched: max |fast - candle| = {diff:.3e}, max |state| = {scale:.3}");
    assert!(diff <= TOL * scale, "{diff:e} vs scale {scale}");
    // Bad audio is refused with the reference's errors.
    assert!(backend.extract(&[]).is_err());
    let mut nan = audio[..1000].to_vec();
    nan[7] = f32::NAN;
    let message = backend.extract(&nan).unwrap_err().to_string();
    assert!(message.contains("sample 7"), "{message}");
}

#[test]
fn loads_a_model_folder_like_the_candle_model() {
    // A folder as `hava setup` writes it, holding f16 weights like the real file.
    let dims = small_dims();
    let tensors = random_tensors(&dims, 9);
    let dir = tempfile::tempdir().unwrap();
    let half: HashMap<String, Tensor> = tensors
        .iter()
        .map(|(k, v)| (k.clone(), v.to_dtype(DType::F16).unwrap()))
        .collect();
    let metadata = HashMap::from([(
        hava_features::whisper::convert::DIMS_METADATA_KEY.to_string(),
        serde_json::to_string(&dims).unwrap(),
    )]);
    let file = safetensors::serialize(&half, Some(metadata)).unwrap();
    std::fs::write(dir.path().join("model.safetensors"), file).unwrap();
    let vocabulary = vocabulary_lines(dims.n_vocab).join("\n");
    std::fs::write(dir.path().join("vocabulary.txt"), vocabulary).unwrap();

    let model = WhisperModel::load(dir.path(), &Device::Cpu).unwrap();
    let engine = WhisperEncoderEngine::load(dir.path()).unwrap();
    assert_eq!(engine.dims(), &dims);
    let audio = speechy(50_000, 2);
    let want = model.encode_window(&audio, 200).unwrap();
    let got = engine.encode_window(&audio, 200).unwrap();
    let scale = spread(want.as_slice());
    let diff = max_abs_diff(got.as_slice(), want.as_slice());
    eprintln!("f16 folder: max |fast - candle| = {diff:.3e}, max |state| = {scale:.3}");
    assert!(diff <= TOL * scale, "{diff:e} vs scale {scale}");

    // A folder without weights says what to run; a broken file names itself.
    let empty = tempfile::tempdir().unwrap();
    let message = WhisperEncoderEngine::load(empty.path())
        .unwrap_err()
        .to_string();
    assert!(message.contains("hava setup"), "{message}");
    std::fs::write(empty.path().join("model.safetensors"), b"not safetensors").unwrap();
    let message = WhisperEncoderEngine::load(empty.path())
        .unwrap_err()
        .to_string();
    assert!(message.contains("model.safetensors"), "{message}");
}

#[test]
fn exp_and_erf_match_libm() {
    // exp against f64 on the softmax range (inputs minus the row maximum: <= 0).
    let mut worst_exp = 0f64;
    for i in 0..=200_000 {
        let x = -100.0 + 100.0 * i as f32 / 200_000.0;
        let want = f64::from(x).exp();
        let got = f64::from(exp_f32(x));
        let err = if want > 1e-30 {
            (got - want).abs() / want
        } else {
            got
        };
        worst_exp = worst_exp.max(err);
    }
    eprintln!("exp: max relative error {worst_exp:.2e} on [-100, 0]");
    assert!(worst_exp < 3e-7, "{worst_exp:e}");
    assert_eq!(exp_f32(0.0), 1.0);

    // erf and GELU against candle's exact gelu_erf (libm's erff).
    let xs: Vec<f32> = (0..=40_000).map(|i| -10.0 + i as f32 / 2000.0).collect();
    let reference = Tensor::from_slice(&xs, xs.len(), &Device::Cpu)
        .unwrap()
        .gelu_erf()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let (mut worst_gelu, mut worst_erf) = (0f32, 0f32);
    for (&x, &want) in xs.iter().zip(&reference) {
        worst_gelu = worst_gelu.max((gelu_f32(x) - want).abs() / x.abs().max(1.0));
        let erf_want = (2.0 * want / x - 1.0).clamp(-1.0, 1.0);
        if x.abs() > 0.1 {
            worst_erf =
                worst_erf.max((erf_f32(x * std::f32::consts::FRAC_1_SQRT_2) - erf_want).abs());
        }
    }
    eprintln!("gelu: max |fast - libm| / max(1, |x|) = {worst_gelu:.2e}; erf {worst_erf:.2e}");
    assert!(worst_gelu < 1e-6, "{worst_gelu:e}");
    assert!(worst_erf < 1e-6, "{worst_erf:e}");
}

/// A model config whose features are `[features]` of `toml`.
fn feature_config(settings: &str) -> hava_model::config::FeatureConfig {
    let text = format!(
        "variant = \"lg-gcn\"\n[features]\nbackend = \"whisper-base\"\ndim = 512\nwindow = 16\n[features.settings]\n{settings}\n"
    );
    hava_model::ModelConfig::from_toml_str(&text, "test")
        .unwrap()
        .features
}

#[test]
fn open_from_config_puts_the_fast_encoder_behind_the_same_settings() {
    let dir = tempfile::tempdir().unwrap();
    let settings = format!(
        "model_dir = {:?}\nwindow_frames = 1000\noverlap_frames = 300",
        dir.path().display().to_string()
    );
    let cfg = feature_config(&settings);
    let fast = hava_engine::whisper::open_from_config(&cfg, None).unwrap();
    let candle = hava_features::open_from_config(&cfg, None).unwrap();
    assert_eq!(fast.backend(), candle.backend());
    assert_eq!(fast.settings(), candle.settings());
    assert_eq!((fast.dim(), fast.fps()), (candle.dim(), candle.fps()));
    // Loading happens on first use, from the folder named.
    let message = fast.extract(&[0.1; 1000]).unwrap_err().to_string();
    assert!(message.contains("hava setup"), "{message}");
    // Bad settings are hava-features' errors.
    let bad = feature_config("overlap_frames = 900");
    let message = hava_engine::whisper::open_from_config(&bad, None)
        .err()
        .unwrap()
        .to_string();
    assert!(message.contains("overlap_frames"), "{message}");
    let unknown = feature_config("layer = 3");
    assert!(hava_engine::whisper::open_from_config(&unknown, None).is_err());
}

// ---- Real weights ----------------------------------------------------------------------

fn installed_dir() -> Option<PathBuf> {
    let dir = hava_features::setup::whisper_base_dir(
        &hava_features::setup::resolve_cache_dir(None).ok()?,
    );
    hava_features::setup::installed(&dir).map(|_| dir)
}

fn real_weights() -> Option<PathBuf> {
    installed_dir().or_else(|| {
        hava_testkit::skip(
            "Whisper base weights not installed: run `hava setup` (or set HAVA_CACHE_DIR)",
        );
        None
    })
}

fn speech_asset(name: &str) -> Option<Vec<f32>> {
    let path = hava_testkit::shared_asset("speech").join(name);
    if !path.is_file() {
        hava_testkit::skip_optional(&format!("{} not found", path.display()));
        return None;
    }
    Some(hava_audio::load_mono(&path, Some(16000)).unwrap().samples)
}

#[test]
fn real_whisper_base_on_real_speech_matches_candle_through_the_stitched_path() {
    let Some(dir) = real_weights() else { return };
    // 34 s of real speech: two overlapping 30 s windows.
    let (Some(a), Some(b)) = (
        speech_asset("selftalk_ted.wav"),
        speech_asset("codetalker_man.wav"),
    ) else {
        return;
    };
    let samples: Vec<f32> = a.into_iter().chain(b).collect();
    assert!(samples.len() > 30 * 16000);
    let stitch = StitchConfig::default();
    let model = WhisperModel::load(&dir, &Device::Cpu).unwrap();
    let want = model.encode(&samples, &stitch).unwrap();
    let fast = FastWhisperBase::new(dir.clone(), stitch).unwrap();
    let candle = hava_features::backends::WhisperBase::new(dir, stitch).unwrap();
    assert_eq!(fast.settings(), candle.settings());
    let got = fast.extract(&samples).unwrap();
    assert_eq!(got.shape(), want.shape());
    let scale = spread(want.as_slice());
    let diff = max_abs_diff(got.as_slice(), want.as_slice());
    let mean_abs =
        want.as_slice().iter().map(|v| v.abs()).sum::<f32>() / want.as_slice().len() as f32;
    eprintln!(
        "Whisper base, {:.1} s of speech: max |fast - candle| = {diff:.3e}, max |state| = {scale:.3} (mean {mean_abs:.3}), relative {:.2e}",
        samples.len() as f64 / 16000.0,
        diff / scale
    );
    assert!(scale > 1.0);
    assert!(diff <= 1e-3 * scale, "{diff:e} vs scale {scale}");
}
