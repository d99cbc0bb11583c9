//! Plain pose tracks: per frame 3 values, either a rotation vector (axis-angle, radians) or
//! Euler angles in degrees in a stated convention ([`hava_pose::EulerConvention`], scipy's
//! notation), at a stated frame rate, taken in the mesh frame as given.
//!
//! Accepted per sequence: `<name>.npy` of shape `(T, 3)`, or a CSV/text file of pose rows by
//! hava-pose's rules ([`hava_pose::file`]: comma-, semicolon- or whitespace-separated, header
//! lines naming the columns or not, leading frame/time columns, as `np.savetxt` or pandas
//! write). Rows with NaN or empty values are gaps.

use std::path::Path;

use hava_io::NpyArray;
use hava_pose::{EulerConvention, Rotation};

use crate::error::{AugmentError, Result};
use crate::sample::{RawTrack, sample_from};
use crate::text::{read_text, rotation_rows};

/// `euler`: `None` for rotation vectors, else the Euler convention (angles in degrees).
pub(crate) fn read(path: &Path, fps: f64, euler: Option<EulerConvention>) -> Result<RawTrack> {
    let what = if euler.is_some() {
        "Euler angles in degrees"
    } else {
        "rotation-vector components"
    };
    let is_npy = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let rows: Vec<[f64; 3]> = if is_npy {
        let array = NpyArray::read(path)?;
        if !matches!(array.shape(), [_, 3]) {
            return Err(AugmentError::track(
                path,
                format!(
                    "expected a (T, 3) array of {what}, got shape {:?}",
                    array.shape()
                ),
            ));
        }
        array
            .to_f64_vec()?
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect()
    } else {
        rotation_rows(path, &read_text(path)?, what)?
    };
    let samples = rows
        .iter()
        .map(|&v| {
            sample_from(&v, || match euler {
                Some(convention) => Rotation::from_euler_degrees(convention, v),
                None => Rotation::from_rotvec(v),
            })
        })
        .collect();
    Ok(RawTrack { samples, fps })
}
