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
//! This crate knows nothing of terminals: progress goes to the [`hava_progress::Progress`]
//! it is handed, the report is a `Display`.
//!
//! ```no_run
//! use hava_augment::{AugmentOptions, PoseFormat, run};
//!
//! let mut options = AugmentOptions::new("vocaset_ff", "openface_csvs", PoseFormat::OpenFace, "vocaset_ff");
//! options.import.min_confidence = 0.9;
//! let report = run(&options, &())?;
//! println!("{report}");
//! # Ok::<(), hava_augment::AugmentError>(())
//! ```

pub mod deca;
mod error;
pub mod format;
pub mod import;
pub mod matching;
pub mod mediapipe;
pub mod openface;
mod options;
pub mod plain;
pub mod plot;
mod report;
mod run;
mod sample;
mod text;

pub use error::{AugmentError, Result};
pub use format::{CAMERA_TO_MESH, DEFAULT_MIN_CONFIDENCE, ImportOptions, PoseFormat};
pub use import::{ConformedTrack, ImportedTrack, RepairCounts, read_track};
pub use matching::{MatchKind, Matching, TrackFile, UnmatchedTrack, find_tracks, match_tracks};
pub use options::AugmentOptions;
pub use plot::{PlotMode, pose_chart, write_plots};
pub use report::{AugmentReport, FailedTrack, WrittenTrack};
pub use run::{PLOTS_DIR, POSES_DIR, run};
pub use sample::FrameSample;
