//! Reading one pose track in any supported format into a gap-free [`PoseTrack`] in the mesh
//! frame, and conforming it to a mesh sequence (relative to the first frame, resampled to
//! the sequence's fps and frame count, smoothed).
//!
//! Every reader produces one [`FrameSample`] per source frame: a rotation, or the reason the
//! frame has none (a dropped frame, a tracking failure, low confidence, NaN values). Those
//! frames are filled by slerp between the nearest valid neighbours, holding the first and
//! last valid pose at the ends, and counted ([`RepairCounts`]).

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use hava_pose::{EulerConvention, GaussianSmoothing, Matrix3, PoseTrack, Rotation};

use crate::error::{AugmentError, Result};
use crate::{deca, mediapipe, openface, plain};

/// The pose track formats `hava augment-pose` reads (details in each reader's module).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PoseFormat {
    /// DECA/EMOCA FLAME pose parameters: the first 3 values are the global rotation
    /// (axis-angle, radians, FLAME's frame), the next 3 the jaw (ignored). See [`crate::deca`].
    Deca,
    /// OpenFace 2 FeatureExtraction CSV (`pose_Rx/Ry/Rz`, radians, camera frame). See
    /// [`crate::openface`].
    OpenFace,
    /// MediaPipe facial transformation matrices (4 x 4, with scale). See [`crate::mediapipe`].
    MediaPipe,
    /// Plain rotation vectors (axis-angle, radians), CSV or npy. See [`crate::plain`].
    AxisAngle,
    /// Plain Euler angles in degrees in a stated convention, CSV or npy. See [`crate::plain`].
    EulerDegrees,
}

impl PoseFormat {
    pub const ALL: [PoseFormat; 5] = [
        PoseFormat::Deca,
        PoseFormat::OpenFace,
        PoseFormat::MediaPipe,
        PoseFormat::AxisAngle,
        PoseFormat::EulerDegrees,
    ];

    /// The name the CLI accepts (`--format`).
    pub fn name(self) -> &'static str {
        match self {
            PoseFormat::Deca => "deca",
            PoseFormat::OpenFace => "openface",
            PoseFormat::MediaPipe => "mediapipe",
            PoseFormat::AxisAngle => "axis-angle",
            PoseFormat::EulerDegrees => "euler",
        }
    }

    /// File extensions (lowercase) that hold tracks of this format.
    pub fn extensions(self) -> &'static [&'static str] {
        match self {
            PoseFormat::OpenFace => &["csv"],
            PoseFormat::Deca => &["npy", "npz"],
            PoseFormat::MediaPipe | PoseFormat::AxisAngle | PoseFormat::EulerDegrees => {
                &["npy", "csv", "txt"]
            }
        }
    }

    /// Whether a folder can be one track (DECA's per-frame files).
    pub fn folder_is_track(self) -> bool {
        self == PoseFormat::Deca
    }

    /// The change of basis from the tracker's frame to the mesh frame (x right, y up, z
    /// towards the viewer) applied when [`ImportOptions::basis`] is `None`: OpenFace's camera
    /// frame has y down and z forward, so `diag(1, -1, -1)`; FLAME (DECA) and MediaPipe's
    /// canonical face already use the mesh frame; plain tracks are taken as given.
    pub fn default_basis(self) -> Option<Matrix3> {
        match self {
            PoseFormat::OpenFace => Some(CAMERA_TO_MESH),
            _ => None,
        }
    }
}

/// A camera frame (x right, y down, z forward) to the mesh frame (y up, z towards the
/// viewer).
pub const CAMERA_TO_MESH: Matrix3 = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];

impl fmt::Display for PoseFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for PoseFormat {
    type Err = AugmentError;

    /// Accepts the names of [`PoseFormat::name`] and the aliases `emoca`, `rotvec`,
    /// `axisangle`, `euler-degrees` (case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "deca" | "emoca" => Ok(PoseFormat::Deca),
            "openface" => Ok(PoseFormat::OpenFace),
            "mediapipe" => Ok(PoseFormat::MediaPipe),
            "axis-angle" | "axisangle" | "rotvec" => Ok(PoseFormat::AxisAngle),
            "euler" | "euler-degrees" => Ok(PoseFormat::EulerDegrees),
            _ => Err(AugmentError::InvalidOption(format!(
                "unknown pose format {s:?}: expected one of deca, openface, mediapipe, axis-angle, euler"
            ))),
        }
    }
}

/// How to read tracks.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    pub format: PoseFormat,
    /// The tracks' frame rate. Required for every format but OpenFace, whose rate is
    /// estimated from its `frame` and `timestamp` columns when this is `None`.
    pub fps: Option<f64>,
    /// The Euler convention of [`PoseFormat::EulerDegrees`] tracks (scipy notation via
    /// [`EulerConvention::parse`]: `"xyz"` extrinsic, `"XYZ"` intrinsic). Required there,
    /// ignored elsewhere.
    pub euler: Option<EulerConvention>,
    /// OpenFace rows whose `confidence` is below this are treated as dropped (0.8 by
    /// default, the usual cut for OpenFace's landmark confidence).
    pub min_confidence: f64,
    /// The change of basis to the mesh frame (`R -> B R B^T`); `None`: the format's
    /// [`PoseFormat::default_basis`].
    pub basis: Option<Matrix3>,
}

impl ImportOptions {
    /// Defaults for `format`: no fps, no Euler convention, confidence 0.8, default basis.
    pub fn new(format: PoseFormat) -> Self {
        ImportOptions {
            format,
            fps: None,
            euler: None,
            min_confidence: DEFAULT_MIN_CONFIDENCE,
            basis: None,
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if let Some(fps) = self.fps
            && !(fps.is_finite() && fps > 0.0)
        {
            return Err(AugmentError::InvalidOption(format!(
                "track fps must be finite and > 0 (got {fps})"
            )));
        }
        if self.fps.is_none() && self.format != PoseFormat::OpenFace {
            return Err(AugmentError::InvalidOption(format!(
                "the {} format needs the tracks' frame rate (--fps)",
                self.format
            )));
        }
        if self.format == PoseFormat::EulerDegrees && self.euler.is_none() {
            return Err(AugmentError::InvalidOption(
                "the euler format needs the Euler convention (--euler, e.g. xyz or ZYX)".into(),
            ));
        }
        if !self.min_confidence.is_finite() {
            return Err(AugmentError::InvalidOption(format!(
                "minimum confidence must be finite (got {})",
                self.min_confidence
            )));
        }
        if let Some(b) = self.basis
            && Rotation::IDENTITY.change_basis(b).is_err()
        {
            return Err(AugmentError::InvalidOption(format!(
                "basis {b:?} is not an orthonormal matrix"
            )));
        }
        Ok(())
    }

    pub(crate) fn fps_or_err(&self) -> Result<f64> {
        self.fps.ok_or_else(|| {
            AugmentError::InvalidOption(format!(
                "the {} format needs the tracks' frame rate (--fps)",
                self.format
            ))
        })
    }
}

pub const DEFAULT_MIN_CONFIDENCE: f64 = 0.8;

/// One source frame as read: a rotation in the tracker's frame, or why there is none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameSample {
    Valid(Rotation),
    /// No row or file for this frame (a gap in the frame numbers or timestamps, or a
    /// MediaPipe all-zero matrix).
    Missing,
    /// The tracker says it failed (OpenFace `success == 0`).
    Unsuccessful,
    /// Below [`ImportOptions::min_confidence`].
    LowConfidence,
    /// NaN or infinite values.
    NonFinite,
}

/// What a reader returns: per-frame samples at a frame rate.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RawTrack {
    pub samples: Vec<FrameSample>,
    pub fps: f64,
}

/// How many source frames were filled in, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RepairCounts {
    pub missing: usize,
    pub unsuccessful: usize,
    pub low_confidence: usize,
    pub non_finite: usize,
}

impl RepairCounts {
    pub fn total(&self) -> usize {
        self.missing + self.unsuccessful + self.low_confidence + self.non_finite
    }
}

impl fmt::Display for RepairCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = [
            (self.missing, "missing"),
            (self.unsuccessful, "unsuccessful"),
            (self.low_confidence, "low confidence"),
            (self.non_finite, "NaN"),
        ]
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, what)| format!("{n} {what}"))
        .collect();
        if parts.is_empty() {
            f.write_str("none")
        } else {
            write!(f, "{} ({})", self.total(), parts.join(", "))
        }
    }
}

/// A track as read: every source frame has a pose (absolute, mesh frame), at the source fps.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportedTrack {
    pub path: PathBuf,
    pub track: PoseTrack,
    pub repaired: RepairCounts,
}

/// A track conformed to one mesh sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct ConformedTrack {
    /// Relative to the first frame and resampled to the sequence (before smoothing).
    pub raw: PoseTrack,
    /// `raw` smoothed: what is written.
    pub smoothed: PoseTrack,
}

impl ImportedTrack {
    /// Relative to the first frame (`p_0^-1 p_i`), resampled by slerp to exactly `frames`
    /// frames at `fps` (frames past the track's end hold its last pose), then smoothed
    /// ([`PoseTrack::smoothed`]; on a relative track, the filter on the rotation-vector
    /// components).
    pub fn conform(
        &self,
        fps: f64,
        frames: usize,
        smoothing: &GaussianSmoothing,
    ) -> Result<ConformedTrack> {
        let raw = self
            .track
            .relative_to_first()
            .resample_to(fps, frames)
            .map_err(|e| AugmentError::pose(&self.path, e))?;
        let smoothed = raw.smoothed(smoothing);
        Ok(ConformedTrack { raw, smoothed })
    }
}

/// Reads one track (a file, or for DECA a folder of per-frame files), fills its dropped
/// frames and moves it into the mesh frame.
pub fn read_track(path: &Path, options: &ImportOptions) -> Result<ImportedTrack> {
    options.validate()?;
    let raw = match options.format {
        PoseFormat::OpenFace => openface::read(path, options)?,
        PoseFormat::Deca => deca::read(path, options.fps_or_err()?)?,
        PoseFormat::MediaPipe => mediapipe::read(path, options.fps_or_err()?)?,
        PoseFormat::AxisAngle => plain::read(path, options.fps_or_err()?, None)?,
        PoseFormat::EulerDegrees => plain::read(path, options.fps_or_err()?, options.euler)?,
    };
    let (rotations, repaired) = fill_gaps(path, &raw.samples)?;
    let basis = options.basis.or(options.format.default_basis());
    let rotations = match basis {
        Some(b) => rotations
            .iter()
            .map(|r| r.change_basis(b))
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| AugmentError::pose(path, e))?,
        None => rotations,
    };
    let track =
        PoseTrack::from_rotations(&rotations, raw.fps).map_err(|e| AugmentError::pose(path, e))?;
    Ok(ImportedTrack {
        path: path.to_path_buf(),
        track,
        repaired,
    })
}

/// Fills every frame without a valid rotation by slerp between the nearest valid frames
/// before and after it, holding the first and last valid rotation at the ends.
pub(crate) fn fill_gaps(
    path: &Path,
    samples: &[FrameSample],
) -> Result<(Vec<Rotation>, RepairCounts)> {
    let mut counts = RepairCounts::default();
    for s in samples {
        match s {
            FrameSample::Valid(_) => {}
            FrameSample::Missing => counts.missing += 1,
            FrameSample::Unsuccessful => counts.unsuccessful += 1,
            FrameSample::LowConfidence => counts.low_confidence += 1,
            FrameSample::NonFinite => counts.non_finite += 1,
        }
    }
    let valid: Vec<(usize, Rotation)> = samples
        .iter()
        .enumerate()
        .filter_map(|(i, s)| match s {
            FrameSample::Valid(r) => Some((i, *r)),
            _ => None,
        })
        .collect();
    let (Some(first), Some(last)) = (valid.first(), valid.last()) else {
        return Err(AugmentError::track(
            path,
            if samples.is_empty() {
                "the track has no frames".to_string()
            } else {
                format!("no valid frame among {} (invalid: {counts})", samples.len())
            },
        ));
    };
    let mut out = Vec::with_capacity(samples.len());
    let mut next = 0; // index into `valid` of the first valid frame at or after `i`
    for i in 0..samples.len() {
        while next < valid.len() && valid[next].0 < i {
            next += 1;
        }
        let rotation = if i <= first.0 {
            first.1
        } else if i >= last.0 {
            last.1
        } else if valid[next].0 == i {
            valid[next].1
        } else {
            let (a, ra) = valid[next - 1];
            let (b, rb) = valid[next];
            ra.slerp(&rb, (i - a) as f64 / (b - a) as f64)
        };
        out.push(rotation);
    }
    Ok((out, counts))
}

/// Checks a rotation's source values and builds it, or reports the frame as non-finite.
pub(crate) fn sample_from(values: &[f64], build: impl FnOnce() -> Rotation) -> FrameSample {
    if values.iter().all(|v| v.is_finite()) {
        FrameSample::Valid(build())
    } else {
        FrameSample::NonFinite
    }
}

/// Frame rates an estimate from rounded timestamps is snapped to when within 0.2%.
const STANDARD_FPS: [f64; 12] = [
    24000.0 / 1001.0,
    24.0,
    25.0,
    30000.0 / 1001.0,
    30.0,
    48.0,
    50.0,
    60000.0 / 1001.0,
    60.0,
    90.0,
    100.0,
    120.0,
];

/// The nearest standard video frame rate when `estimate` is within 0.2% of it (timestamps
/// rounded to milliseconds put a 30 fps clip at 29.99), else `estimate`.
pub(crate) fn snap_fps(estimate: f64) -> f64 {
    let nearest = STANDARD_FPS
        .iter()
        .copied()
        .min_by(|a, b| {
            (estimate / a - 1.0)
                .abs()
                .total_cmp(&(estimate / b - 1.0).abs())
        })
        .expect("the list is not empty");
    if (estimate / nearest - 1.0).abs() < 0.002 {
        nearest
    } else {
        estimate
    }
}

/// Refuses frame grids far sparser than the rows that define them: a frame number or
/// timestamp of 10^12 must not allocate terabytes.
pub(crate) fn check_grid_len(path: &Path, grid_len: usize, rows: usize) -> Result<()> {
    let limit = rows.saturating_mul(16).saturating_add(1024);
    if grid_len > limit {
        return Err(AugmentError::track(
            path,
            format!(
                "frame numbers span {grid_len} frames but there are only {rows} rows; refusing a track that is mostly gaps"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn about_x(a: f64) -> Rotation {
        Rotation::from_rotvec([a, 0.0, 0.0])
    }

    #[test]
    fn gaps_are_slerped_and_ends_held() {
        let samples = [
            FrameSample::Unsuccessful,
            FrameSample::Valid(about_x(0.1)),
            FrameSample::Missing,
            FrameSample::NonFinite,
            FrameSample::Valid(about_x(0.4)),
            FrameSample::LowConfidence,
        ];
        let (r, counts) = fill_gaps(Path::new("t.csv"), &samples).unwrap();
        let angles: Vec<f64> = r.iter().map(|r| r.to_rotvec()[0]).collect();
        let expected = [0.1, 0.1, 0.2, 0.3, 0.4, 0.4];
        for (a, e) in angles.iter().zip(expected) {
            assert!((a - e).abs() < 1e-12, "{angles:?}");
        }
        assert_eq!(
            counts,
            RepairCounts {
                missing: 1,
                unsuccessful: 1,
                low_confidence: 1,
                non_finite: 1
            }
        );
    }

    #[test]
    fn a_track_without_valid_frames_is_an_error_naming_the_file() {
        let err = fill_gaps(Path::new("dir/x.csv"), &[FrameSample::NonFinite; 3]).unwrap_err();
        let message = err.to_string();
        assert!(
            message.starts_with("dir/x.csv: no valid frame among 3"),
            "{message}"
        );
        assert!(fill_gaps(Path::new("e.csv"), &[]).is_err());
    }

    #[test]
    fn fps_estimates_snap_only_when_close() {
        assert_eq!(snap_fps(29.993), 30.0);
        assert_eq!(snap_fps(29.975), 30000.0 / 1001.0);
        assert_eq!(snap_fps(27.0), 27.0);
    }

    #[test]
    fn formats_parse_by_name_and_alias() {
        for f in PoseFormat::ALL {
            assert_eq!(f.name().parse::<PoseFormat>().unwrap(), f);
        }
        assert_eq!("EMOCA".parse::<PoseFormat>().unwrap(), PoseFormat::Deca);
        assert_eq!(
            "rotvec".parse::<PoseFormat>().unwrap(),
            PoseFormat::AxisAngle
        );
        assert!("openpose".parse::<PoseFormat>().is_err());
    }
}
