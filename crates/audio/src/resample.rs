//! Band-limited sample-rate conversion (any rate to any rate), used to bring speech to the
//! 16 kHz the feature extractors expect.
//!
//! Built on rubato's synchronous FFT resampler in `f64`. Two details make the output line up
//! with soxr (`soxr.resample`, librosa's `res_type='soxr_hq'`):
//!
//! - **Timing.** rubato trims `fft_size_out / 2` output frames of filter delay, while its
//!   filter is centred on input frame `fft_size_in / 2` (integer division). When either FFT
//!   size is odd the two disagree by a fraction of a sample: with rubato's default sizes,
//!   44.1 kHz -> 16 kHz comes out 0.18 output samples early (half an input sample) and
//!   22.05 kHz -> 16 kHz 0.36 early. We choose an even number of FFT blocks, so both sizes are
//!   even and the delay trimmed is exactly the filter's: no fractional offset remains (the
//!   test `resample_vs_soxr` measures the best-fit offset against soxr to be 0).
//! - **Length.** soxr returns `round(n * to / from)` frames (halves round up); so do we.
//!
//! The remaining difference to soxr is the anti-aliasing filter's transition band (a few
//! hundred Hz just below the new Nyquist frequency): tones in the passband agree to about
//! 1e-4 of full scale; for speech the relative RMS difference is about 1e-3.

use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Resampler, WindowFunction};

use crate::{Error, Result};

/// The FFT block on the lower-rate side has about this many frames. It sets rubato's filter
/// length and cutoff; around 320 its passband edge is closest to soxr's HQ setting (measured
/// against soxr on speech at 16, 22.05, 24, 44.1 and 48 kHz).
const TARGET_LOW_RATE_BLOCK: usize = 320;

/// Number of output frames for `input_frames` frames resampled `from` -> `to`: soxr's
/// `round(n * to / from)`, halves rounded up.
pub fn output_len(input_frames: usize, from: u32, to: u32) -> usize {
    let numerator = 2 * input_frames as u128 * u128::from(to) + u128::from(from);
    (numerator / (2 * u128::from(from))) as usize
}

/// Resamples mono audio from `from` Hz to `to` Hz.
pub fn resample(samples: &[f32], from: u32, to: u32) -> Result<Vec<f32>> {
    resample_interleaved(samples, 1, from, to)
}

/// Resamples interleaved audio with `channels` channels; returns interleaved audio with
/// [`output_len`] frames.
pub fn resample_interleaved(
    samples: &[f32],
    channels: usize,
    from: u32,
    to: u32,
) -> Result<Vec<f32>> {
    if from == 0 || to == 0 {
        return Err(Error::InvalidArgument(format!(
            "sample rates must be positive (got {from} Hz -> {to} Hz)"
        )));
    }
    if channels == 0 || !samples.len().is_multiple_of(channels) {
        return Err(Error::InvalidArgument(format!(
            "{} interleaved samples do not divide into {channels} channels",
            samples.len()
        )));
    }
    if from == to {
        return Ok(samples.to_vec());
    }
    let frames = samples.len() / channels;
    let wanted = output_len(frames, from, to);
    if frames == 0 {
        return Ok(Vec::new());
    }
    let resampler_error = |reason: String| Error::Resample { from, to, reason };

    let common = gcd(from as usize, to as usize);
    let (min_in, min_out) = (from as usize / common, to as usize / common);
    // An even block count makes both FFT sizes even, which removes rubato's fractional delay
    // (see the module docs).
    let blocks = 2 * TARGET_LOW_RATE_BLOCK.div_ceil(2 * min_in.min(min_out));
    let mut resampler = Fft::<f64>::new_custom(
        from as usize,
        to as usize,
        blocks * min_in,
        1,
        channels,
        WindowFunction::BlackmanHarris2,
        FixedSync::Input,
    )
    .map_err(|e| resampler_error(e.to_string()))?;

    let input: Vec<f64> = samples.iter().map(|&s| f64::from(s)).collect();
    let adapter = InterleavedSlice::new(&input, channels, frames)
        .map_err(|e| resampler_error(e.to_string()))?;
    let output = resampler
        .process_all(&adapter, frames, None)
        .map_err(|e| resampler_error(e.to_string()))?;
    let mut data = output.take_data();
    // rubato returns ceil(n * ratio) frames; soxr's round() is never longer.
    data.truncate(wanted * channels);
    data.resize(wanted * channels, 0.0);
    Ok(data.into_iter().map(|s| s as f32).collect())
}

fn gcd(mut a: usize, mut b: usize) -> usize {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_len_rounds_like_soxr() {
        // Values read off soxr 1.2 for these lengths (see resample_vs_soxr for the data test).
        assert_eq!(output_len(1, 16000, 8000), 1);
        assert_eq!(output_len(3, 16000, 8000), 2);
        assert_eq!(output_len(101, 44100, 16000), 37);
        assert_eq!(output_len(44101, 44100, 16000), 16000);
        assert_eq!(output_len(1000, 22050, 16000), 726);
    }

    #[test]
    fn rejects_zero_rates_and_ragged_channels() {
        assert!(matches!(
            resample(&[0.0; 10], 0, 16000),
            Err(Error::InvalidArgument(_))
        ));
        assert!(matches!(
            resample_interleaved(&[0.0; 5], 2, 44100, 16000),
            Err(Error::InvalidArgument(_))
        ));
    }

    #[test]
    fn stereo_channels_stay_separate() {
        let frames = 4410;
        let mut interleaved = Vec::with_capacity(2 * frames);
        for i in 0..frames {
            let t = i as f64 / 44100.0;
            interleaved.push((2.0 * std::f64::consts::PI * 300.0 * t).sin() as f32);
            interleaved.push(0.0);
        }
        let out = resample_interleaved(&interleaved, 2, 44100, 16000).unwrap();
        assert_eq!(out.len(), 2 * output_len(frames, 44100, 16000));
        let right_peak = out
            .iter()
            .skip(1)
            .step_by(2)
            .fold(0.0f32, |m, s| m.max(s.abs()));
        let left_peak = out.iter().step_by(2).fold(0.0f32, |m, s| m.max(s.abs()));
        assert!(right_peak < 1e-6, "silent channel picked up {right_peak}");
        assert!((left_peak - 1.0).abs() < 0.01, "tone peak {left_peak}");
    }
}
