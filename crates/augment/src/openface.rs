//! OpenFace 2 (`FeatureExtraction`, `FaceLandmarkVidMulti`) CSV files.
//!
//! OpenFace writes `", "` between fields, so every column name after the first has a leading
//! space (` timestamp`, ` pose_Rx`); names are trimmed here. Columns used:
//! - `pose_Rx`, `pose_Ry`, `pose_Rz` (required): head rotation in radians, `R = Rx Ry Rz`
//!   ([`hava_pose::EulerConvention::OPENFACE`]), in OpenFace's camera frame (x right, y
//!   down, z forward); moved to the mesh frame by [`crate::CAMERA_TO_MESH`].
//! - `frame` (1-based) and/or `timestamp` (seconds): at least one. The frame grid comes from
//!   `frame` (frame 1, or 0 for 0-based files, is the video's first frame, so rows missing at
//!   the start are gaps too); without it, from `round(timestamp * fps)`. Rows must be in
//!   increasing frame order; missing frames are gaps.
//! - `success` (0 = tracking failed) and `confidence` (below
//!   [`crate::ImportOptions::min_confidence`] = dropped), both optional.
//! - `face_id` (optional): with several faces, only the lowest face id is kept.
//!
//! The frame rate is [`crate::ImportOptions::fps`] when given, else estimated as
//! `(last frame - first frame) / (last timestamp - first timestamp)` (without a `frame`
//! column: the whole frames each timestamp step spans, summed, over the time spanned) and
//! snapped to a standard rate within 0.2% (OpenFace rounds timestamps to milliseconds).

use std::path::Path;

use hava_pose::file::{parse_number, records};
use hava_pose::{EulerConvention, Rotation};

use crate::error::{AugmentError, Result};
use crate::format::ImportOptions;
use crate::sample::{FrameSample, RawTrack, check_grid_len, snap_fps};
use crate::text::read_text;

struct Columns {
    rx: usize,
    ry: usize,
    rz: usize,
    frame: Option<usize>,
    timestamp: Option<usize>,
    success: Option<usize>,
    confidence: Option<usize>,
    face_id: Option<usize>,
}

struct Row {
    line: usize,
    angles: [f64; 3],
    frame: Option<f64>,
    timestamp: Option<f64>,
    success: Option<f64>,
    confidence: Option<f64>,
    face_id: Option<f64>,
}

pub(crate) fn read(path: &Path, options: &ImportOptions) -> Result<RawTrack> {
    let text = read_text(path)?;
    let records = records(&text);
    let Some((header, body)) = records.split_first() else {
        return Err(AugmentError::track(path, "empty file (no OpenFace header)"));
    };
    let columns = find_columns(path, &header.fields)?;
    if body.is_empty() {
        return Err(AugmentError::track(
            path,
            "no data rows after the OpenFace header",
        ));
    }
    let width = header.fields.len();
    let mut rows = Vec::with_capacity(body.len());
    for record in body {
        if record.fields.len() != width {
            return Err(AugmentError::track(
                path,
                format!(
                    "line {}: {} fields, the header has {width}",
                    record.line,
                    record.fields.len()
                ),
            ));
        }
        let get = |c: usize| {
            let field = record.fields[c];
            parse_number(field).ok_or_else(|| {
                AugmentError::track(
                    path,
                    format!(
                        "line {}, column {:?}: {field:?} is not a number",
                        record.line,
                        header.fields[c].trim()
                    ),
                )
            })
        };
        let opt = |c: Option<usize>| c.map(get).transpose();
        rows.push(Row {
            line: record.line,
            angles: [get(columns.rx)?, get(columns.ry)?, get(columns.rz)?],
            frame: opt(columns.frame)?,
            timestamp: opt(columns.timestamp)?,
            success: opt(columns.success)?,
            confidence: opt(columns.confidence)?,
            face_id: opt(columns.face_id)?,
        });
    }
    if columns.face_id.is_some() {
        let lowest = rows
            .iter()
            .filter_map(|r| r.face_id)
            .filter(|f| f.is_finite())
            .fold(f64::INFINITY, f64::min);
        rows.retain(|r| r.face_id == Some(lowest));
    }
    if rows.is_empty() {
        return Err(AugmentError::track(path, "no rows with a valid face_id"));
    }
    let fps = match options.fps {
        Some(fps) => fps,
        None => estimate_fps(path, &rows)?,
    };
    let indices = frame_indices(path, &rows, fps)?;
    let grid_len = indices.last().map_or(0, |&k| k + 1);
    check_grid_len(path, grid_len, rows.len())?;
    let mut samples = vec![FrameSample::Missing; grid_len];
    for (row, &k) in rows.iter().zip(&indices) {
        samples[k] = if row.success.is_some_and(|s| s == 0.0) {
            FrameSample::Unsuccessful
        } else if row
            .confidence
            .is_some_and(|c| c.is_nan() || c < options.min_confidence)
        {
            FrameSample::LowConfidence
        } else if row.angles.iter().all(|a| a.is_finite()) {
            FrameSample::Valid(Rotation::from_euler(EulerConvention::OPENFACE, row.angles))
        } else {
            FrameSample::NonFinite
        };
    }
    Ok(RawTrack { samples, fps })
}

fn find_columns(path: &Path, names: &[&str]) -> Result<Columns> {
    let find = |name: &str| names.iter().position(|n| n.trim() == name);
    let missing: Vec<&str> = ["pose_Rx", "pose_Ry", "pose_Rz"]
        .into_iter()
        .filter(|n| find(n).is_none())
        .collect();
    if !missing.is_empty() {
        let shown: Vec<&str> = names.iter().take(8).map(|n| n.trim()).collect();
        return Err(AugmentError::track(
            path,
            format!(
                "missing OpenFace column(s) {} (the header starts {:?}; is this an OpenFace FeatureExtraction CSV with pose output?)",
                missing.join(", "),
                shown
            ),
        ));
    }
    let columns = Columns {
        rx: find("pose_Rx").expect("checked"),
        ry: find("pose_Ry").expect("checked"),
        rz: find("pose_Rz").expect("checked"),
        frame: find("frame"),
        timestamp: find("timestamp"),
        success: find("success"),
        confidence: find("confidence"),
        face_id: find("face_id"),
    };
    if columns.frame.is_none() && columns.timestamp.is_none() {
        return Err(AugmentError::track(
            path,
            "missing OpenFace columns frame and timestamp (one of them is needed to place the rows in time)",
        ));
    }
    Ok(columns)
}

fn estimate_fps(path: &Path, rows: &[Row]) -> Result<f64> {
    let first = &rows[0];
    let last = &rows[rows.len() - 1];
    let estimate = match (first.frame, last.frame, first.timestamp, last.timestamp) {
        (Some(f0), Some(f1), Some(t0), Some(t1)) if t1 > t0 && f1 > f0 => (f1 - f0) / (t1 - t0),
        (None, None, Some(t0), Some(t1)) if t1 > t0 => {
            // Without frame numbers: a rough rate from the single-frame steps (those under
            // 1.5x the median; longer ones are gaps), then the whole number of frames each
            // step spans, and the rate over the whole span. Single steps alone are too coarse:
            // OpenFace's millisecond rounding makes a 30 fps clip's steps 0.033 and 0.034.
            let steps: Vec<f64> = rows
                .windows(2)
                .filter_map(|w| Some(w[1].timestamp? - w[0].timestamp?))
                .collect();
            let mut sorted: Vec<f64> = steps.iter().copied().filter(|d| *d > 0.0).collect();
            sorted.sort_by(f64::total_cmp);
            match sorted.get(sorted.len() / 2) {
                Some(&median) => {
                    let single: Vec<f64> =
                        sorted.into_iter().filter(|&d| d < 1.5 * median).collect();
                    let rough = single.len() as f64 / single.iter().sum::<f64>();
                    let frames: f64 = steps.iter().map(|d| (d * rough).round()).sum();
                    frames / (t1 - t0)
                }
                None => f64::NAN,
            }
        }
        _ => f64::NAN,
    };
    if estimate.is_finite() && estimate > 0.0 {
        Ok(snap_fps(estimate))
    } else {
        Err(AugmentError::track(
            path,
            "cannot tell the frame rate from the frame and timestamp columns; give it (--fps)",
        ))
    }
}

/// The grid index of each row: from `frame` when present, else from the timestamp.
fn frame_indices(path: &Path, rows: &[Row], fps: f64) -> Result<Vec<usize>> {
    let positions: Vec<(usize, f64)> = rows
        .iter()
        .map(|r| match r.frame {
            Some(f) => (r.line, f),
            None => (r.line, (r.timestamp.unwrap_or(f64::NAN) * fps).round()),
        })
        .collect();
    let by_frame = rows[0].frame.is_some();
    let what = if by_frame { "frame" } else { "timestamp" };
    for &(line, p) in &positions {
        if !(p.is_finite() && p >= 0.0 && p.fract() == 0.0 && p < 1e15) {
            return Err(AugmentError::track(
                path,
                format!("line {line}: {what} {p} is not a frame number >= 0"),
            ));
        }
    }
    // OpenFace counts frames from 1; a 0-based file keeps its frame 0.
    let base = if by_frame {
        positions[0].1.min(1.0)
    } else {
        0.0
    };
    let mut out = Vec::with_capacity(positions.len());
    let mut previous: Option<(usize, f64)> = None;
    for &(line, p) in &positions {
        if let Some((prev_line, q)) = previous
            && p <= q
        {
            return Err(AugmentError::track(
                path,
                format!(
                    "line {line}: {what} {p} does not come after {q} (line {prev_line}); rows must be in increasing frame order"
                ),
            ));
        }
        previous = Some((line, p));
        out.push((p - base) as usize);
    }
    Ok(out)
}
