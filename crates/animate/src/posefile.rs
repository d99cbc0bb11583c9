//! Head-pose files: a track of one rotation per row, read into a `hava_pose::PoseTrack`.
//!
//! - CSV / text (`.csv`, `.tsv`, `.txt`, anything not `.npy`): pose rows by hava-pose's
//!   rules ([`hava_pose::file`], shared with `hava augment-pose`): fields separated by
//!   commas, semicolons, tabs or spaces; `#` comments, blank lines and the header lines before
//!   the data skipped; the three rotation columns found by name in a header (`rx,ry,rz`,
//!   `pose_Rx,...` as OpenFace writes them, `x,y,z`, `pitch,yaw,roll`), else rows of 3
//!   numbers are the rotation and rows of 4 or more take their last 3 (a leading frame number
//!   or timestamp is common). A row with a missing or NaN value is refused.
//! - NPY: float or integer arrays of shape `(T, 3)` (or `(T, 1, 3)`) of rotations, or
//!   `(T, 3, 3)` rotation matrices.
//!
//! Values are rotation vectors (axis-angle, radians) unless an Euler convention is given,
//! in which case they are Euler angles in degrees. The file's frame rate is the caller's.

use std::path::Path;

use hava_pose::{EulerConvention, Matrix3, PoseTrack};

use crate::error::{AnimateError, Result};

/// Largest pose file read (a pose row is a few dozen bytes; this is hours at 1 kHz).
const MAX_FILE_BYTES: u64 = 512 << 20;

/// Reads `path` as a track at `fps`; `euler` names the Euler convention of degree values.
pub fn read_pose_file(path: &Path, fps: f64, euler: Option<&str>) -> Result<PoseTrack> {
    let fail = |message: String| AnimateError::PoseFile {
        path: path.to_path_buf(),
        message,
    };
    let meta =
        std::fs::metadata(path).map_err(|e| AnimateError::io(path, "cannot read pose file", e))?;
    if meta.len() == 0 {
        return Err(fail("file is empty (0 bytes)".into()));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(fail(format!(
            "{} bytes is too large for a pose track",
            meta.len()
        )));
    }
    let convention = euler
        .map(|e| EulerConvention::parse(e).map_err(|err| fail(err.to_string())))
        .transpose()?;
    let is_npy = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let rows = if is_npy {
        match read_npy(path)? {
            NpyPose::Rows(rows) => rows,
            NpyPose::Matrices(m) => {
                if convention.is_some() {
                    return Err(fail(
                        "holds 3x3 rotation matrices, not Euler angles: drop --pose-euler".into(),
                    ));
                }
                return PoseTrack::from_matrices(&m, fps).map_err(|e| fail(e.to_string()));
            }
        }
    } else {
        let text = std::fs::read_to_string(path)
            .map_err(|e| AnimateError::io(path, "cannot read pose file as text", e))?;
        hava_pose::file::rotation_rows(&text).map_err(|e| fail(e.to_string()))?
    };
    if rows.is_empty() {
        return Err(fail("no pose rows".into()));
    }
    if let Some(i) = rows.iter().position(|r| r.iter().any(|v| !v.is_finite())) {
        return Err(fail(format!("row {i} is not finite: {:?}", rows[i])));
    }
    let track = match convention {
        Some(c) => PoseTrack::from_euler_degrees(&rows, c, fps),
        None => PoseTrack::new(rows, fps),
    };
    track.map_err(|e| fail(e.to_string()))
}

enum NpyPose {
    Rows(Vec<[f64; 3]>),
    Matrices(Vec<Matrix3>),
}

fn read_npy(path: &Path) -> Result<NpyPose> {
    let fail = |message: String| AnimateError::PoseFile {
        path: path.to_path_buf(),
        message,
    };
    // hava-io's errors already name the file; the pose error names it once.
    let unnamed = |e: hava_io::Error| {
        let text = e.to_string();
        let prefix = format!("{}: ", path.display());
        fail(text.strip_prefix(&prefix).unwrap_or(&text).to_string())
    };
    let array = hava_io::NpyArray::read(path).map_err(unnamed)?;
    let shape = array.shape().to_vec();
    let values = array.to_f64_vec().map_err(unnamed)?;
    match shape.as_slice() {
        [_, 3] | [_, 1, 3] => Ok(NpyPose::Rows(
            values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        )),
        [_, 3, 3] => Ok(NpyPose::Matrices(
            values
                .chunks_exact(9)
                .map(|m| [[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]])
                .collect(),
        )),
        other => Err(fail(format!(
            "array of shape {other:?}: expected (frames, 3) rotations or (frames, 3, 3) matrices"
        ))),
    }
}
