//! The fast pose-module path against hava-model's candle `Psm` (the reference) at the
//! default widths: one pass, chunked streaming over uneven chunks on both sides, odd
//! shapes, and bad input.

use hava_bench::reference::{
    max_abs_diff, random_mels, reference_psm, reference_psm_chunk, reference_psm_normalized,
};
use hava_engine::{EngineError, NamedWeights, PsmEngine};
use hava_model::ModelConfig;

const TOL: f32 = 1e-4;

fn spread(v: &[f32]) -> f32 {
    v.iter().fold(0f32, |a, x| a.max(x.abs()))
}

#[test]
fn one_pass_and_uneven_chunks_match_candle_at_default_widths() {
    let cfg = ModelConfig::default();
    let (psm, varmap) = reference_psm(&cfg, 31).unwrap();
    let engine = PsmEngine::from_varmap(&cfg, &varmap).unwrap();
    let m = engine.mels();
    let frames = 97;
    let mels = random_mels(m, frames, 4);

    let mut state = psm.zero_state(1).unwrap();
    let expected = reference_psm_chunk(&psm, &mut state, &mels, m).unwrap();
    let got = engine.forward(&mels).unwrap();
    let diff = max_abs_diff(&got, &expected);
    eprintln!(
        "one pass: max |fast - candle| = {diff:e}, max |rotvec| = {}",
        spread(&expected)
    );
    assert!(
        spread(&expected) > 0.02,
        "outputs are trivially small ({})",
        spread(&expected)
    );
    assert!(diff <= TOL, "one pass differs by {diff:e}");

    // 7 uneven chunks, including ones shorter than the convolutions' context.
    let sizes = [1, 2, 17, 5, 33, 1, 38];
    assert_eq!(sizes.iter().sum::<usize>(), frames);
    let mut stream = engine.new_stream();
    let mut state = psm.zero_state(1).unwrap();
    let (mut fast, mut reference) = (Vec::new(), Vec::new());
    let mut start = 0;
    for len in sizes {
        let piece = &mels[start * m..(start + len) * m];
        let mut out = vec![0f32; len * 3];
        engine.forward_chunk(&mut stream, piece, &mut out).unwrap();
        fast.extend(out);
        reference.extend(reference_psm_chunk(&psm, &mut state, piece, m).unwrap());
        start += len;
    }
    assert_eq!(stream.frames(), frames);
    let chunked_vs_candle = max_abs_diff(&fast, &reference);
    let chunked_vs_one_pass = max_abs_diff(&fast, &got);
    eprintln!(
        "chunked: vs candle chunked {chunked_vs_candle:e}, vs one pass {chunked_vs_one_pass:e}"
    );
    assert!(chunked_vs_candle <= TOL, "{chunked_vs_candle:e}");
    assert!(max_abs_diff(&fast, &expected) <= TOL);
    assert!(chunked_vs_one_pass <= 1e-5, "{chunked_vs_one_pass:e}");
}

/// Input statistics far from zero-mean unit-scale, like raw log-mel's.
fn statistics(m: usize) -> (Vec<f32>, Vec<f32>) {
    let mean = (0..m).map(|k| -9.0 + 0.05 * k as f32).collect();
    let std = (0..m).map(|k| 0.5 + 0.03 * k as f32).collect();
    (mean, std)
}

#[test]
fn input_statistics_normalise_like_a_hand_normalised_input_in_both_paths() {
    let cfg = ModelConfig::default();
    let m = cfg.psm.mels;
    let (mean, std) = statistics(m);
    let (normalized, plain, varmap) = reference_psm_normalized(&cfg, 17, &mean, &std).unwrap();
    assert!(normalized.normalizes_input() && !plain.normalizes_input());
    let frames = 41;
    // Raw frames around the statistics, and the same frames normalised by hand.
    let unit = random_mels(m, frames, 9);
    let raw: Vec<f32> = unit
        .iter()
        .enumerate()
        .map(|(i, u)| mean[i % m] + std[i % m] * (u + 1.0))
        .collect();
    let by_hand: Vec<f32> = raw
        .iter()
        .enumerate()
        .map(|(i, x)| (x - mean[i % m]) / std[i % m])
        .collect();
    let run = |psm: &hava_model::Psm, x: &[f32]| {
        reference_psm_chunk(psm, &mut psm.zero_state(1).unwrap(), x, m).unwrap()
    };
    let expected = run(&plain, &by_hand);
    let candle = run(&normalized, &raw);
    assert!(spread(&expected) > 0.02, "{}", spread(&expected));
    let d = max_abs_diff(&candle, &expected);
    eprintln!("candle normalised vs hand-normalised input: {d:e}");
    assert!(d <= 1e-5, "{d:e}");
    // Unnormalised, the same weights give something else: the statistics are applied.
    assert!(max_abs_diff(&run(&plain, &raw), &expected) > 1e-2);

    let engine = PsmEngine::from_varmap(&cfg, &varmap).unwrap();
    let fast = engine.forward(&raw).unwrap();
    let d = max_abs_diff(&fast, &expected);
    eprintln!("fast normalised vs hand-normalised input: {d:e}");
    assert!(d <= TOL, "{d:e}");
    // Chunked streaming normalises every chunk, context included.
    let mut stream = engine.new_stream();
    let mut chunked = Vec::new();
    for piece in raw.chunks(7 * m) {
        let mut out = vec![0f32; piece.len() / m * 3];
        engine.forward_chunk(&mut stream, piece, &mut out).unwrap();
        chunked.extend(out);
    }
    assert!(max_abs_diff(&chunked, &fast) <= 1e-5);

    // No convolutions: the normalised rows feed the first LSTM layer directly.
    let mut cfg = cfg;
    cfg.psm.conv_layers = 0;
    let (normalized, plain, varmap) = reference_psm_normalized(&cfg, 3, &mean, &std).unwrap();
    let engine = PsmEngine::from_varmap(&cfg, &varmap).unwrap();
    let expected = run(&plain, &by_hand);
    assert!(max_abs_diff(&run(&normalized, &raw), &expected) <= 1e-5);
    assert!(max_abs_diff(&engine.forward(&raw).unwrap(), &expected) <= TOL);
}

#[test]
fn a_non_positive_input_std_is_refused_by_both_paths() {
    let cfg = ModelConfig::default();
    let m = cfg.psm.mels;
    let (mean, mut std) = statistics(m);
    std[3] = 0.0;
    let err = match reference_psm_normalized(&cfg, 1, &mean, &std) {
        Ok(_) => panic!("a zero std was accepted by the candle model"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains("input_norm.std"), "{err}");
    let (_, varmap) = reference_psm(&cfg, 1).unwrap();
    let weights = |std: &[f32]| {
        let mut tensors = hava_model::checkpoint::varmap_tensors(&varmap)
            .into_iter()
            .collect::<std::collections::HashMap<_, _>>();
        let dev = candle_core::Device::Cpu;
        tensors.insert(
            "psm.input_norm.mean".into(),
            candle_core::Tensor::from_slice(&mean, m, &dev).unwrap(),
        );
        tensors.insert(
            "psm.input_norm.std".into(),
            candle_core::Tensor::from_slice(std, m, &dev).unwrap(),
        );
        NamedWeights::new(tensors)
    };
    let err = PsmEngine::new(&cfg, &weights(&std))
        .unwrap_err()
        .to_string();
    assert!(err.contains("input_norm.std"), "{err}");
    std[3] = 1.0;
    assert!(PsmEngine::new(&cfg, &weights(&std)).is_ok());
}

#[test]
fn odd_shapes_match_candle() {
    // Three LSTM layers (the ping-pong buffers' other parity), kernel 1 (no context), and
    // no convolutions at all.
    for (conv_layers, kernel, lstm_layers) in [(2, 4, 3), (3, 1, 1), (0, 3, 2)] {
        let mut cfg = ModelConfig::default();
        cfg.psm.mels = 12;
        cfg.psm.conv_layers = conv_layers;
        cfg.psm.conv_channels = 16;
        cfg.psm.kernel = kernel;
        cfg.psm.lstm_layers = lstm_layers;
        cfg.psm.lstm_hidden = 24;
        let (psm, varmap) = reference_psm(&cfg, 5).unwrap();
        let engine = PsmEngine::from_varmap(&cfg, &varmap).unwrap();
        let mels = random_mels(12, 20, 8);
        let mut state = psm.zero_state(1).unwrap();
        let mut stream = engine.new_stream();
        for piece in mels.chunks(12 * 7) {
            let want = reference_psm_chunk(&psm, &mut state, piece, 12).unwrap();
            let mut got = vec![0f32; want.len()];
            engine.forward_chunk(&mut stream, piece, &mut got).unwrap();
            let diff = max_abs_diff(&got, &want);
            assert!(
                diff <= TOL,
                "convs {conv_layers} kernel {kernel} lstm {lstm_layers}: {diff:e}"
            );
            assert!(spread(&want) > 1e-3);
        }
    }
}

#[test]
fn buffers_are_reused_across_chunks() {
    let cfg = ModelConfig::default();
    let (_, varmap) = reference_psm(&cfg, 2).unwrap();
    let engine = PsmEngine::from_varmap(&cfg, &varmap).unwrap();
    let m = engine.mels();
    let chunk = random_mels(m, 16, 1);
    let mut out = vec![0f32; 16 * 3];
    let mut stream = engine.new_stream();
    engine.forward_chunk(&mut stream, &chunk, &mut out).unwrap();
    let bytes = stream.allocated_bytes();
    for _ in 0..20 {
        engine.forward_chunk(&mut stream, &chunk, &mut out).unwrap();
    }
    assert_eq!(stream.allocated_bytes(), bytes);
    // The state carries over: the same chunk again gives another output.
    let mut fresh = vec![0f32; 16 * 3];
    engine
        .forward_chunk(&mut engine.new_stream(), &chunk, &mut fresh)
        .unwrap();
    assert!(max_abs_diff(&out, &fresh) > 1e-4);
}

#[test]
fn bad_input_and_missing_weights_are_errors() {
    let cfg = ModelConfig::default();
    let (_, varmap) = reference_psm(&cfg, 3).unwrap();
    let engine = PsmEngine::from_varmap(&cfg, &varmap).unwrap();
    let m = engine.mels();
    let mut stream = engine.new_stream();
    let mut out = vec![0f32; 6];
    let partial = vec![0f32; m + 1];
    assert!(matches!(
        engine.forward_chunk(&mut stream, &partial, &mut out),
        Err(EngineError::Input(_))
    ));
    let mut mels = random_mels(m, 2, 1);
    assert!(matches!(
        engine.forward_chunk(&mut stream, &mels, &mut out[..3]),
        Err(EngineError::Input(_))
    ));
    mels[m + 5] = f32::NAN;
    let err = engine
        .forward_chunk(&mut stream, &mels, &mut out)
        .unwrap_err()
        .to_string();
    assert!(err.contains("frame 1"), "{err}");

    // A stream of an engine of other widths is refused, not misread.
    let mut small = cfg.clone();
    small.psm.lstm_hidden = 32;
    let (_, other) = reference_psm(&small, 3).unwrap();
    let other = PsmEngine::from_varmap(&small, &other).unwrap();
    let mels = random_mels(m, 2, 1);
    assert!(matches!(
        engine.forward_chunk(&mut other.new_stream(), &mels, &mut out),
        Err(EngineError::Input(_))
    ));

    let mut tensors: std::collections::HashMap<_, _> =
        hava_model::checkpoint::varmap_tensors(&varmap)
            .into_iter()
            .collect();
    tensors.remove("psm.lstm.weight_hh_l1");
    let err = PsmEngine::new(&cfg, &NamedWeights::new(tensors)).unwrap_err();
    assert!(err.to_string().contains("psm.lstm.weight_hh_l1"), "{err}");
}
