//! Head-pose files: a track of one rotation per row, read into a `hava_pose::PoseTrack`.
//!
//! - CSV / text (`.csv`, `.tsv`, `.txt`, anything not `.npy`): fields separated by commas,
//!   semicolons, tabs or spaces. Lines that are not all numbers (headers, `#` comments,
//!   blank lines) are skipped. With a header naming the columns, the three rotation columns
//!   are found by name (`rx,ry,rz`, `pose_Rx,...` as OpenFace writes them, `x,y,z`,
//!   `pitch,yaw,roll`); without one, rows of 3 numbers are the rotation and rows of 4 or
//!   more take their last 3 (a leading frame number or timestamp is common).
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
        parse_text(&text).map_err(fail)?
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
    let array = hava_io::NpyArray::read(path).map_err(|e| fail(e.to_string()))?;
    let shape = array.shape().to_vec();
    let values = array.to_f64_vec().map_err(|e| fail(e.to_string()))?;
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

/// Names of rotation columns, in x, y, z order, that a header may use.
const COLUMN_NAMES: [[&str; 3]; 6] = [
    ["rx", "ry", "rz"],
    ["pose_rx", "pose_ry", "pose_rz"],
    ["rot_x", "rot_y", "rot_z"],
    ["x", "y", "z"],
    ["pitch", "yaw", "roll"],
    ["axis_angle_x", "axis_angle_y", "axis_angle_z"],
];

fn split_fields(line: &str) -> Vec<&str> {
    line.split([',', ';', '\t', ' '])
        .map(str::trim)
        .filter(|f| !f.is_empty())
        .collect()
}

/// The column indices of the rotation in a header line, if it names them.
fn header_columns(fields: &[&str]) -> Option<[usize; 3]> {
    let lower: Vec<String> = fields
        .iter()
        .map(|f| f.trim_matches('"').to_ascii_lowercase())
        .collect();
    COLUMN_NAMES.iter().find_map(|names| {
        let mut cols = [0usize; 3];
        for (k, name) in names.iter().enumerate() {
            cols[k] = lower.iter().position(|f| f == name)?;
        }
        Some(cols)
    })
}

fn parse_text(text: &str) -> std::result::Result<Vec<[f64; 3]>, String> {
    let mut columns: Option<[usize; 3]> = None;
    let mut rows = Vec::new();
    for (line_index, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields = split_fields(line);
        let numbers: Option<Vec<f64>> = fields.iter().map(|f| f.parse::<f64>().ok()).collect();
        let Some(numbers) = numbers else {
            // A header (or any other text line) before the data: learn column names from it.
            if rows.is_empty() {
                if let Some(cols) = header_columns(&fields) {
                    columns = Some(cols);
                }
                continue;
            }
            return Err(format!(
                "line {}: {line:?} is not a row of numbers",
                line_index + 1
            ));
        };
        let row = match columns {
            Some(cols) => {
                let get = |c: usize| {
                    numbers.get(c).copied().ok_or_else(|| {
                        format!(
                            "line {}: {} fields, the header puts the rotation in column {}",
                            line_index + 1,
                            numbers.len(),
                            c + 1
                        )
                    })
                };
                [get(cols[0])?, get(cols[1])?, get(cols[2])?]
            }
            None if numbers.len() >= 3 => {
                let n = numbers.len();
                [numbers[n - 3], numbers[n - 2], numbers[n - 1]]
            }
            None => {
                return Err(format!(
                    "line {}: {} values, a pose row needs 3 (x, y, z)",
                    line_index + 1,
                    numbers.len()
                ));
            }
        };
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_comments_and_leading_columns_are_tolerated() {
        let text = "# exported\nframe,time,rx,ry,rz\n0,0.0,0.1,0.2,0.3\n1,0.1,0.4,0.5,0.6\n";
        assert_eq!(
            parse_text(text).unwrap(),
            vec![[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]
        );
        let openface = "frame, pose_Rz, pose_Rx, pose_Ry\n1, 3, 1, 2\n";
        assert_eq!(parse_text(openface).unwrap(), vec![[1.0, 2.0, 3.0]]);
        let bare = "1 2 3\n4\t5\t6\n";
        assert_eq!(
            parse_text(bare).unwrap(),
            vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
        );
        let with_index = "7;1;2;3\n";
        assert_eq!(parse_text(with_index).unwrap(), vec![[1.0, 2.0, 3.0]]);
    }

    #[test]
    fn malformed_rows_name_the_line() {
        let e = parse_text("1,2,3\noops,2,3\n").unwrap_err();
        assert!(e.contains("line 2"), "{e}");
        let e = parse_text("1,2\n").unwrap_err();
        assert!(e.contains("line 1") && e.contains("needs 3"), "{e}");
    }
}
