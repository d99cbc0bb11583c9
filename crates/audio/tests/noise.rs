//! Seeded white noise at a requested SNR.

mod common;

use hava_audio::noise::{self, NoiseScaling};

fn speech_like() -> Vec<f32> {
    // 10 s at 16 kHz of the chirp fixture repeated (a deterministic non-trivial signal).
    let chirp = common::signal("chirp_16k").unwrap();
    chirp.iter().copied().cycle().take(160_000).collect()
}

#[test]
fn realised_snr_is_within_a_tenth_of_a_db() {
    let clean = speech_like();
    for snr in [-5.0, 0.0, 10.0, 20.0, 40.0] {
        for scaling in [NoiseScaling::Expected, NoiseScaling::Exact] {
            let noisy = noise::add_white_noise(&clean, snr, 7, scaling).unwrap();
            let realised = noise::realised_snr_db(&clean, &noisy);
            assert!(
                (realised - snr).abs() < 0.1,
                "{scaling:?}: asked {snr} dB, got {realised} dB"
            );
            if scaling == NoiseScaling::Exact {
                assert!(
                    (realised - snr).abs() < 1e-3,
                    "exact scaling gave {realised} dB"
                );
            }
        }
    }
}

#[test]
fn seeds_are_reproducible_and_distinct() {
    let clean = speech_like();
    let a = noise::add_white_noise(&clean, 10.0, 42, NoiseScaling::Expected).unwrap();
    let b = noise::add_white_noise(&clean, 10.0, 42, NoiseScaling::Expected).unwrap();
    let c = noise::add_white_noise(&clean, 10.0, 43, NoiseScaling::Expected).unwrap();
    assert_eq!(a, b);
    let differing = a.iter().zip(&c).filter(|(x, y)| x != y).count();
    assert!(
        differing > clean.len() * 99 / 100,
        "only {differing} samples differ"
    );
}

#[test]
fn noise_is_white_and_zero_mean() {
    let clean = vec![0.0f32; 100_000];
    let mut with_tone = clean.clone();
    with_tone[0] = 1.0; // power 1e-5: the SNR is defined, the signal negligible elsewhere
    let noisy = noise::add_white_noise(&with_tone, 0.0, 3, NoiseScaling::Exact).unwrap();
    let n: Vec<f64> = noisy
        .iter()
        .zip(&with_tone)
        .map(|(&y, &x)| f64::from(y - x))
        .collect();
    let mean = n.iter().sum::<f64>() / n.len() as f64;
    let var = n.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n.len() as f64;
    let lag1 = n
        .windows(2)
        .map(|w| (w[0] - mean) * (w[1] - mean))
        .sum::<f64>()
        / n.len() as f64;
    assert!(
        mean.abs() < 4.0 * (var / n.len() as f64).sqrt(),
        "mean {mean}"
    );
    assert!(
        (lag1 / var).abs() < 0.02,
        "lag-1 autocorrelation {}",
        lag1 / var
    );
}

#[test]
fn undefined_snr_is_an_error() {
    assert!(noise::add_white_noise(&[0.0; 100], 10.0, 1, NoiseScaling::Expected).is_err());
    assert!(noise::add_white_noise(&[], 10.0, 1, NoiseScaling::Expected).is_err());
    assert!(noise::add_white_noise(&[0.5; 100], f64::INFINITY, 1, NoiseScaling::Expected).is_err());
}
