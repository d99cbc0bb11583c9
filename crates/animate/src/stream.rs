//! Speech features computed segment by segment, so memory does not grow with the audio's
//! length, and resampled at arbitrary times exactly as a single pass would.
//!
//! A backend whose frames sit on a whole number of samples (log-mel: `hop_length`;
//! Whisper: 320) is run on segments of the audio, each widened by a context margin on both
//! sides; only frames at least a margin away from a cut are used. For log-mel the margin
//! covers the FFT window (`n_fft / 2`), so every used frame is the one-pass frame (the
//! whole pipeline agrees with one pass to within 1e-6 in the tests). For Whisper (whose attention spans its 30 s window) one segment is one encoder
//! window and the 2 s margin keeps used frames clear of the window edges, as Whisper's own
//! stitching does. Precomputed features (a file per sequence) are read whole.
//!
//! Interpolation follows `hava_audio::align::interpolate_features` (`np.interp`: frame `k`
//! at time `k / fps`, held beyond the last frame) operation for operation, so that with
//! aligned rates the result equals hava-features' `mesh_windows` of the whole clip.

use std::ops::Range;
use std::path::Path;

use hava_audio::FrameMatrix;
use hava_audio::SPEECH_SAMPLE_RATE;
use hava_features::SpeechFeatures;

use crate::error::{AnimateError, Result};

enum Mode {
    /// All frames of the clip, computed (or read) at once.
    Whole,
    /// Segments of `segment` frames plus `margin` frames of context each side; a frame is
    /// `hop` samples.
    Chunked {
        hop: usize,
        margin: usize,
        segment: usize,
    },
}

struct Segment {
    /// Global index of local row 0.
    first: usize,
    /// Global frames that equal the one-pass frames.
    trusted: Range<usize>,
    rows: FrameMatrix,
}

/// Feature frames of one clip from one backend, on demand.
pub struct FeatureStream<'a> {
    backend: &'a dyn SpeechFeatures,
    samples: &'a [f32],
    audio_path: &'a Path,
    fps: f64,
    mode: Mode,
    segment: Option<Segment>,
    /// Frames of the whole clip, once known (when a segment reaches the end).
    total: Option<usize>,
    peak_bytes: usize,
    segments_computed: usize,
}

/// How a stream is cut; see [`FeatureStream::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPlan {
    /// Audio seconds per segment (before margins).
    pub segment_s: f64,
    /// Context each side in seconds; `None`: the backend's own (see the module docs).
    pub context_s: Option<f64>,
}

impl<'a> FeatureStream<'a> {
    /// A stream over `samples` (16 kHz mono). Precomputed backends read the sequence named
    /// after the audio file's stem.
    pub fn new(
        backend: &'a dyn SpeechFeatures,
        samples: &'a [f32],
        audio_path: &'a Path,
        plan: SegmentPlan,
    ) -> Result<Self> {
        let fps = backend.fps();
        let settings = backend.settings();
        let hop_f = f64::from(SPEECH_SAMPLE_RATE) / fps;
        let hop = hop_f.round() as usize;
        let computing = !matches!(backend.backend(), "precomputed" | "deepspeech");
        let on_sample_grid = hop > 0 && (hop as f64 - hop_f).abs() < 1e-9;
        let mut stream = Self {
            backend,
            samples,
            audio_path,
            fps,
            mode: Mode::Whole,
            segment: None,
            total: None,
            peak_bytes: 0,
            segments_computed: 0,
        };
        if computing && on_sample_grid {
            let setting = |key: &str| settings.get(key).and_then(serde_json::Value::as_u64);
            let margin = match (plan.context_s, backend.backend()) {
                (Some(s), _) => (s * fps).ceil() as usize,
                // Frame k's FFT window reaches n_fft / 2 samples either side of k * hop.
                (None, "log-mel") => setting("n_fft").unwrap_or(512) as usize / (2 * hop) + 2,
                (None, _) => (2.0 * fps).ceil() as usize,
            };
            let mut segment = ((plan.segment_s * fps).ceil() as usize).max(1);
            if backend.backend() == "whisper-base"
                && let Some(window) = setting("window_frames")
            {
                // One segment with its margins is one encoder window (no inner stitching).
                segment = segment.min((window as usize).saturating_sub(2 * margin).max(1));
            }
            stream.mode = Mode::Chunked {
                hop,
                margin,
                segment,
            };
        } else {
            let rows = stream.extract_whole()?;
            stream.total = Some(rows.frames());
            stream.peak_bytes = rows.as_slice().len() * 4;
            stream.segment = Some(Segment {
                first: 0,
                trusted: 0..rows.frames(),
                rows,
            });
        }
        Ok(stream)
    }

    fn fail(&self, message: String) -> AnimateError {
        AnimateError::Features {
            audio: self.audio_path.to_path_buf(),
            backend: self.backend.backend().to_string(),
            message,
        }
    }

    fn extract_whole(&self) -> Result<FrameMatrix> {
        let name = crate::options::speech_stem(self.audio_path);
        let samples = self.samples;
        let mut audio = || Ok(samples.to_vec());
        let rows = self
            .backend
            .sequence(&name, &mut audio)
            .map_err(|e| self.fail(e.to_string()))?;
        self.check(&rows)?;
        if rows.frames() == 0 {
            return Err(self.fail("the backend returned no feature frames".into()));
        }
        Ok(rows)
    }

    fn check(&self, rows: &FrameMatrix) -> Result<()> {
        if rows.dim() != self.backend.dim() {
            return Err(self.fail(format!(
                "{} values per frame, the model expects {}",
                rows.dim(),
                self.backend.dim()
            )));
        }
        if let Some(i) = rows.as_slice().iter().position(|v| !v.is_finite()) {
            return Err(self.fail(format!(
                "feature frame {} is not finite",
                i / rows.dim().max(1)
            )));
        }
        Ok(())
    }

    pub fn dim(&self) -> usize {
        self.backend.dim()
    }

    /// Largest number of bytes the stream's rows have held at once.
    pub fn peak_bytes(&self) -> usize {
        self.peak_bytes
    }

    pub fn segments_computed(&self) -> usize {
        self.segments_computed
    }

    /// Makes global frames `needed` (clipped to the clip's frames) available.
    fn ensure(&mut self, needed: Range<usize>) -> Result<()> {
        let end = match self.total {
            Some(total) => needed.end.min(total),
            None => needed.end,
        };
        let start = needed.start.min(end.saturating_sub(1));
        if let Some(seg) = &self.segment
            && seg.trusted.start <= start
            && end <= seg.trusted.end
        {
            return Ok(());
        }
        let Mode::Chunked {
            hop,
            margin,
            segment,
        } = self.mode
        else {
            return Err(self.fail(format!(
                "frames {start}..{end} requested beyond the {} available",
                self.total.unwrap_or(0)
            )));
        };
        let n = self.samples.len();
        let first = start.saturating_sub(margin);
        let stop_frame = end.max(start + segment) + margin;
        let (s0, s1) = (first * hop, (stop_frame * hop).min(n));
        let rows = self
            .backend
            .extract(&self.samples[s0..s1])
            .map_err(|e| self.fail(e.to_string()))?;
        self.check(&rows)?;
        self.segments_computed += 1;
        self.peak_bytes = self.peak_bytes.max(rows.as_slice().len() * 4);
        let local = rows.frames();
        let terminal = s1 == n;
        if terminal {
            self.total = Some(first + local);
        }
        let trusted = (if s0 == 0 { 0 } else { first + margin })..(if terminal {
            first + local
        } else {
            (first + local).saturating_sub(margin)
        });
        let end = self.total.map_or(end, |t| end.min(t));
        if !(trusted.start <= start && end <= trusted.end) {
            return Err(self.fail(format!(
                "segment of samples {s0}..{s1} gave {local} frames, not covering frames {start}..{end}"
            )));
        }
        self.segment = Some(Segment {
            first,
            trusted,
            rows,
        });
        Ok(())
    }

    /// Prepares the frames needed to sample times `t0..=t1` (seconds).
    pub fn prepare(&mut self, t0: f64, t1: f64) -> Result<()> {
        let lo = (t0.max(0.0) * self.fps).floor() as usize;
        let hi = (t1.max(0.0) * self.fps).floor() as usize + 2;
        self.ensure(lo.saturating_sub(1)..hi)
    }

    /// The features at time `t` seconds (linear interpolation between frames, as
    /// `np.interp`), into `out` (`dim` values). Call [`FeatureStream::prepare`] first.
    pub fn sample(&mut self, t: f64, out: &mut [f32]) -> Result<()> {
        let r = self.fps;
        let mut left = ((t * r).floor().max(0.0)) as usize;
        // Make sure left and left + 1 are loaded (a no-op when prepared).
        self.ensure(left.saturating_sub(1)..left + 2)?;
        let seg = self.segment.as_ref().expect("ensure leaves a segment");
        let row = |g: usize| seg.rows.row(g - seg.first);
        if t <= 0.0 {
            out.copy_from_slice(row(0));
            return Ok(());
        }
        if let Some(total) = self.total
            && t >= (total - 1) as f64 / r
        {
            out.copy_from_slice(row(total - 1));
            return Ok(());
        }
        // The same comparisons as the one-pass interpolation, so the same bracket.
        while (left + 1) as f64 / r <= t {
            left += 1;
        }
        while left > 0 && left as f64 / r > t {
            left -= 1;
        }
        if left + 1 >= seg.trusted.end || left < seg.trusted.start {
            return Err(self.fail(format!("time {t} s outside the prepared frames")));
        }
        let (t0, t1) = (left as f64 / r, (left + 1) as f64 / r);
        let (a, b) = (row(left), row(left + 1));
        for ((o, &fa), &fb) in out.iter_mut().zip(a).zip(b) {
            let (fa, fb) = (f64::from(fa), f64::from(fb));
            *o = ((fb - fa) / (t1 - t0) * (t - t0) + fa) as f32;
        }
        Ok(())
    }
}

/// The mesh-frame timeline: `frames` frames at `fps` over `samples` samples at 16 kHz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timeline {
    pub fps: f64,
    pub frames: usize,
}

impl Timeline {
    /// `floor(duration * fps)` frames, at least 1.
    pub fn new(samples: usize, fps: f64) -> Self {
        let frames =
            ((samples as f64 * fps / f64::from(SPEECH_SAMPLE_RATE)).floor() as usize).max(1);
        Self { fps, frames }
    }
}

/// Stage-1 input windows for output frames `range`: frame `i` (at `i / out.fps`) gets
/// `window` rows at model-rate positions `c + k - window / 2` around `c = i * model.fps /
/// out.fps`; rows outside `0..=model.frames - 1` are zero (VOCA's zero padding). Writes
/// `range.len() * window * dim` values into `buffer` (resized).
pub fn stage1_windows(
    stream: &mut FeatureStream,
    range: Range<usize>,
    out: Timeline,
    model: Timeline,
    window: usize,
    buffer: &mut Vec<f32>,
) -> Result<()> {
    let dim = stream.dim();
    let half = (window / 2) as f64;
    let centre = |i: usize| i as f64 * model.fps / out.fps;
    let last = (model.frames - 1) as f64;
    buffer.clear();
    buffer.resize(range.len() * window * dim, 0.0);
    if range.is_empty() {
        return Ok(());
    }
    let lo = (centre(range.start) - half).clamp(0.0, last);
    let hi = (centre(range.end - 1) + half).clamp(0.0, last);
    stream.prepare(lo / model.fps, hi / model.fps)?;
    for (slot, i) in range.enumerate() {
        let c = centre(i);
        for k in 0..window {
            let p = c + k as f64 - half;
            if p < 0.0 || p > last {
                continue;
            }
            let at = (slot * window + k) * dim;
            stream.sample(p / model.fps, &mut buffer[at..at + dim])?;
        }
    }
    Ok(())
}

/// One feature row per model frame `range` (frame `j` at `j / model.fps`), the PsM input.
pub fn frame_rows(
    stream: &mut FeatureStream,
    range: Range<usize>,
    model: Timeline,
    buffer: &mut Vec<f32>,
) -> Result<()> {
    let dim = stream.dim();
    buffer.clear();
    buffer.resize(range.len() * dim, 0.0);
    if range.is_empty() {
        return Ok(());
    }
    stream.prepare(
        range.start as f64 / model.fps,
        (range.end - 1) as f64 / model.fps,
    )?;
    for (slot, j) in range.enumerate() {
        stream.sample(
            j as f64 / model.fps,
            &mut buffer[slot * dim..(slot + 1) * dim],
        )?;
    }
    Ok(())
}
