//! What a run did: [`AnimateReport`], whose `Display` is the summary `hava animate` prints.

use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

use hava_pose::PoseStats;

use crate::options::{Format, Stage1Path};

/// One written output.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    pub format: Format,
    /// The file or folder, at its final place.
    pub path: PathBuf,
    pub note: String,
}

impl Output {
    pub(crate) fn new(format: Format, path: PathBuf, note: &str) -> Self {
        Self {
            format,
            path,
            note: note.to_string(),
        }
    }
}

/// The head pose that was applied.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSummary {
    /// `auto (PsM)`, `none (still head)` or `file ... at F fps`.
    pub source: String,
    /// Statistics of the applied track (after scale and smoothing); `None` without pose.
    pub stats: Option<PoseStats>,
    /// Where the pivot and weights came from.
    pub rig: Option<String>,
    pub pivot: Option<[f32; 3]>,
    /// Every vertex follows the head rigidly (no per-vertex weights).
    pub rigid: bool,
}

/// Wall-clock time per step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    pub decode: Duration,
    /// PsM (including its log-mel) and the pose track's processing.
    pub pose: Duration,
    /// Stage-1 network time (and building it).
    pub stage1: Duration,
    /// Stage-1 speech features and their windows.
    pub features_and_windows: Duration,
    /// Head pose application, vertices.npy and the preview video, chunk by chunk.
    pub streamed_writes: Duration,
    /// OBJ, PLY, GLB and pose.npy from the streamed face motion.
    pub exports: Duration,
    pub total: Duration,
}

/// The outcome of [`crate::run`].
#[derive(Debug, Clone, PartialEq)]
pub struct AnimateReport {
    pub speech: PathBuf,
    pub template: PathBuf,
    pub model: PathBuf,
    pub pose_model: Option<PathBuf>,
    pub audio_seconds: f64,
    /// Output frames.
    pub frames: usize,
    pub fps: f64,
    /// Rate the networks ran at.
    pub model_fps: f64,
    /// Vertices of the mesh the outputs show.
    pub vertices: usize,
    /// The character shown when it is not the template itself (the ICT head).
    pub head: Option<String>,
    pub stage1: Stage1Path,
    pub pose: PoseSummary,
    pub outputs: Vec<Output>,
    pub warnings: Vec<String>,
    pub timings: Timings,
    /// Chunks of frames processed.
    pub chunks: usize,
    /// Feature-extraction segments computed for stage 1 (0 for whole-clip backends).
    pub feature_segments: usize,
    /// Largest number of bytes the per-chunk buffers (feature segment, windows, vertices,
    /// engine workspace) held at once: bounded by the chunk size, not the audio length.
    pub peak_chunk_bytes: usize,
}

impl AnimateReport {
    /// Processing seconds per second of audio (below 1 is faster than real time).
    pub fn real_time_factor(&self) -> f64 {
        self.timings.total.as_secs_f64() / self.audio_seconds.max(1e-9)
    }

    /// The outputs of one format.
    pub fn outputs_of(&self, format: Format) -> impl Iterator<Item = &Output> {
        self.outputs.iter().filter(move |o| o.format == format)
    }
}

impl fmt::Display for AnimateReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "animated {} ({:.2} s): {} frames at {} fps, {} vertices ({})",
            self.speech.display(),
            self.audio_seconds,
            self.frames,
            self.fps,
            self.vertices,
            self.template.display()
        )?;
        if let Some(head) = &self.head {
            writeln!(f, "head: {head}")?;
        }
        writeln!(
            f,
            "model {} (stage 1: {}, run at {} fps)",
            self.model.display(),
            match self.stage1 {
                Stage1Path::Engine => "engine",
                Stage1Path::Reference => "reference",
            },
            self.model_fps
        )?;
        write!(f, "head pose: {}", self.pose.source)?;
        if let Some(s) = &self.pose.stats {
            write!(
                f,
                "; mean {:.2} deg, max {:.2} deg, mean change {:.3} deg/frame",
                s.mean_angle.to_degrees(),
                s.max_angle.to_degrees(),
                s.mean_abs_change.to_degrees()
            )?;
        }
        writeln!(f)?;
        if let Some(rig) = &self.pose.rig {
            writeln!(f, "  {rig}")?;
        }
        for o in &self.outputs {
            writeln!(f, "  {:>3}: {} ({})", o.format, o.path.display(), o.note)?;
        }
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        let t = &self.timings;
        write!(
            f,
            "took {:.2} s ({:.3} x real time): decode {:.2} s, pose {:.2} s, features {:.2} s, \
             stage 1 {:.2} s, streamed writes {:.2} s, exports {:.2} s",
            t.total.as_secs_f64(),
            self.real_time_factor(),
            t.decode.as_secs_f64(),
            t.pose.as_secs_f64(),
            t.features_and_windows.as_secs_f64(),
            t.stage1.as_secs_f64(),
            t.streamed_writes.as_secs_f64(),
            t.exports.as_secs_f64()
        )
    }
}
