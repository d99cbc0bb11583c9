//! What [`crate::run`] did ([`AugmentReport`]), and its text for the terminal.

use std::fmt;
use std::path::PathBuf;

use crate::format::PoseFormat;
use crate::import::RepairCounts;
use crate::matching::{MatchKind, UnmatchedTrack};

/// One sequence that got a pose track.
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenTrack {
    /// `<subject>_<sentence>`.
    pub key: String,
    pub source: PathBuf,
    pub output: PathBuf,
    pub matched: MatchKind,
    pub source_frames: usize,
    pub source_fps: f64,
    pub frames: usize,
    pub fps: f64,
    /// Source frames that were filled in.
    pub repaired: RepairCounts,
    /// Track duration minus sequence duration, seconds (negative: the track's last pose is
    /// held to the end; positive: its tail is not used).
    pub duration_difference_s: f64,
    /// The largest |rotation| of the written (smoothed) track, degrees.
    pub max_angle_deg: f64,
}

/// A matched track that could not be used (with [`AugmentOptions::keep_going`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FailedTrack {
    pub key: String,
    pub path: PathBuf,
    /// The error, naming the file.
    pub error: String,
}

/// What [`run`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentReport {
    pub format: PoseFormat,
    /// The folder the dataset's files are in.
    pub dataset: PathBuf,
    /// Sequences in the dataset.
    pub sequences: usize,
    /// `OUT/poses_npy`.
    pub poses_dir: PathBuf,
    pub written: Vec<WrittenTrack>,
    /// Tracks matching no sequence (or a sequence another track matches).
    pub unmatched: Vec<UnmatchedTrack>,
    /// Keys of sequences without a usable track.
    pub without_track: Vec<String>,
    pub failed: Vec<FailedTrack>,
    pub plots: Vec<PathBuf>,
}

/// A track is flagged in the report when its duration differs from its sequence's by more.
const DURATION_WARNING_S: f64 = 0.1;

impl fmt::Display for AugmentReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "augment-pose ({}): {} of {} sequences got a pose track -> {}",
            self.format,
            self.written.len(),
            self.sequences,
            self.poses_dir.display()
        )?;
        for w in &self.written {
            write!(
                f,
                "  {}  <- {}{}: {} frames at {:.3} fps -> {} at {} fps; repaired {}; max {:.1} deg",
                w.key,
                w.source.display(),
                if w.matched == MatchKind::Tolerant {
                    " (tolerant name match)"
                } else {
                    ""
                },
                w.source_frames,
                w.source_fps,
                w.frames,
                w.fps,
                w.repaired,
                w.max_angle_deg
            )?;
            if w.duration_difference_s < -DURATION_WARNING_S {
                write!(
                    f,
                    "; WARNING: track {:.2} s shorter than the sequence (last pose held)",
                    -w.duration_difference_s
                )?;
            } else if w.duration_difference_s > DURATION_WARNING_S {
                write!(
                    f,
                    "; WARNING: track {:.2} s longer than the sequence (tail unused)",
                    w.duration_difference_s
                )?;
            }
            writeln!(f)?;
        }
        if !self.failed.is_empty() {
            writeln!(f, "failed tracks ({}):", self.failed.len())?;
            for t in &self.failed {
                writeln!(f, "  {}: {}", t.key, t.error)?;
            }
        }
        if !self.unmatched.is_empty() {
            writeln!(f, "unmatched tracks ({}):", self.unmatched.len())?;
            for t in &self.unmatched {
                writeln!(f, "  {}: {}", t.path.display(), t.reason)?;
            }
        }
        if !self.without_track.is_empty() {
            writeln!(
                f,
                "sequences without a track ({}):",
                self.without_track.len()
            )?;
            for key in &self.without_track {
                writeln!(f, "  {key}")?;
            }
        }
        for p in &self.plots {
            writeln!(f, "plot: {}", p.display())?;
        }
        Ok(())
    }
}
