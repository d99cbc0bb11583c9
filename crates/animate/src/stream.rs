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
use std::path::{Path, PathBuf};

use hava_audio::FrameMatrix;
use hava_audio::SPEECH_SAMPLE_RATE;
use hava_audio::align::WindowPlacement;
use hava_features::{LiveFeatures, SpeechFeatures};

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
                (None, "log-mel") => hava_features::live::fft_margin_rows(
                    setting("n_fft").unwrap_or(512) as usize,
                    hop,
                ),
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
        self.ensure(rows_for(self.fps, t0, t1))
    }

    /// The features at time `t` seconds (linear interpolation between frames, as
    /// `np.interp`), into `out` (`dim` values). Call [`FeatureStream::prepare`] first.
    pub fn sample(&mut self, t: f64, out: &mut [f32]) -> Result<()> {
        let left = ((t * self.fps).floor().max(0.0)) as usize;
        // Make sure left and left + 1 are loaded (a no-op when prepared).
        self.ensure(left.saturating_sub(1)..left + 2)?;
        let seg = self.segment.as_ref().expect("ensure leaves a segment");
        let row = |g: usize| seg.rows.row(g - seg.first);
        if !interpolate(self.fps, self.total, seg.trusted.clone(), row, t, out) {
            return Err(self.fail(format!("time {t} s outside the prepared frames")));
        }
        Ok(())
    }
}

impl FeatureSource for FeatureStream<'_> {
    fn dim(&self) -> usize {
        FeatureStream::dim(self)
    }
    fn prepare(&mut self, t0: f64, t1: f64) -> Result<()> {
        FeatureStream::prepare(self, t0, t1)
    }
    fn sample(&mut self, t: f64, out: &mut [f32]) -> Result<()> {
        FeatureStream::sample(self, t, out)
    }
}

/// Feature rows sampled at any time: a whole clip's ([`FeatureStream`]) or a live
/// session's ([`LiveRows`]); the stage-1 windows and the pose input are cut from either.
pub trait FeatureSource {
    fn dim(&self) -> usize;
    /// Makes the rows needed to sample times `t0..=t1` (seconds) available.
    fn prepare(&mut self, t0: f64, t1: f64) -> Result<()>;
    /// The features at time `t` (after `prepare`), into `out`.
    fn sample(&mut self, t: f64, out: &mut [f32]) -> Result<()>;
}

/// The rows `sample` needs for times `t0..=t1`: `lo..hi` (the row before the first
/// bracket to the row after the last).
fn rows_for(fps: f64, t0: f64, t1: f64) -> std::ops::Range<usize> {
    let lo = (t0.max(0.0) * fps).floor() as usize;
    let hi = (t1.max(0.0) * fps).floor() as usize + 2;
    lo.saturating_sub(1)..hi
}

/// `np.interp` of rows at `fps` (row `k` at `k / fps`, the first and, once `total` is
/// known, the last held beyond the ends) at time `t`, into `out`; `row(g)` gives global row
/// `g` for `g` in `available`. False when the rows needed are not available.
fn interpolate<'r>(
    fps: f64,
    total: Option<usize>,
    available: Range<usize>,
    row: impl Fn(usize) -> &'r [f32],
    t: f64,
    out: &mut [f32],
) -> bool {
    let r = fps;
    if t <= 0.0 {
        if available.start > 0 || available.is_empty() {
            return false;
        }
        out.copy_from_slice(row(0));
        return true;
    }
    if let Some(total) = total
        && t >= (total - 1) as f64 / r
    {
        if !available.contains(&(total - 1)) {
            return false;
        }
        out.copy_from_slice(row(total - 1));
        return true;
    }
    let mut left = ((t * r).floor().max(0.0)) as usize;
    // The same comparisons as the one-pass interpolation, so the same bracket.
    while (left + 1) as f64 / r <= t {
        left += 1;
    }
    while left > 0 && left as f64 / r > t {
        left -= 1;
    }
    if left + 1 >= available.end || left < available.start {
        return false;
    }
    let (t0, t1) = (left as f64 / r, (left + 1) as f64 / r);
    let (a, b) = (row(left), row(left + 1));
    for ((o, &fa), &fb) in out.iter_mut().zip(a).zip(b) {
        let (fa, fb) = (f64::from(fa), f64::from(fb));
        *o = ((fb - fa) / (t1 - t0) * (t - t0) + fa) as f32;
    }
    true
}

/// A live session's feature rows: each final row as the backend's [`LiveFeatures`] hands it
/// out, the oldest dropped once no frame can need them.
pub struct LiveRows<'a> {
    live: Box<dyn LiveFeatures + 'a>,
    backend: String,
    /// Names the session in errors.
    label: PathBuf,
    dim: usize,
    fps: f64,
    rows: Vec<f32>,
    /// Global index of the first row held.
    first: usize,
    /// Rows in all, once the audio has ended.
    total: Option<usize>,
}

impl<'a> LiveRows<'a> {
    /// Rows of `backend` for a session named `label` in errors; fails for a backend that
    /// cannot run live.
    pub fn new(backend: &'a dyn SpeechFeatures, label: &Path) -> Result<Self> {
        let fail = |message: String| AnimateError::Features {
            audio: label.to_path_buf(),
            backend: backend.backend().to_string(),
            message,
        };
        let live = backend
            .live()
            .map_err(|e| fail(e.to_string()))?
            .ok_or_else(|| fail("this backend cannot run on live audio".into()))?;
        Ok(Self {
            dim: live.dim(),
            live,
            backend: backend.backend().to_string(),
            label: label.to_path_buf(),
            fps: backend.fps(),
            rows: Vec::new(),
            first: 0,
            total: None,
        })
    }

    fn fail(&self, message: String) -> AnimateError {
        AnimateError::Features {
            audio: self.label.clone(),
            backend: self.backend.clone(),
            message,
        }
    }

    fn checked(&mut self, result: hava_features::Result<()>, before: usize) -> Result<()> {
        result.map_err(|e| self.fail(e.to_string()))?;
        if let Some(i) = self.rows[before..].iter().position(|v| !v.is_finite()) {
            let row = self.first + (before + i) / self.dim.max(1);
            return Err(self.fail(format!("feature frame {row} is not finite")));
        }
        Ok(())
    }

    pub fn push(&mut self, samples: &[f32]) -> Result<()> {
        let before = self.rows.len();
        let result = self.live.push(samples, &mut self.rows);
        self.checked(result, before)
    }

    /// Ends the audio: every remaining row is final.
    pub fn finish(&mut self) -> Result<()> {
        let before = self.rows.len();
        let result = self.live.finish(&mut self.rows);
        self.checked(result, before)?;
        self.total = Some(self.final_rows());
        Ok(())
    }

    /// Rows final so far (global count).
    pub fn final_rows(&self) -> usize {
        self.first + self.rows.len() / self.dim.max(1)
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Whether sampling times `t0..=t1` needs only final rows.
    pub fn covers(&self, t0: f64, t1: f64) -> bool {
        let need = rows_for(self.fps, t0, t1);
        match self.total {
            Some(_) => true,
            None => need.end <= self.final_rows(),
        }
    }

    /// Forgets the rows before time `t` (no later frame samples before it).
    pub fn drop_before(&mut self, t: f64) {
        let keep = rows_for(self.fps, t, t).start.min(self.final_rows());
        if keep > self.first + 256 {
            self.rows.drain(..(keep - self.first) * self.dim);
            self.first = keep;
        }
    }

    /// The worst-case seconds of audio a row waits for after its own time.
    pub fn lookahead_s(&self) -> f64 {
        self.live.lookahead_rows() as f64 / self.fps
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.rows.capacity() * 4
    }
}

impl FeatureSource for LiveRows<'_> {
    fn dim(&self) -> usize {
        self.dim
    }
    fn prepare(&mut self, t0: f64, t1: f64) -> Result<()> {
        if !self.covers(t0, t1) {
            return Err(self.fail(format!(
                "times {t0}..{t1} s need feature rows that are not final yet"
            )));
        }
        Ok(())
    }
    fn sample(&mut self, t: f64, out: &mut [f32]) -> Result<()> {
        let available = self.first..self.final_rows();
        let (first, dim) = (self.first, self.dim);
        let rows = &self.rows;
        let row = |g: usize| &rows[(g - first) * dim..(g - first + 1) * dim];
        if !interpolate(self.fps, self.total, available, row, t, out) {
            return Err(self.fail(format!("time {t} s outside the final feature rows")));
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
/// `window` rows at model-rate positions `c + k - back` around `c = i * model.fps / out.fps`
/// (`placement`: `back = window / 2` when centred); rows outside `0..=model.frames - 1` are
/// zero (VOCA's zero padding). Writes `range.len() * window * dim` values into `buffer`
/// (resized).
pub fn stage1_windows(
    stream: &mut dyn FeatureSource,
    range: Range<usize>,
    out: Timeline,
    model: Timeline,
    placement: WindowPlacement,
    buffer: &mut Vec<f32>,
) -> Result<()> {
    let dim = stream.dim();
    let WindowPlacement { window, back } = placement;
    let (back, ahead) = (back as f64, placement.ahead() as f64);
    let centre = |i: usize| i as f64 * model.fps / out.fps;
    let last = (model.frames - 1) as f64;
    buffer.clear();
    buffer.resize(range.len() * window * dim, 0.0);
    if range.is_empty() {
        return Ok(());
    }
    let lo = (centre(range.start) - back).clamp(0.0, last);
    let hi = (centre(range.end - 1) + ahead).clamp(0.0, last);
    stream.prepare(lo / model.fps, hi / model.fps)?;
    for (slot, i) in range.enumerate() {
        let c = centre(i);
        for k in 0..window {
            let p = c + k as f64 - back;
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
    stream: &mut dyn FeatureSource,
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
