//! Features of audio that is still arriving: a [`LiveFeatures`] takes 16 kHz samples in
//! pieces of any size and hands out each feature row once no later audio can change it.
//! The rows, pushed in any pieces and then finished, equal
//! [`SpeechFeatures::extract`](crate::SpeechFeatures::extract) of the whole audio: live
//! and offline are one definition.
//!
//! Two ways to be exact: Whisper's stitched windows computed as each window's audio is
//! complete ([`crate::whisper::stitch::LiveStitch`]), and [`MarginLive`] for backends whose
//! frame `j` depends only on the samples within `margin` frames of `j * hop` (log-mel: the
//! FFT window), recomputed on short segments with that margin of context.

use crate::error::{Error, Result};
use crate::speech::SpeechFeatures;

/// A backend's features over a stream of audio; see the module docs.
pub trait LiveFeatures: Send {
    /// Values per row.
    fn dim(&self) -> usize;
    /// Appends `samples` (16 kHz mono); rows that became final are appended to `rows`
    /// (`dim` values each, in order).
    fn push(&mut self, samples: &[f32], rows: &mut Vec<f32>) -> Result<()>;
    /// Ends the audio: the remaining rows are appended to `rows`. Fails without audio.
    fn finish(&mut self, rows: &mut Vec<f32>) -> Result<()>;
    /// The most rows of audio after a row's own position that the row can wait for.
    fn lookahead_rows(&self) -> usize;
}

/// Rows of context either side that make a segment's log-mel rows the one-pass rows: row
/// `j`'s FFT window reaches `n_fft / 2` samples either side of `j * hop`, plus two rows of
/// slack.
pub fn fft_margin_rows(n_fft: usize, hop: usize) -> usize {
    n_fft / (2 * hop) + 2
}

/// Rejects non-finite samples as the offline extractors do.
pub(crate) fn check_finite(samples: &[f32], offset: usize) -> Result<()> {
    match samples.iter().position(|s| !s.is_finite()) {
        Some(i) => Err(Error::Input(format!(
            "audio sample {} is not finite ({})",
            offset + i,
            samples[i]
        ))),
        None => Ok(()),
    }
}

/// Audio kept from a global sample index on, so old samples can be dropped.
#[derive(Debug, Default)]
pub(crate) struct SampleBuffer {
    samples: Vec<f32>,
    /// Global index of `samples[0]`.
    base: usize,
}

impl SampleBuffer {
    /// Total samples received.
    pub(crate) fn received(&self) -> usize {
        self.base + self.samples.len()
    }

    pub(crate) fn push(&mut self, samples: &[f32]) -> Result<()> {
        check_finite(samples, self.received())?;
        self.samples.extend_from_slice(samples);
        Ok(())
    }

    /// Global samples `start..end` (`end` clipped to what was received).
    pub(crate) fn slice(&self, start: usize, end: usize) -> &[f32] {
        let end = end.min(self.received()) - self.base;
        &self.samples[start - self.base..end]
    }

    /// Drops the samples before global index `keep_from`, once that saves enough to
    /// matter (a copy per second of audio, not per push).
    pub(crate) fn drop_before(&mut self, keep_from: usize) {
        let drop = keep_from.saturating_sub(self.base).min(self.samples.len());
        if drop >= 16_000 {
            self.samples.drain(..drop);
            self.base += drop;
        }
    }
}

/// Live rows of a backend whose frame `j` sits at sample `j * hop` and depends only on the
/// samples within `margin` frames of it; `segment` rows are computed per extraction.
pub struct MarginLive<'b> {
    backend: &'b dyn SpeechFeatures,
    hop: usize,
    margin: usize,
    segment: usize,
    audio: SampleBuffer,
    /// Rows handed out so far.
    done: usize,
    finished: bool,
}

impl<'b> MarginLive<'b> {
    pub fn new(backend: &'b dyn SpeechFeatures, hop: usize, margin: usize, segment: usize) -> Self {
        Self {
            backend,
            hop,
            margin,
            segment: segment.max(1),
            audio: SampleBuffer::default(),
            done: 0,
            finished: false,
        }
    }

    /// Extracts from `margin` rows before `self.done` to `stop_frame` (to the end of what
    /// was received when `None`) and hands out its rows from `self.done` on: `take` of
    /// them (all when `None`).
    fn extract_rows(
        &mut self,
        stop_frame: Option<usize>,
        take: Option<usize>,
        rows: &mut Vec<f32>,
    ) -> Result<()> {
        let first = self.done.saturating_sub(self.margin);
        let end = stop_frame.map_or(self.audio.received(), |f| f * self.hop);
        let local = self
            .backend
            .extract(self.audio.slice(first * self.hop, end))?;
        let dim = self.backend.dim();
        if local.dim() != dim {
            return Err(Error::Input(format!(
                "the backend gave {} values per row, expected {dim}",
                local.dim()
            )));
        }
        let skip = self.done - first;
        let available = local.frames().saturating_sub(skip);
        let count = take.map_or(available, |t| t.min(available));
        if take.is_some_and(|t| count < t) {
            return Err(Error::Input(format!(
                "a segment of {} samples gave {} rows, fewer than the {} needed",
                end - first * self.hop,
                local.frames(),
                skip + take.unwrap_or(0)
            )));
        }
        rows.extend_from_slice(&local.as_slice()[skip * dim..(skip + count) * dim]);
        self.done += count;
        self.audio
            .drop_before(self.done.saturating_sub(self.margin) * self.hop);
        Ok(())
    }
}

impl LiveFeatures for MarginLive<'_> {
    fn dim(&self) -> usize {
        self.backend.dim()
    }

    fn push(&mut self, samples: &[f32], rows: &mut Vec<f32>) -> Result<()> {
        if self.finished {
            return Err(Error::Input("audio pushed after the end".into()));
        }
        self.audio.push(samples)?;
        // Rows done..done+segment are final once the margin after them has arrived.
        while self.audio.received() >= (self.done + self.segment + self.margin) * self.hop {
            let stop = self.done + self.segment + self.margin;
            self.extract_rows(Some(stop), Some(self.segment), rows)?;
        }
        Ok(())
    }

    fn finish(&mut self, rows: &mut Vec<f32>) -> Result<()> {
        if self.finished {
            return Ok(());
        }
        self.finished = true;
        if self.audio.received() == 0 {
            return Err(Error::Input("no audio samples".into()));
        }
        self.extract_rows(None, None, rows)
    }

    fn lookahead_rows(&self) -> usize {
        self.segment + self.margin
    }
}
