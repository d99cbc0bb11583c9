//! MediaPipe facial transformation matrices (Face Landmarker's
//! `facial_transformation_matrixes`, the face geometry module's pose transform): per frame a
//! 4 x 4 similarity from the canonical face model to MediaPipe's metric camera space (y up,
//! looking along -z, like the mesh frame), with a uniform scale and a translation. The
//! rotation is extracted with [`hava_pose::Similarity::from_matrix4`]; scale and translation
//! are discarded.
//!
//! Accepted per sequence: `<name>.npy` of shape `(T, 4, 4)` or `(T, 16)`, or a CSV of 16
//! values per row (an optional header line). Values are row-major (`m[row][col]`, as the
//! Python API's numpy arrays print). A file whose matrices have the translation in the
//! bottom row, i.e. were flattened column-major as MediaPipe's `MatrixData` stores them, is
//! recognised by its last column `[0, 0, 0, 1]` and transposed. Rows with NaN values or an
//! all-zero matrix (no face) are gaps.

use std::path::Path;

use hava_io::NpyArray;
use hava_pose::{Matrix4, Similarity};

use crate::error::{AugmentError, Result};
use crate::sample::{FrameSample, RawTrack};
use crate::text::{numeric_rows, read_text};

pub(crate) fn read(path: &Path, fps: f64) -> Result<RawTrack> {
    let rows = if is_npy(path) {
        let array = NpyArray::read(path)?;
        match array.shape() {
            [_, 4, 4] | [_, 16] => {}
            shape => {
                return Err(AugmentError::track(
                    path,
                    format!(
                        "expected (T, 4, 4) facial transformation matrices or (T, 16) row-major values, got shape {shape:?}"
                    ),
                ));
            }
        }
        let values = array.to_f64_vec()?;
        values.chunks_exact(16).map(<[f64]>::to_vec).collect()
    } else {
        numeric_rows(
            path,
            &read_text(path)?,
            16,
            "a 4 x 4 facial transformation matrix, row-major",
        )?
    };
    let matrices: Vec<Option<Matrix4>> = rows
        .iter()
        .map(|r| {
            (r.iter().all(|v| v.is_finite()))
                .then(|| std::array::from_fn(|i| std::array::from_fn(|j| r[4 * i + j])))
        })
        .collect();
    let is_blank = |m: &Matrix4| m.iter().flatten().all(|&v| v == 0.0);
    let transpose = match matrices.iter().flatten().find(|m| !is_blank(m)) {
        Some(m) => column_major(path, m)?,
        None => false,
    };
    let mut samples = Vec::with_capacity(matrices.len());
    for (i, m) in matrices.into_iter().enumerate() {
        let sample = match m {
            None => FrameSample::NonFinite,
            Some(m) if is_blank(&m) => FrameSample::Missing,
            Some(m) => {
                let m = if transpose { transposed(&m) } else { m };
                let similarity = Similarity::from_matrix4(m)
                    .map_err(|e| AugmentError::track(path, format!("frame {i}: {e}")))?;
                FrameSample::Valid(similarity.rotation)
            }
        };
        samples.push(sample);
    }
    Ok(RawTrack { samples, fps })
}

fn is_npy(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"))
}

fn is_unit_row(v: [f64; 4]) -> bool {
    v[0].abs() < 1e-6 && v[1].abs() < 1e-6 && v[2].abs() < 1e-6 && (v[3] - 1.0).abs() < 1e-6
}

/// Whether the file's matrices are column-major, judged by its first matrix.
fn column_major(path: &Path, m: &Matrix4) -> Result<bool> {
    if is_unit_row(m[3]) {
        return Ok(false);
    }
    if is_unit_row([m[0][3], m[1][3], m[2][3], m[3][3]]) {
        return Ok(true);
    }
    Err(AugmentError::track(
        path,
        format!(
            "the first matrix {m:?} is not an affine transform: neither its bottom row nor its last column is [0, 0, 0, 1]"
        ),
    ))
}

fn transposed(m: &Matrix4) -> Matrix4 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}
