//! What every reader produces: one [`FrameSample`] per source frame ([`RawTrack`]), and the
//! checks the readers share. A leaf module: the readers and the importer both use it.

use std::path::Path;

use hava_pose::Rotation;

use crate::error::{AugmentError, Result};

/// One source frame as read: a rotation in the tracker's frame, or why there is none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameSample {
    Valid(Rotation),
    /// No row or file for this frame (a gap in the frame numbers or timestamps, or a
    /// MediaPipe all-zero matrix).
    Missing,
    /// The tracker says it failed (OpenFace `success == 0`).
    Unsuccessful,
    /// Below [`crate::ImportOptions::min_confidence`].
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

    #[test]
    fn fps_estimates_snap_only_when_close() {
        assert_eq!(snap_fps(29.993), 30.0);
        assert_eq!(snap_fps(29.975), 30000.0 / 1001.0);
        assert_eq!(snap_fps(27.0), 27.0);
    }
}
