//! Resampling against soxr (HQ) outputs written by scripts/fixtures/librosa_mel.py: same
//! length, no timing offset, small difference.

mod common;

use common::{librosa_fixtures, manifest, read_npy, signal};
use hava_audio::resample;

/// `x` delayed by `delay` samples with a Hann-windowed sinc (fractional delay filter).
fn fractional_delay(x: &[f32], delay: f64) -> Vec<f64> {
    const HALF: i64 = 32;
    let taps: Vec<f64> = (-HALF..=HALF)
        .map(|k| {
            let t = k as f64 - delay;
            let sinc = if t.abs() < 1e-12 {
                1.0
            } else {
                (std::f64::consts::PI * t).sin() / (std::f64::consts::PI * t)
            };
            sinc * (0.5 + 0.5 * (std::f64::consts::PI * t / (HALF as f64 + 1.0)).cos())
        })
        .collect();
    let gain: f64 = taps.iter().sum();
    (0..x.len() as i64)
        .map(|n| {
            (-HALF..=HALF)
                .zip(&taps)
                .filter_map(|(k, w)| {
                    x.get(usize::try_from(n - k).ok()?)
                        .map(|&v| w * f64::from(v))
                })
                .sum::<f64>()
                / gain
        })
        .collect()
}

/// `x` low-passed at `cutoff` (fraction of Nyquist) by a Hann-windowed sinc, zero phase.
fn low_pass(x: &[f32], cutoff: f64) -> Vec<f32> {
    const HALF: i64 = 64;
    let taps: Vec<f64> = (-HALF..=HALF)
        .map(|k| {
            let t = k as f64;
            let sinc = if k == 0 {
                cutoff
            } else {
                (std::f64::consts::PI * cutoff * t).sin() / (std::f64::consts::PI * t)
            };
            sinc * (0.5 + 0.5 * (std::f64::consts::PI * t / (HALF as f64 + 1.0)).cos())
        })
        .collect();
    let gain: f64 = taps.iter().sum();
    (0..x.len() as i64)
        .map(|n| {
            ((-HALF..=HALF)
                .zip(&taps)
                .filter_map(|(k, w)| {
                    x.get(usize::try_from(n - k).ok()?)
                        .map(|&v| w * f64::from(v))
                })
                .sum::<f64>()
                / gain) as f32
        })
        .collect()
}

/// Relative RMS difference of `ours` delayed by `delay` against `reference`, away from the
/// ends (where the two resamplers' edge handling differs).
fn relative_rms(ours: &[f32], reference: &[f32], delay: f64) -> f64 {
    let shifted = fractional_delay(ours, delay);
    let margin = 40;
    let range = margin..reference.len() - margin;
    let (mut err, mut power) = (0.0, 0.0);
    for i in range {
        err += (shifted[i] - f64::from(reference[i])).powi(2);
        power += f64::from(reference[i]).powi(2);
    }
    (err / power).sqrt()
}

#[test]
fn resample_vs_soxr() {
    let manifest = manifest(&librosa_fixtures());
    let cases = manifest["resample"].as_array().unwrap();
    assert!(cases.len() >= 3);
    for case in cases {
        let name = case["case"].as_str().unwrap();
        let Some(mut input) = signal(case["signal"].as_str().unwrap()) else {
            continue;
        };
        input.truncate(case["input_frames"].as_u64().unwrap() as usize);
        let from = case["sample_rate_from"].as_u64().unwrap() as u32;
        let to = case["sample_rate_to"].as_u64().unwrap() as u32;
        let ours = resample::resample(&input, from, to).unwrap();
        let (_, reference) = read_npy(&librosa_fixtures().join(case["output"].as_str().unwrap()));
        assert_eq!(
            ours.len(),
            reference.len(),
            "{name}: length differs from soxr"
        );
        assert_eq!(ours.len(), resample::output_len(input.len(), from, to));

        // Best-fit timing offset on a 0.01-sample grid: must be zero (no residual delay).
        let (best_delay, best_err) = (-30..=30)
            .map(|k| {
                let d = f64::from(k) * 0.01;
                (d, relative_rms(&ours, &reference, d))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        let err = relative_rms(&ours, &reference, 0.0);
        // The two anti-aliasing filters differ only in their transition bands (the top ~10%
        // below the lower Nyquist frequency): below 80% of it the outputs must agree tightly.
        let passband_cutoff = 0.8 * f64::from(from.min(to)) / f64::from(to);
        let passband_err = relative_rms(
            &low_pass(&ours, passband_cutoff),
            &low_pass(&reference, passband_cutoff),
            0.0,
        );
        eprintln!(
            "{name}: relative RMS diff {err:.2e} (below 0.8 Nyquist {passband_err:.2e}), \
             best-fit offset {best_delay:+.2} samples"
        );
        assert!(
            best_delay.abs() <= 0.011,
            "{name}: timing offset {best_delay} samples vs soxr"
        );
        assert!(best_err <= err);
        assert!(
            passband_err <= 1e-3,
            "{name}: passband relative RMS diff {passband_err:e}"
        );
        // White noise has by far the most energy in the transition band (measured 0.11);
        // tones, the chirp and speech differ by about 3e-4 or less.
        let limit = if name.starts_with("noise") { 0.2 } else { 1e-3 };
        assert!(
            err <= limit,
            "{name}: relative RMS diff {err:e} > {limit:e}"
        );
    }
}

#[test]
fn identity_rate_is_a_copy_and_empty_stays_empty() {
    let x = signal("tone_44k").unwrap();
    assert_eq!(resample::resample(&x, 44100, 44100).unwrap(), x);
    assert!(resample::resample(&[], 44100, 16000).unwrap().is_empty());
}
