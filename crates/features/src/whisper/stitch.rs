//! Long audio in fixed windows: windows of `window_frames` encoder frames start every
//! `window_frames - overlap_frames` frames; inside each overlap the two windows are
//! cross-faded linearly over its middle half, so a frame near a window's edge (where the
//! encoder lacks context) gets no weight and the output has no step at the seam.
//! Working memory is one window at a time; cost is linear in the audio length.
//!
//! With `fit_frames` set, a window that would reach past the audio's end is cut to the
//! frames it covers, rounded up to a multiple of `fit_frames`: a 5 s clip is encoded as
//! 250 frames rather than padded to Whisper's 1,500 (30 s), six times less work, at the
//! price of features that are not those of the padded window (a different definition:
//! features and models must agree on it, which the settings record).

use hava_audio::FrameMatrix;

use super::SAMPLES_PER_FRAME;
use crate::error::{Error, Result};

/// How audio longer than one window is cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StitchConfig {
    /// Encoder frames per window (Whisper: 1500 = 30 s, its whole context).
    pub window_frames: usize,
    /// Frames shared by consecutive windows, at most half a window.
    pub overlap_frames: usize,
    /// 0: every window is `window_frames` long, zero-padded past the audio (Whisper's
    /// own definition). N > 0: a window reaching past the audio is cut to the frames it
    /// covers rounded up to a multiple of N (at most `window_frames`).
    pub fit_frames: usize,
}

impl Default for StitchConfig {
    /// 30-second windows overlapping by 8 s (a 4 s cross-fade, 2 s clear of each edge).
    fn default() -> Self {
        Self {
            window_frames: 1500,
            overlap_frames: 400,
            fit_frames: 0,
        }
    }
}

impl StitchConfig {
    /// Checks the window fits the model's `n_audio_ctx` positions and the overlap is sane.
    pub fn validate(&self, n_audio_ctx: usize) -> Result<()> {
        if self.window_frames == 0 || self.window_frames > n_audio_ctx {
            return Err(Error::Config(format!(
                "window_frames must be in 1..={n_audio_ctx} (the model's context), got {}",
                self.window_frames
            )));
        }
        if self.overlap_frames > self.window_frames / 2 {
            return Err(Error::Config(format!(
                "overlap_frames {} exceeds half the window ({})",
                self.overlap_frames,
                self.window_frames / 2
            )));
        }
        Ok(())
    }

    /// Writes the settings that define these windows into a backend's `settings`. Only
    /// fitted windows say so: feature folders and checkpoints made before the setting
    /// existed keep matching the padded definition.
    pub fn write_settings(&self, settings: &mut serde_json::Value) {
        settings["window_frames"] = self.window_frames.into();
        settings["overlap_frames"] = self.overlap_frames.into();
        if self.fit_frames > 0 {
            settings["fit_frames"] = self.fit_frames.into();
        }
    }

    /// Encoder frames of the window starting at `start` for audio of `frames` frames.
    pub fn window_len(&self, start: usize, frames: usize) -> usize {
        let covered = frames.saturating_sub(start);
        if self.fit_frames == 0 || covered >= self.window_frames {
            self.window_frames
        } else {
            covered
                .max(1)
                .div_ceil(self.fit_frames)
                .saturating_mul(self.fit_frames)
                .min(self.window_frames)
        }
    }

    /// Frames between window starts.
    pub fn hop(&self) -> usize {
        self.window_frames - self.overlap_frames
    }

    /// Start frames of the windows covering `frames` output frames.
    pub fn window_starts(&self, frames: usize) -> Vec<usize> {
        let extra = frames.saturating_sub(self.window_frames);
        let count = 1 + extra.div_ceil(self.hop());
        (0..count).map(|k| k * self.hop()).collect()
    }

    /// Weight of a window starting at `start` for output frame `frame`, given whether a
    /// window precedes and follows it. Weights of all windows sum to 1 at every frame.
    pub fn weight(&self, start: usize, frame: usize, has_previous: bool, has_next: bool) -> f32 {
        let margin = self.overlap_frames / 4;
        // Ramp from 0 to 1 across the middle of the overlap beginning at `overlap_start`.
        let ramp = |overlap_start: usize| -> f32 {
            let (a, b) = (
                overlap_start + margin,
                overlap_start + self.overlap_frames - margin,
            );
            let f = frame as f32 + 0.5;
            if b <= a {
                if f >= a as f32 { 1.0 } else { 0.0 }
            } else {
                ((f - a as f32) / (b - a) as f32).clamp(0.0, 1.0)
            }
        };
        let rise = if has_previous { ramp(start) } else { 1.0 };
        let fall = if has_next {
            1.0 - ramp(start + self.hop())
        } else {
            1.0
        };
        rise * fall
    }
}

/// Output frames for `samples` samples at 16 kHz (every started 20 ms frame counts).
pub fn frames_for_samples(samples: usize) -> usize {
    samples.div_ceil(SAMPLES_PER_FRAME).max(1)
}

/// Runs `encode(start_frame, end_frame)` for every window (it returns at least
/// `min(end_frame, frames) - start_frame` rows of `dim` values, where `end_frame -
/// start_frame` is the window's length, [`StitchConfig::window_len`]) and blends the
/// results.
pub fn stitch_windows(
    samples: usize,
    dim: usize,
    config: &StitchConfig,
    mut encode: impl FnMut(usize, usize) -> Result<FrameMatrix>,
) -> Result<FrameMatrix> {
    let frames = frames_for_samples(samples);
    let starts = config.window_starts(frames);
    let mut out = FrameMatrix::zeros(frames, dim);
    for (k, &start) in starts.iter().enumerate() {
        let end = start + config.window_len(start, frames);
        let states = encode(start, end)?;
        let needed = end.min(frames) - start;
        if states.dim() != dim || states.frames() < needed {
            return Err(Error::Input(format!(
                "window at frame {start} gave {:?}, expected at least {needed} x {dim}",
                states.shape(),
            )));
        }
        let (has_previous, has_next) = (k > 0, k + 1 < starts.len());
        for frame in start..end.min(frames) {
            let w = config.weight(start, frame, has_previous, has_next);
            if w == 0.0 {
                continue;
            }
            let src = states.row(frame - start);
            for (o, s) in out.row_mut(frame).iter_mut().zip(src) {
                *o += w * s;
            }
        }
    }
    Ok(out)
}

/// One window's states from its samples and length (`WindowEncoder::encode_window`).
type EncodeWindow<'e> = dyn Fn(&[f32], usize) -> Result<FrameMatrix> + Send + Sync + 'e;

/// Whisper's stitched windows over audio that is still arriving: a window is encoded once
/// its audio is complete, and a row is handed out once every window that weighs on it
/// has been (at most two windows cover a row, the overlap being at most half a window).
/// Rows equal [`stitch_windows`] of the whole audio: the same windows, the same weights,
/// added in the same order.
pub struct LiveStitch<'e> {
    encode: Box<EncodeWindow<'e>>,
    config: StitchConfig,
    dim: usize,
    audio: crate::live::SampleBuffer,
    /// Windows encoded so far (all full length).
    windows: usize,
    /// Sums of the weighted states for rows `emitted..`, `dim` values per row.
    pending: Vec<f32>,
    emitted: usize,
    /// The last encoded window: its start, its states and the first row of its tail not
    /// yet added (the tail's weights depend on whether another window follows).
    last: Option<(usize, FrameMatrix, usize)>,
    finished: bool,
}

impl<'e> LiveStitch<'e> {
    /// `encode(samples, window_frames)`: one window's states, as
    /// [`crate::whisper::WindowEncoder::encode_window`].
    pub fn new(
        config: StitchConfig,
        dim: usize,
        encode: impl Fn(&[f32], usize) -> Result<FrameMatrix> + Send + Sync + 'e,
    ) -> Self {
        Self {
            encode: Box::new(encode),
            config,
            dim,
            audio: crate::live::SampleBuffer::default(),
            windows: 0,
            pending: Vec::new(),
            emitted: 0,
            last: None,
            finished: false,
        }
    }

    /// The first row at or after `start` (a window's start) that the window beginning there
    /// gives weight to when it follows another: rows before it are final once the window
    /// before has been added.
    fn first_weighted(&self, start: usize) -> usize {
        let mut f = start;
        while f < start + self.config.overlap_frames
            && self.config.weight(start, f, true, true) == 0.0
        {
            f += 1;
        }
        f
    }

    /// Adds `states` (window starting at `start`) for rows `rows`, with its neighbours as
    /// given; rows outside the pending range are skipped by the caller.
    fn add(
        &mut self,
        start: usize,
        states: &FrameMatrix,
        rows: std::ops::Range<usize>,
        has_next: bool,
    ) {
        let has_previous = start > 0;
        let dim = self.dim;
        let need = (rows.end - self.emitted) * dim;
        if self.pending.len() < need {
            self.pending.resize(need, 0.0);
        }
        for frame in rows {
            let w = self.config.weight(start, frame, has_previous, has_next);
            if w == 0.0 {
                continue;
            }
            let at = (frame - self.emitted) * dim;
            for (o, s) in self.pending[at..at + dim]
                .iter_mut()
                .zip(states.row(frame - start))
            {
                *o += w * s;
            }
        }
    }

    /// Moves pending rows `emitted..upto` to `out`.
    fn emit(&mut self, upto: usize, out: &mut Vec<f32>) {
        if upto <= self.emitted {
            return;
        }
        let n = (upto - self.emitted) * self.dim;
        if self.pending.len() < n {
            self.pending.resize(n, 0.0);
        }
        out.extend(self.pending.drain(..n));
        self.emitted = upto;
    }

    fn encode_window(&self, start: usize, len: usize) -> Result<FrameMatrix> {
        let samples = self
            .audio
            .slice(start * SAMPLES_PER_FRAME, (start + len) * SAMPLES_PER_FRAME);
        let states = (self.encode)(samples, len)?;
        let needed = len.min(frames_for_samples(self.audio.received()).saturating_sub(start));
        if states.dim() != self.dim || states.frames() < needed {
            return Err(Error::Input(format!(
                "window at frame {start} gave {:?}, expected at least {needed} x {}",
                states.shape(),
                self.dim
            )));
        }
        Ok(states)
    }

    /// Adds the rest of the held window's tail.
    fn add_last_tail(&mut self, has_next: bool, frames: usize) {
        if let Some((start, states, from)) = self.last.take() {
            let end = (start + self.config.window_frames).min(frames);
            self.add(start, &states, from.min(end)..end, has_next);
        }
    }
}

impl crate::live::LiveFeatures for LiveStitch<'_> {
    fn dim(&self) -> usize {
        self.dim
    }

    fn push(&mut self, samples: &[f32], rows: &mut Vec<f32>) -> Result<()> {
        if self.finished {
            return Err(Error::Input("audio pushed after the end".into()));
        }
        self.audio.push(samples)?;
        let (window, hop) = (self.config.window_frames, self.config.hop());
        loop {
            let start = self.windows * hop;
            if self.audio.received() < (start + window) * SAMPLES_PER_FRAME {
                break;
            }
            // A window whose audio is complete is full length offline too (only one that
            // reaches past the end is fitted), and another window follows the one before.
            let states = self.encode_window(start, window)?;
            self.add_last_tail(true, usize::MAX);
            let next = start + hop;
            // Rows before the next window's first weighted row are final now: their
            // weights do not depend on whether that window exists.
            let final_rows = self.first_weighted(next);
            self.add(start, &states, start..final_rows, true);
            self.last = Some((start, states, final_rows));
            self.windows += 1;
            self.emit(final_rows, rows);
            self.audio.drop_before(next * SAMPLES_PER_FRAME);
        }
        Ok(())
    }

    fn finish(&mut self, rows: &mut Vec<f32>) -> Result<()> {
        if self.finished {
            return Ok(());
        }
        self.finished = true;
        let received = self.audio.received();
        if received == 0 {
            return Err(Error::Input("no audio samples".into()));
        }
        let frames = frames_for_samples(received);
        let starts = self.config.window_starts(frames);
        self.add_last_tail(self.windows < starts.len(), frames);
        for (k, &start) in starts.iter().enumerate().skip(self.windows) {
            let len = self.config.window_len(start, frames);
            let states = self.encode_window(start, len)?;
            self.add(
                start,
                &states,
                start..(start + len).min(frames),
                k + 1 < starts.len(),
            );
        }
        self.windows = starts.len();
        self.emit(frames, rows);
        Ok(())
    }

    fn lookahead_rows(&self) -> usize {
        // The first window's rows wait for the whole window.
        self.config.window_frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_partition_unity_and_windows_cover_everything() {
        for config in [
            StitchConfig::default(),
            StitchConfig {
                window_frames: 10,
                overlap_frames: 4,
                fit_frames: 0,
            },
            StitchConfig {
                window_frames: 9,
                overlap_frames: 0,
                fit_frames: 0,
            },
            StitchConfig {
                window_frames: 8,
                overlap_frames: 3,
                fit_frames: 3,
            },
        ] {
            for frames in [
                1,
                5,
                config.window_frames,
                config.window_frames + 1,
                4 * config.window_frames + 3,
            ] {
                let starts = config.window_starts(frames);
                assert!(starts.last().unwrap() + config.window_frames >= frames);
                for f in 0..frames {
                    let total: f32 = starts
                        .iter()
                        .enumerate()
                        .filter(|(_, s)| (**s..**s + config.window_frames).contains(&f))
                        .map(|(k, &s)| config.weight(s, f, k > 0, k + 1 < starts.len()))
                        .sum();
                    assert!(
                        (total - 1.0).abs() < 1e-6,
                        "{config:?} frames {frames} frame {f}: {total}"
                    );
                }
            }
        }
    }

    #[test]
    fn edge_frames_of_an_overlap_take_one_window_only() {
        let config = StitchConfig {
            window_frames: 100,
            overlap_frames: 40,
            fit_frames: 0,
        };
        // Second window starts at 60; its first 10 frames (margin) get no weight.
        assert_eq!(config.weight(60, 60, true, false), 0.0);
        assert_eq!(config.weight(60, 69, true, false), 0.0);
        assert!(config.weight(60, 75, true, false) > 0.0);
        assert_eq!(config.weight(0, 95, false, true), 0.0);
    }

    #[test]
    fn stitching_identical_windows_reproduces_the_signal() {
        // When every window sees the same per-frame values, the blend must return them.
        let config = StitchConfig {
            window_frames: 10,
            overlap_frames: 4,
            fit_frames: 0,
        };
        let truth = |f: usize| (f as f32 * 0.3).sin();
        let out = stitch_windows(37 * SAMPLES_PER_FRAME, 1, &config, |s, e| {
            Ok(FrameMatrix::from_vec(e - s, 1, (s..e).map(truth).collect()).unwrap())
        })
        .unwrap();
        assert_eq!(out.frames(), 37);
        for f in 0..37 {
            assert!((out.get(f, 0) - truth(f)).abs() < 1e-6);
        }
    }

    #[test]
    fn fitted_windows_end_at_the_audio_rounded_up_and_still_blend_to_the_signal() {
        let config = StitchConfig {
            window_frames: 10,
            overlap_frames: 4,
            fit_frames: 4,
        };
        // Short audio: one window of the audio's frames rounded up to 4.
        assert_eq!(config.window_len(0, 5), 8);
        assert_eq!(config.window_len(0, 8), 8);
        assert_eq!(config.window_len(0, 9), 10);
        assert_eq!(config.window_len(0, 1), 4);
        // Long audio: full windows, the last one cut (frames 18..23 need 5 -> 8).
        assert_eq!(config.window_starts(23), vec![0, 6, 12, 18]);
        assert_eq!(config.window_len(12, 23), 10);
        assert_eq!(config.window_len(18, 23), 8);
        let unfitted = StitchConfig {
            fit_frames: 0,
            ..config
        };
        assert_eq!(unfitted.window_len(18, 23), 10);

        let truth = |f: usize| (f as f32 * 0.3).cos();
        let mut lengths = Vec::new();
        let out = stitch_windows(23 * SAMPLES_PER_FRAME, 1, &config, |s, e| {
            lengths.push(e - s);
            Ok(FrameMatrix::from_vec(e - s, 1, (s..e).map(truth).collect()).unwrap())
        })
        .unwrap();
        assert_eq!(lengths, vec![10, 10, 10, 8]);
        for f in 0..23 {
            assert!((out.get(f, 0) - truth(f)).abs() < 1e-6, "frame {f}");
        }
    }
}
