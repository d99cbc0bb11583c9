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
use rubato::{Fft, FixedSync, Indexing, Resampler, WindowFunction};

use crate::{Error, Result};

/// The FFT block on the lower-rate side has about this many frames. It sets rubato's filter
/// length and cutoff; around 320 its passband edge is closest to soxr's HQ setting (measured
/// against soxr on speech at 16, 22.05, 24, 44.1 and 48 kHz).
const TARGET_LOW_RATE_BLOCK: usize = 320;

/// The largest resampling filter built (its FFT blocks' frames in and out). Every common
/// rate's ratio to 16 kHz (8 to 768 kHz, 11.025 kHz's family, NTSC's 47.952 kHz) needs at
/// most 15,680 (768 kHz); a coprime rate such as 136,447 Hz would need 305k (46 MB).
pub const MAX_FILTER_FRAMES: usize = 1 << 16;

/// The frames of the FFT blocks (in plus out) of the filter `from` -> `to` (see
/// [`MAX_FILTER_FRAMES`]).
pub fn filter_frames(from: u32, to: u32) -> usize {
    let (min_in, min_out, blocks) = fft_blocks(from, to);
    blocks * (min_in + min_out)
}

/// The ratio `from : to` in lowest terms, and the even count of its blocks the filter uses.
fn fft_blocks(from: u32, to: u32) -> (usize, usize, usize) {
    let common = gcd(from as usize, to as usize);
    let (min_in, min_out) = (from as usize / common, to as usize / common);
    // An even block count makes both FFT sizes even, which removes rubato's fractional delay
    // (see the module docs).
    let blocks = 2 * TARGET_LOW_RATE_BLOCK.div_ceil(2 * min_in.min(min_out));
    (min_in, min_out, blocks)
}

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
    let mut resampler = fft_resampler(from, to, channels)?;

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

/// The resampler both the whole-clip and the streaming paths use.
fn fft_resampler(from: u32, to: u32, channels: usize) -> Result<Fft<f64>> {
    let (min_in, min_out, blocks) = fft_blocks(from, to);
    let frames = filter_frames(from, to);
    if frames > MAX_FILTER_FRAMES {
        return Err(Error::FilterTooLarge {
            from,
            to,
            ratio: format!("{min_in}:{min_out}"),
            frames,
        });
    }
    Fft::<f64>::new_custom(
        from as usize,
        to as usize,
        blocks * min_in,
        1,
        channels,
        WindowFunction::BlackmanHarris2,
        FixedSync::Input,
    )
    .map_err(|e| Error::Resample {
        from,
        to,
        reason: e.to_string(),
    })
}

/// Mono audio arriving in pieces, resampled `from` -> `to` as it comes: the same resampler
/// as [`resample`], fed one fixed input block at a time with its startup delay trimmed,
/// and its end padded and cut to [`output_len`], so the result equals [`resample`] of the
/// whole audio (a live session sees the samples `hava animate` decodes from a file).
pub struct StreamResampler {
    from: u32,
    to: u32,
    resampler: Fft<f64>,
    /// Input not yet a whole block.
    pending: Vec<f64>,
    /// Output frames of startup delay still to drop.
    to_trim: usize,
    input_frames: usize,
    output_frames: usize,
    out_block: Vec<f64>,
}

impl StreamResampler {
    pub fn new(from: u32, to: u32) -> Result<Self> {
        if from == 0 || to == 0 {
            return Err(Error::InvalidArgument(format!(
                "sample rates must be positive (got {from} Hz -> {to} Hz)"
            )));
        }
        let resampler = fft_resampler(from, to, 1)?;
        let to_trim = resampler.output_delay();
        let out_block = vec![0.0; resampler.output_frames_max()];
        Ok(StreamResampler {
            from,
            to,
            resampler,
            pending: Vec::new(),
            to_trim,
            input_frames: 0,
            output_frames: 0,
            out_block,
        })
    }
    /// Resamples `samples`, appending every output sample that is final to `out`.
    pub fn push(&mut self, samples: &[f32], out: &mut Vec<f32>) -> Result<()> {
        self.input_frames += samples.len();
        self.pending.extend(samples.iter().map(|&s| f64::from(s)));
        let block = self.resampler.input_frames_next();
        let mut start = 0;
        while self.pending.len() - start >= block {
            self.process(start, block, None, out)?;
            start += block;
        }
        self.pending.drain(..start);
        Ok(())
    }

    /// Ends the input: the last partial block, then zeros until the output has
    /// [`output_len`] samples in all.
    pub fn finish(&mut self, out: &mut Vec<f32>) -> Result<()> {
        let wanted = output_len(self.input_frames, self.from, self.to);
        let block = self.resampler.input_frames_next();
        let partial = self.pending.len();
        self.pending.resize(block, 0.0);
        if partial > 0 {
            self.process(0, block, Some(partial), out)?;
        }
        while self.output_frames < wanted {
            self.process(0, block, Some(0), out)?;
        }
        // rubato gives ceil(n * ratio) frames and more; the file path keeps round(n * ratio).
        // The blocks pushed before gave fewer than that (the trimmed delay), so the cut
        // falls in what this call added.
        let extra = self.output_frames - wanted;
        out.truncate(out.len() - extra);
        self.output_frames = wanted;
        self.pending.clear();
        Ok(())
    }

    fn process(
        &mut self,
        start: usize,
        block: usize,
        partial: Option<usize>,
        out: &mut Vec<f32>,
    ) -> Result<()> {
        let (from, to) = (self.from, self.to);
        let err = |reason: String| Error::Resample { from, to, reason };
        let input = &self.pending[start..start + block];
        let adapter = InterleavedSlice::new(input, 1, block).map_err(|e| err(e.to_string()))?;
        let frames = self.out_block.len();
        let mut output = InterleavedSlice::new_mut(&mut self.out_block, 1, frames)
            .map_err(|e| err(e.to_string()))?;
        let indexing = partial.map(|n| Indexing::new().partial_len(n));
        let (_, produced) = self
            .resampler
            .process_into_buffer(&adapter, &mut output, indexing.as_ref())
            .map_err(|e| err(e.to_string()))?;
        let trim = self.to_trim.min(produced);
        self.to_trim -= trim;
        out.extend(self.out_block[trim..produced].iter().map(|&s| s as f32));
        self.output_frames += produced - trim;
        Ok(())
    }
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
    fn every_common_rate_fits_the_filter_limit_and_a_coprime_one_does_not() {
        let common = [
            8000, 11025, 12000, 22050, 24000, 32000, 37800, 44056, 44100, 47952, 48000, 50000,
            64000, 88200, 96000, 176400, 192000, 352800, 384000, 705600, 768000,
        ];
        let largest = common
            .iter()
            .map(|&r| filter_frames(r, 16_000))
            .max()
            .unwrap();
        assert!(largest <= 16_000, "{largest}");
        assert!(filter_frames(136_447, 16_000) > MAX_FILTER_FRAMES);
        let e = resample(&[0.0; 64], 136_447, 16_000)
            .unwrap_err()
            .to_string();
        assert!(e.contains("136447 Hz") && e.contains("136447:16000"), "{e}");
    }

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

    fn tone(n: usize, rate: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let t = i as f64 / f64::from(rate);
                (0.4 * (2.0 * std::f64::consts::PI * 220.0 * t).sin()
                    + 0.2 * (2.0 * std::f64::consts::PI * 1700.0 * t).sin()) as f32
            })
            .collect()
    }

    /// Streamed in uneven pieces, the output is the whole-file resampling.
    #[test]
    fn streamed_equals_whole_clip() {
        for (rate, n) in [
            (48_000, 48_000 + 777),
            (44_100, 30_011),
            (8_000, 5),
            (22_050, 0),
        ] {
            let input = tone(n, rate);
            let want = resample(&input, rate, 16_000).unwrap();
            let mut stream = StreamResampler::new(rate, 16_000).unwrap();
            let mut got = Vec::new();
            let mut at = 0;
            let mut step = 1;
            while at < input.len() {
                let end = (at + step).min(input.len());
                stream.push(&input[at..end], &mut got).unwrap();
                at = end;
                step = step * 7 % 2003 + 1;
            }
            stream.finish(&mut got).unwrap();
            assert_eq!(got.len(), want.len(), "{rate} Hz, {n} samples");
            let diff = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(diff < 1e-6, "{rate} Hz: max difference {diff}");
        }
    }
}
