//! Shape checks and conversions of the arrays every layout stores (vertex frames,
//! templates, pose tracks).

use std::path::Path;

use hava_io::{NpyArray, NpyMmap};

use crate::error::{DataError, Result};
use crate::problem::{Problem, ProblemKind};

/// Opens a per-sequence vertex npy (`T x N*3` or `T x N x 3`) and checks its shape.
pub(crate) fn open_vertex_npy(path: &Path, vertices: usize) -> Result<NpyMmap> {
    let array = NpyMmap::open(path)?;
    let n = vertex_count_of_shape(array.shape()).map_err(|m| DataError::format(path, m))?;
    if n != vertices {
        return Err(DataError::format(
            path,
            format!("holds {n} vertices per frame, expected {vertices}"),
        ));
    }
    Ok(array)
}

/// Vertices per frame of a vertex array shaped `T x N*3` or `T x N x 3`.
pub(crate) fn vertex_count_of_shape(shape: &[usize]) -> std::result::Result<usize, String> {
    match shape {
        [_, cols] if cols % 3 == 0 => Ok(cols / 3),
        [_, n, 3] => Ok(*n),
        other => Err(format!(
            "vertex array of shape {other:?}: expected frames x (vertices*3) or frames x vertices x 3"
        )),
    }
}

/// Checks that a pose array is `frames x 3` rotation vectors.
pub(crate) fn check_pose_shape(shape: &[usize], frames: usize) -> std::result::Result<(), String> {
    match shape {
        [t, 3] if *t == frames => Ok(()),
        [t, 3] => Err(format!(
            "pose track has {t} frames but the sequence has {frames}"
        )),
        other => Err(format!(
            "pose track of shape {other:?}: expected frames x 3 rotation vectors"
        )),
    }
}

/// Converts a template array (`N x 3`, or `N*3` flat) to points; a descriptive error
/// otherwise.
pub(crate) fn template_points(
    array: &NpyArray,
    path: &Path,
    subject: &str,
) -> Result<Vec<[f32; 3]>> {
    let n = match array.shape() {
        [n, 3] => *n,
        [len] if len % 3 == 0 => len / 3,
        other => {
            return Err(DataError::format(
                path,
                format!("template of {subject} has shape {other:?}, expected (vertices, 3)"),
            ));
        }
    };
    let values = array.clone().into_c_order().to_f32_vec()?;
    Ok((0..n)
        .map(|i| [values[3 * i], values[3 * i + 1], values[3 * i + 2]])
        .collect())
}

/// The index of the first non-finite coordinate, if any.
pub(crate) fn first_non_finite(points: &[[f32; 3]]) -> Option<usize> {
    points.iter().position(|p| p.iter().any(|c| !c.is_finite()))
}

/// The problem with `subject`'s template (read from `path`) when a vertex is not finite:
/// the subject's sequences are then skipped.
pub(crate) fn non_finite_template(
    points: &[[f32; 3]],
    path: &Path,
    subject: &str,
) -> Option<Problem> {
    let i = first_non_finite(points)?;
    Some(
        Problem::new(
            ProblemKind::NonFinite,
            format!(
                "{}: template vertex {i} is {:?}; the subject's sequences are skipped",
                path.display(),
                points[i]
            ),
        )
        .subject(subject)
        .path(path),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertex_shapes_accept_flat_and_3d() {
        assert_eq!(vertex_count_of_shape(&[4, 15069]), Ok(5023));
        assert_eq!(vertex_count_of_shape(&[4, 5023, 3]), Ok(5023));
        assert!(vertex_count_of_shape(&[4, 7]).is_err());
        assert!(vertex_count_of_shape(&[4]).is_err());
    }
}
