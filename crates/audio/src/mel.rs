//! Log-mel spectrograms, numerically the same as `librosa.feature.melspectrogram` (Slaney mel
//! scale, Slaney area normalisation, centred frames, power spectrum) followed by
//! `ln(max(S, 1e-10))`; plus Whisper's log-mel front end ([`whisper_log_mel`]).
//!
//! Arithmetic is `f64` throughout (FFT, filter bank, products); only the result is stored as
//! `f32`. The window is a periodic Hann window of `win_length` samples, centred inside the
//! `n_fft` frame as librosa does (`(n_fft - win_length) / 2` zeros on the left). With
//! `center`, the signal is padded by `n_fft / 2` on both sides before framing, so frame `t` is
//! centred on sample `t * hop_length`, and there are `1 + len / hop_length` frames.

use std::sync::Arc;

use realfft::{RealFftPlanner, RealToComplex};

use crate::{Error, FrameMatrix, Result};

/// How the signal is extended by `n_fft / 2` samples at each end for centred frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PadMode {
    /// Zeros (numpy `'constant'`): librosa >= 0.10's default.
    Zeros,
    /// Mirror without repeating the edge sample (numpy/torch `'reflect'`): librosa < 0.10 and
    /// Whisper. Needs a signal longer than `n_fft / 2` samples.
    Reflect,
}

/// Parameters of a mel spectrogram, named as in librosa.
#[derive(Debug, Clone, PartialEq)]
pub struct MelConfig {
    /// Sample rate the samples are at, Hz. Default 16000.
    pub sample_rate: u32,
    /// FFT size (frame length). Default 512.
    pub n_fft: usize,
    /// Hop between frames, samples. Default 160 (10 ms at 16 kHz: 100 frames per second).
    pub hop_length: usize,
    /// Hann window length, `<= n_fft`. Default 400 (25 ms at 16 kHz).
    pub win_length: usize,
    /// Number of mel bands. Default 80.
    pub n_mels: usize,
    /// Lowest filter edge, Hz. Default 0.
    pub fmin: f64,
    /// Highest filter edge, Hz; `None` means `sample_rate / 2`. Default `None`.
    pub fmax: Option<f64>,
    /// Centre frames on `t * hop_length` by padding `n_fft / 2` each side. Default true.
    pub center: bool,
    /// Padding used when `center`. Default [`PadMode::Zeros`] (librosa >= 0.10).
    pub pad_mode: PadMode,
    /// Exponent of the magnitude spectrum: 2 = power (librosa's default), 1 = magnitude.
    pub power: f64,
}

impl Default for MelConfig {
    fn default() -> Self {
        Self {
            sample_rate: crate::SPEECH_SAMPLE_RATE,
            n_fft: 512,
            hop_length: 160,
            win_length: 400,
            n_mels: 80,
            fmin: 0.0,
            fmax: None,
            center: true,
            pad_mode: PadMode::Zeros,
            power: 2.0,
        }
    }
}

impl MelConfig {
    /// librosa's own defaults for `melspectrogram` at `sample_rate`: n_fft 2048, hop 512,
    /// window 2048, 128 mels, zero padding.
    pub fn librosa_defaults(sample_rate: u32) -> Self {
        Self {
            sample_rate,
            n_fft: 2048,
            hop_length: 512,
            win_length: 2048,
            n_mels: 128,
            ..Self::default()
        }
    }

    /// Upper filter edge actually used.
    pub fn fmax_hz(&self) -> f64 {
        self.fmax.unwrap_or(f64::from(self.sample_rate) / 2.0)
    }

    fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(Error::InvalidArgument(format!("mel config: {what}")));
        if self.sample_rate == 0 {
            return bad("sample_rate must be positive".into());
        }
        if self.n_fft < 2 || self.hop_length == 0 || self.n_mels == 0 {
            return bad(format!(
                "n_fft ({}) must be >= 2, hop_length ({}) and n_mels ({}) positive",
                self.n_fft, self.hop_length, self.n_mels
            ));
        }
        if self.win_length == 0 || self.win_length > self.n_fft {
            return bad(format!(
                "win_length {} must be in 1..={} (n_fft)",
                self.win_length, self.n_fft
            ));
        }
        let fmax = self.fmax_hz();
        if !(self.fmin.is_finite() && fmax.is_finite() && 0.0 <= self.fmin && self.fmin < fmax) {
            return bad(format!(
                "need 0 <= fmin < fmax, got fmin {} fmax {fmax}",
                self.fmin
            ));
        }
        if !(self.power.is_finite() && self.power > 0.0) {
            return bad(format!("power must be positive, got {}", self.power));
        }
        Ok(())
    }
}

/// Slaney-style mel scale (librosa `hz_to_mel(htk=False)`): linear below 1 kHz, logarithmic
/// above.
pub fn hz_to_mel(hz: f64) -> f64 {
    const F_SP: f64 = 200.0 / 3.0;
    const MIN_LOG_HZ: f64 = 1000.0;
    let min_log_mel = MIN_LOG_HZ / F_SP;
    let log_step = 6.4f64.ln() / 27.0;
    if hz >= MIN_LOG_HZ {
        min_log_mel + (hz / MIN_LOG_HZ).ln() / log_step
    } else {
        hz / F_SP
    }
}

/// Inverse of [`hz_to_mel`] (librosa `mel_to_hz(htk=False)`).
pub fn mel_to_hz(mel: f64) -> f64 {
    const F_SP: f64 = 200.0 / 3.0;
    const MIN_LOG_HZ: f64 = 1000.0;
    let min_log_mel = MIN_LOG_HZ / F_SP;
    let log_step = 6.4f64.ln() / 27.0;
    if mel >= min_log_mel {
        MIN_LOG_HZ * (log_step * (mel - min_log_mel)).exp()
    } else {
        F_SP * mel
    }
}

/// Triangular mel filter bank as `librosa.filters.mel(sr, n_fft, n_mels, fmin, fmax,
/// htk=False, norm='slaney')`: `n_mels` rows of `n_fft / 2 + 1` weights (row-major), each
/// triangle scaled by `2 / (upper edge - lower edge)` so every band has unit area in Hz.
pub fn mel_filter_bank(
    sample_rate: u32,
    n_fft: usize,
    n_mels: usize,
    fmin: f64,
    fmax: f64,
) -> Vec<f64> {
    let bins = n_fft / 2 + 1;
    let sr = f64::from(sample_rate);
    let fft_freqs: Vec<f64> = (0..bins).map(|k| k as f64 * sr / n_fft as f64).collect();
    let (mel_lo, mel_hi) = (hz_to_mel(fmin), hz_to_mel(fmax));
    let edges = n_mels + 2;
    // np.linspace: lo + i * step, with the last point exactly hi.
    let mel_edges: Vec<f64> = (0..edges)
        .map(|i| {
            if i == edges - 1 {
                mel_hi
            } else {
                mel_lo + i as f64 * (mel_hi - mel_lo) / (edges - 1) as f64
            }
        })
        .map(mel_to_hz)
        .collect();
    let mut weights = vec![0.0f64; n_mels * bins];
    for m in 0..n_mels {
        let (lower_hz, centre_hz, upper_hz) = (mel_edges[m], mel_edges[m + 1], mel_edges[m + 2]);
        let area_norm = 2.0 / (upper_hz - lower_hz);
        for (k, &f) in fft_freqs.iter().enumerate() {
            let rising = (f - lower_hz) / (centre_hz - lower_hz);
            let falling = (upper_hz - f) / (upper_hz - centre_hz);
            weights[m * bins + k] = rising.min(falling).max(0.0) * area_norm;
        }
    }
    weights
}

/// Periodic Hann window (`scipy.signal.get_window('hann', n, fftbins=True)`,
/// `torch.hann_window(n)`).
pub fn hann_periodic(len: usize) -> Vec<f64> {
    (0..len)
        .map(|n| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * n as f64 / len as f64).cos())
        .collect()
}

/// A reusable mel spectrogram computer: the filter bank, window and FFT plan are built once.
pub struct MelExtractor {
    config: MelConfig,
    filters: Vec<f64>,
    window: Vec<f64>,
    fft: Arc<dyn RealToComplex<f64>>,
}

impl std::fmt::Debug for MelExtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MelExtractor")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl MelExtractor {
    /// Validates `config` and precomputes everything that does not depend on the signal.
    pub fn new(config: MelConfig) -> Result<Self> {
        config.validate()?;
        let filters = mel_filter_bank(
            config.sample_rate,
            config.n_fft,
            config.n_mels,
            config.fmin,
            config.fmax_hz(),
        );
        // librosa centres the win_length window inside the n_fft frame.
        let mut window = vec![0.0; config.n_fft];
        let left = (config.n_fft - config.win_length) / 2;
        window[left..left + config.win_length].copy_from_slice(&hann_periodic(config.win_length));
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(config.n_fft);
        Ok(Self {
            config,
            filters,
            window,
            fft,
        })
    }

    /// The configuration this extractor was built with.
    pub fn config(&self) -> &MelConfig {
        &self.config
    }

    /// Number of frames produced for `len` samples.
    pub fn num_frames(&self, len: usize) -> usize {
        let n_fft = self.config.n_fft;
        let padded = if self.config.center {
            len + 2 * (n_fft / 2)
        } else {
            len
        };
        if padded < n_fft {
            0
        } else {
            1 + (padded - n_fft) / self.config.hop_length
        }
    }

    /// Mel spectrogram (linear, `|X|^power` summed through the filter bank),
    /// `frames x n_mels`, without any log.
    pub fn mel_power(&self, samples: &[f32]) -> Result<FrameMatrix> {
        let values = self.mel_power_f64(samples)?;
        let frames = values.len() / self.config.n_mels;
        FrameMatrix::from_vec(
            frames,
            self.config.n_mels,
            values.into_iter().map(|v| v as f32).collect(),
        )
    }

    /// `ln(max(S, 1e-10))` of [`Self::mel_power`], `frames x n_mels`.
    pub fn log_mel(&self, samples: &[f32]) -> Result<FrameMatrix> {
        let values = self.mel_power_f64(samples)?;
        let frames = values.len() / self.config.n_mels;
        FrameMatrix::from_vec(
            frames,
            self.config.n_mels,
            values
                .into_iter()
                .map(|v| v.max(LOG_FLOOR).ln() as f32)
                .collect(),
        )
    }

    fn mel_power_f64(&self, samples: &[f32]) -> Result<Vec<f64>> {
        let cfg = &self.config;
        if samples.is_empty() {
            return Err(Error::InvalidArgument(
                "mel spectrogram of an empty signal".into(),
            ));
        }
        if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "mel spectrogram input sample {i} is not finite ({})",
                samples[i]
            )));
        }
        let pad = if cfg.center { cfg.n_fft / 2 } else { 0 };
        if cfg.center && cfg.pad_mode == PadMode::Reflect && samples.len() <= pad {
            return Err(Error::InvalidArgument(format!(
                "reflect padding of {pad} samples needs more than {pad} samples, got {}",
                samples.len()
            )));
        }
        let frames = self.num_frames(samples.len());
        if frames == 0 {
            return Err(Error::InvalidArgument(format!(
                "signal of {} samples is shorter than one {}-sample frame",
                samples.len(),
                cfg.n_fft
            )));
        }
        // Sample at padded position p (signal index p - pad), extended per the pad mode.
        let len = samples.len() as isize;
        let sample_at = |p: usize| -> f64 {
            let i = p as isize - pad as isize;
            let i = if (0..len).contains(&i) {
                i
            } else {
                match cfg.pad_mode {
                    PadMode::Zeros => return 0.0,
                    PadMode::Reflect if i < 0 => -i,
                    PadMode::Reflect => 2 * (len - 1) - i,
                }
            };
            f64::from(samples[i as usize])
        };

        let bins = cfg.n_fft / 2 + 1;
        let mut frame = self.fft.make_input_vec();
        let mut spectrum = self.fft.make_output_vec();
        let mut scratch = self.fft.make_scratch_vec();
        let mut power = vec![0.0f64; bins];
        let mut out = vec![0.0f64; frames * cfg.n_mels];
        for t in 0..frames {
            let start = t * cfg.hop_length;
            for (j, (x, w)) in frame.iter_mut().zip(&self.window).enumerate() {
                *x = sample_at(start + j) * w;
            }
            self.fft
                .process_with_scratch(&mut frame, &mut spectrum, &mut scratch)
                .map_err(|e| Error::InvalidArgument(format!("FFT failed: {e}")))?;
            for (p, c) in power.iter_mut().zip(&spectrum) {
                let magnitude_sq = c.re * c.re + c.im * c.im;
                *p = if cfg.power == 2.0 {
                    magnitude_sq
                } else {
                    magnitude_sq.sqrt().powf(cfg.power)
                };
            }
            for (m, value) in out[t * cfg.n_mels..(t + 1) * cfg.n_mels]
                .iter_mut()
                .enumerate()
            {
                let row = &self.filters[m * bins..(m + 1) * bins];
                *value = row.iter().zip(&power).map(|(w, p)| w * p).sum();
            }
        }
        Ok(out)
    }
}

/// Floor applied before every log in this module (librosa's `amin`, Whisper's clamp).
pub const LOG_FLOOR: f64 = 1e-10;

/// Log-mel spectrogram `ln(max(S, 1e-10))`, `frames x n_mels` (see [`MelExtractor`] to reuse
/// the setup across calls).
pub fn log_mel(samples: &[f32], config: &MelConfig) -> Result<FrameMatrix> {
    MelExtractor::new(config.clone())?.log_mel(samples)
}

/// Whisper's 30-second input window in samples (what `whisper.transcribe` pads with).
pub const WHISPER_N_SAMPLES: usize = 480_000;

/// The configuration of Whisper's STFT and filter bank: 16 kHz, n_fft 400, hop 160, 80 mels,
/// periodic Hann window of 400, reflect padding.
pub fn whisper_config() -> MelConfig {
    MelConfig {
        sample_rate: crate::SPEECH_SAMPLE_RATE,
        n_fft: 400,
        hop_length: 160,
        win_length: 400,
        n_mels: 80,
        fmin: 0.0,
        fmax: None,
        center: true,
        pad_mode: PadMode::Reflect,
        power: 2.0,
    }
}

/// Whisper's `log_mel_spectrogram(audio, padding)` on 16 kHz samples: `padding` zeros are
/// appended, the power mel spectrogram of [`whisper_config`] is taken, the last frame dropped
/// (`stft[..., :-1]`), then `log10(max(x, 1e-10))`, clamped to at least `max - 8`, and mapped
/// by `(x + 4) / 4`. Returns `frames x 80` with `frames = (len + padding) / 160`.
pub fn whisper_log_mel(samples_16k: &[f32], padding: usize) -> Result<FrameMatrix> {
    let mut padded = Vec::with_capacity(samples_16k.len() + padding);
    padded.extend_from_slice(samples_16k);
    padded.resize(samples_16k.len() + padding, 0.0);
    let extractor = MelExtractor::new(whisper_config())?;
    let mut values = extractor.mel_power_f64(&padded)?;
    let n_mels = extractor.config.n_mels;
    values.truncate(values.len() - n_mels);
    if values.is_empty() {
        return Err(Error::InvalidArgument(format!(
            "Whisper log-mel needs at least {} samples, got {}",
            extractor.config.hop_length,
            padded.len()
        )));
    }
    for v in &mut values {
        *v = v.max(LOG_FLOOR).log10();
    }
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let frames = values.len() / n_mels;
    FrameMatrix::from_vec(
        frames,
        n_mels,
        values
            .into_iter()
            .map(|v| ((v.max(max - 8.0) + 4.0) / 4.0) as f32)
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mel_scale_round_trips() {
        for hz in [0.0, 100.0, 999.0, 1000.0, 4000.0, 22050.0] {
            assert!((mel_to_hz(hz_to_mel(hz)) - hz).abs() < 1e-9 * hz.max(1.0));
        }
    }

    #[test]
    fn frame_count_follows_centre_padding() {
        let extractor = MelExtractor::new(MelConfig::default()).unwrap();
        assert_eq!(extractor.num_frames(16000), 101);
        assert_eq!(extractor.log_mel(&vec![0.1; 16000]).unwrap().frames(), 101);
    }

    #[test]
    fn rejects_bad_configs_and_inputs() {
        let bad_window = MelConfig {
            win_length: 600,
            ..MelConfig::default()
        };
        assert!(MelExtractor::new(bad_window).is_err());
        let extractor = MelExtractor::new(MelConfig {
            pad_mode: PadMode::Reflect,
            ..MelConfig::default()
        })
        .unwrap();
        assert!(extractor.log_mel(&[]).is_err());
        assert!(extractor.log_mel(&[0.0; 100]).is_err());
        assert!(extractor.log_mel(&[f32::NAN; 1000]).is_err());
    }

    #[test]
    fn silence_hits_the_log_floor() {
        let log = log_mel(&vec![0.0; 1600], &MelConfig::default()).unwrap();
        let floor = LOG_FLOOR.ln() as f32;
        assert!(log.as_slice().iter().all(|&v| v == floor));
    }
}
