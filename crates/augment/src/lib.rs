//! Pose attribute augmentation (paper §3.3): attaching head pose tracks, estimated from 2D
//! talking-face videos by a face tracker, to a pose-less 3D dataset such as VOCASET.
//!
//! [`run`] (the library side of `hava augment-pose`) reads one track per sequence from a
//! folder in one of the trackers' formats ([`PoseFormat`]: DECA/EMOCA, OpenFace 2,
//! MediaPipe, plain axis-angle or Euler angles), matches the tracks to the dataset's sequences
//! by name ([`matching`]), and for each:
//! 1. fills dropped frames (gaps in the frame numbers, tracking failures, low confidence, NaN
//!    rows) by slerp between the valid neighbours, holding the ends ([`import`]);
//! 2. moves it into the mesh frame (OpenFace's camera frame has y down, z forward);
//! 3. makes it relative to its first frame (`p_0^-1 p_i`, the paper's PsM target);
//! 4. resamples it by slerp to the sequence's fps and exact frame count;
//! 5. smooths it with the paper's Gaussian (sigma 1, 29 taps, scipy's reflect boundary;
//!    configurable). Smoothing comes last, so the written frame 0 is the filter's average
//!    around the identity: close to, not exactly, zero;
//! 6. writes `OUT/poses_npy/<subject>_<sentence>.npy` (T x 3 float32 rotation vectors,
//!    radians), atomically, where `hava-data` finds it ([`hava_data::Dataset::pose`]), and
//!    draws |rotation| over time, raw and smoothed ([`plot`]).
//!
//! `OUT` may be the dataset folder itself, to add poses in place (for VOCASET's layout given
//! as the folder above `training_data/`, the poses go where the dataset's files are,
//! [`hava_data::Dataset::root`]). Every track is read and checked before anything is written,
//! so a bad file leaves `OUT` untouched (unless [`AugmentOptions::keep_going`]).
//!
//! This crate knows nothing of terminals: progress is a callback, the report a `Display`.
//!
//! ```no_run
//! use hava_augment::{AugmentOptions, PoseFormat, run};
//!
//! let mut options = AugmentOptions::new("vocaset_ff", "openface_csvs", PoseFormat::OpenFace, "vocaset_ff");
//! options.import.min_confidence = 0.9;
//! let report = run(&options, &mut |p| eprintln!("{}/{} {}", p.done, p.total, p.item))?;
//! println!("{report}");
//! # Ok::<(), hava_augment::AugmentError>(())
//! ```

pub mod deca;
mod error;
pub mod import;
pub mod matching;
pub mod mediapipe;
pub mod openface;
pub mod plain;
pub mod plot;
mod text;

use std::fmt;
use std::path::{Path, PathBuf};

use hava_data::Dataset;
use hava_pose::{Boundary, GaussianSmoothing};

pub use error::{AugmentError, Result};
pub use import::{
    CAMERA_TO_MESH, ConformedTrack, DEFAULT_MIN_CONFIDENCE, FrameSample, ImportOptions,
    ImportedTrack, PoseFormat, RepairCounts, read_track,
};
pub use matching::{MatchKind, Matching, TrackFile, UnmatchedTrack, find_tracks, match_tracks};
pub use plot::{PlotMode, pose_chart, write_plots};

/// Where the poses go inside `OUT`.
pub const POSES_DIR: &str = hava_data::POSES_DIR;
/// Where the plots go inside `OUT`.
pub const PLOTS_DIR: &str = "pose_plots";

/// Everything `hava augment-pose` needs.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentOptions {
    /// The dataset (any layout hava-data opens).
    pub data: PathBuf,
    /// The folder of pose tracks (or a single track file).
    pub poses: PathBuf,
    /// Where `poses_npy/` and `pose_plots/` are written; may be `data`.
    pub out: PathBuf,
    /// Format, track fps, Euler convention, OpenFace confidence cut, basis.
    pub import: ImportOptions,
    /// The smoothing applied after resampling (default: the paper's sigma 1, 29 taps).
    pub smoothing: GaussianSmoothing,
    pub plots: PlotMode,
    /// Report bad tracks in [`AugmentReport::failed`] and write the others, instead of
    /// failing the run on the first bad file.
    pub keep_going: bool,
}

impl AugmentOptions {
    /// Defaults: the paper's smoothing, contact sheets, stop at the first bad file.
    pub fn new(
        data: impl Into<PathBuf>,
        poses: impl Into<PathBuf>,
        format: PoseFormat,
        out: impl Into<PathBuf>,
    ) -> Self {
        AugmentOptions {
            data: data.into(),
            poses: poses.into(),
            out: out.into(),
            import: ImportOptions::new(format),
            smoothing: GaussianSmoothing::paper(),
            plots: PlotMode::default(),
            keep_going: false,
        }
    }

    /// Sets the Gaussian's sigma (frames) and window (odd number of taps); reflect boundary
    /// as scipy.ndimage.
    pub fn with_smoothing(mut self, sigma: f64, window: usize) -> Result<Self> {
        self.smoothing = GaussianSmoothing::new(sigma, window, Boundary::Reflect)
            .map_err(|e| AugmentError::InvalidOption(e.to_string()))?;
        Ok(self)
    }
}

/// Progress after each track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress<'a> {
    pub done: usize,
    pub total: usize,
    /// The sequence key just processed.
    pub item: &'a str,
}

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

/// Whether two paths name the same existing folder.
fn same_folder(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

struct Prepared {
    info_index: usize,
    key: String,
    track: TrackFile,
    kind: MatchKind,
    imported: ImportedTrack,
    conformed: ConformedTrack,
}

/// Imports, conforms and writes every matched track (see the crate docs); `progress` is
/// called after each track is read.
pub fn run(options: &AugmentOptions, progress: &mut dyn FnMut(Progress)) -> Result<AugmentReport> {
    options.import.validate()?;
    let data = Dataset::open(&options.data)?;
    let infos = data.sequences();
    let fps = data.native_fps();
    let sequences: Vec<(String, String)> = infos
        .iter()
        .map(|i| (i.subject.clone(), i.sentence.clone()))
        .collect();
    let subjects = data.subjects();
    let tracks = find_tracks(&options.poses, options.import.format, &subjects)?;
    let matching = match_tracks(tracks, &sequences);

    let total = matching.matched.len();
    let mut prepared = Vec::with_capacity(total);
    let mut failed = Vec::new();
    for (done, (i, (track, kind))) in matching.matched.into_iter().enumerate() {
        let info = &infos[i];
        let key = info.key();
        let outcome = read_track(&track.path, &options.import).and_then(|imported| {
            let conformed = imported.conform(fps, info.source_frames, &options.smoothing)?;
            Ok((imported, conformed))
        });
        match outcome {
            Ok((imported, conformed)) => prepared.push(Prepared {
                info_index: i,
                key: key.clone(),
                track,
                kind,
                imported,
                conformed,
            }),
            Err(e) if options.keep_going => failed.push(FailedTrack {
                key: key.clone(),
                path: track.path,
                error: e.to_string(),
            }),
            Err(e) => return Err(e),
        }
        progress(Progress {
            done: done + 1,
            total,
            item: &key,
        });
    }

    let out_root = if same_folder(&options.out, &options.data) {
        data.root().to_path_buf()
    } else {
        options.out.clone()
    };
    let poses_dir = out_root.join(POSES_DIR);
    if !prepared.is_empty() {
        std::fs::create_dir_all(&poses_dir)
            .map_err(|e| AugmentError::io(&poses_dir, "create the folder", e))?;
    }
    let mut written = Vec::with_capacity(prepared.len());
    let mut charts = Vec::with_capacity(prepared.len());
    for p in &prepared {
        let output = poses_dir.join(format!("{}.npy", p.key));
        let smoothed = &p.conformed.smoothed;
        let values: Vec<f32> = smoothed.rotvecs_f32().into_iter().flatten().collect();
        hava_io::npy::write_f32(&output, &[smoothed.len(), 3], &values)?;
        let info = &infos[p.info_index];
        let source = &p.imported.track;
        written.push(WrittenTrack {
            key: p.key.clone(),
            source: p.track.path.clone(),
            output,
            matched: p.kind,
            source_frames: source.len(),
            source_fps: source.fps(),
            frames: smoothed.len(),
            fps,
            repaired: p.imported.repaired,
            duration_difference_s: source.duration_s() - info.source_frames as f64 / fps,
            max_angle_deg: smoothed.stats().max_angle.to_degrees(),
        });
        if options.plots != PlotMode::None {
            charts.push((
                p.key.clone(),
                pose_chart(&p.key, &p.conformed.raw, smoothed),
            ));
        }
    }
    let plots = write_plots(&out_root.join(PLOTS_DIR), &charts, options.plots)?;

    let done: std::collections::BTreeSet<usize> = prepared.iter().map(|p| p.info_index).collect();
    let without_track = infos
        .iter()
        .enumerate()
        .filter(|(i, _)| !done.contains(i))
        .map(|(_, info)| info.key())
        .collect();
    Ok(AugmentReport {
        format: options.import.format,
        dataset: data.root().to_path_buf(),
        sequences: infos.len(),
        poses_dir,
        written,
        unmatched: matching.unmatched,
        without_track,
        failed,
        plots,
    })
}
