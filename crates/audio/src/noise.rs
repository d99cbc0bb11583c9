//! White Gaussian noise at a requested signal-to-noise ratio, seeded and reproducible, for
//! the paper's noisy-audio experiment (noise is added before feature extraction).
//!
//! The generator is xoshiro256++ seeded with `seed` (rand's `Xoshiro256PlusPlus`, whose
//! output is fixed by its published algorithm) and standard normal draws come from
//! `rand_distr::StandardNormal`, so a seed gives the same noise on every platform.

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};

use crate::{Error, Result};

/// How the noise power is set from the SNR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NoiseScaling {
    /// i.i.d. `N(0, P_signal / 10^(snr/10))` samples: the usual definition; the realised SNR
    /// scatters around the request by about `4.3 * sqrt(2 / n)` dB (0.03 dB for 1 s at 16 kHz).
    #[default]
    Expected,
    /// The drawn noise is rescaled so that its realised power gives exactly the requested SNR.
    Exact,
}

/// Mean power of a signal, `mean(x^2)`.
pub fn signal_power(samples: &[f32]) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    samples
        .iter()
        .map(|&s| f64::from(s) * f64::from(s))
        .sum::<f64>()
        / samples.len() as f64
}

/// Realised SNR in dB of `noisy` relative to `clean`: `10 log10(P(clean) / P(noisy - clean))`.
pub fn realised_snr_db(clean: &[f32], noisy: &[f32]) -> f64 {
    let noise_power = clean
        .iter()
        .zip(noisy)
        .map(|(&c, &n)| (f64::from(n) - f64::from(c)).powi(2))
        .sum::<f64>()
        / clean.len().max(1) as f64;
    10.0 * (signal_power(clean) / noise_power).log10()
}

/// Returns `samples` plus white Gaussian noise at `snr_db` (relative to the signal's mean
/// power), drawn from a generator seeded with `seed`.
pub fn add_white_noise(
    samples: &[f32],
    snr_db: f64,
    seed: u64,
    scaling: NoiseScaling,
) -> Result<Vec<f32>> {
    if !snr_db.is_finite() {
        return Err(Error::InvalidArgument(format!(
            "SNR must be finite, got {snr_db} dB"
        )));
    }
    let power = signal_power(samples);
    if !(power.is_finite() && power > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "SNR is undefined for a signal of power {power} (silent, empty or non-finite)"
        )));
    }
    let noise_power = power / 10f64.powf(snr_db / 10.0);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut noise: Vec<f64> = (0..samples.len())
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let drawn_power = match scaling {
        NoiseScaling::Expected => 1.0,
        NoiseScaling::Exact => noise.iter().map(|v| v * v).sum::<f64>() / noise.len() as f64,
    };
    let scale = (noise_power / drawn_power).sqrt();
    for v in &mut noise {
        *v *= scale;
    }
    Ok(samples
        .iter()
        .zip(&noise)
        .map(|(&s, &n)| (f64::from(s) + n) as f32)
        .collect())
}
