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

use hava_pose::{GaussianSmoothing, PoseTrack, Rotation};

use crate::error::{AugmentError, Result};
use crate::format::{ImportOptions, PoseFormat};
use crate::sample::FrameSample;
use crate::{deca, mediapipe, openface, plain};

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
}
