//! DECA / EMOCA FLAME pose parameters: per frame 6 values, the global head rotation
//! (axis-angle, radians, in FLAME's frame, which is the mesh frame) then the jaw rotation
//! (ignored); 3 values are taken as the global rotation alone.
//!
//! Accepted per sequence:
//! - `<name>.npy`: a `(T, 6)` or `(T, 3)` array (also `(T, 1, 6)` / `(T, 1, 3)`, DECA's
//!   per-frame `(1, 6)` stacked), any float or integer dtype;
//! - `<name>.npz`: the same array under the name `pose` (or `pose_params`, `poses`, or the
//!   archive's only array);
//! - `<name>/`: a folder of per-frame files as DECA's and EMOCA's demos save them: files
//!   `*.npy`/`*.npz` whose stem is `pose` or ends in `_pose` (`000001_pose.npy`, or EMOCA's
//!   `000001_000/pose.npy` one folder down), each holding 6 or 3 values. Frames are numbered
//!   by the first number in each file's path below the folder; numbers that are skipped
//!   (no face detected) are gaps, and frames before the first number (counting from 1, or 0
//!   for 0-based numbering) are gaps too. A second file with the same number (a second
//!   face) is ignored. Without numbers, files are taken in name order with no gaps.
//!
//! Rows with NaN values are gaps.

use std::path::{Path, PathBuf};

use hava_io::{NpyArray, NpzReader};
use hava_pose::Rotation;

use crate::error::{AugmentError, Result};
use crate::sample::{FrameSample, RawTrack, check_grid_len, sample_from};

const NPZ_NAMES: [&str; 3] = ["pose", "pose_params", "poses"];

pub(crate) fn read(path: &Path, fps: f64) -> Result<RawTrack> {
    let samples = if path.is_dir() {
        read_frame_folder(path)?
    } else {
        let array = read_array(path)?;
        rows_of(path, &array)?
            .iter()
            .map(|row| {
                sample_from(&row[..3], || {
                    Rotation::from_rotvec([row[0], row[1], row[2]])
                })
            })
            .collect()
    };
    Ok(RawTrack { samples, fps })
}

fn read_array(path: &Path) -> Result<NpyArray> {
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    if !is_npz {
        return Ok(NpyArray::read(path)?);
    }
    let mut npz = NpzReader::open(path)?;
    let names = npz.names().to_vec();
    let name = NPZ_NAMES
        .iter()
        .find(|n| names.iter().any(|m| m == *n))
        .map(|n| n.to_string())
        .or_else(|| (names.len() == 1).then(|| names[0].clone()))
        .ok_or_else(|| {
            AugmentError::track(
                path,
                format!(
                    "no pose array in the archive (looked for {NPZ_NAMES:?}; it holds {names:?})"
                ),
            )
        })?;
    Ok(npz.read(&name)?)
}

/// The rows of a per-sequence array, each 3 or 6 values.
fn rows_of(path: &Path, array: &NpyArray) -> Result<Vec<Vec<f64>>> {
    let width = match array.shape() {
        [_, w @ (3 | 6)] | [_, 1, w @ (3 | 6)] => *w,
        shape => {
            return Err(AugmentError::track(
                path,
                format!(
                    "expected a (T, 6) or (T, 3) array of DECA pose parameters (global axis-angle, then jaw), got shape {shape:?}"
                ),
            ));
        }
    };
    let values = array.to_f64_vec()?;
    Ok(values.chunks_exact(width).map(<[f64]>::to_vec).collect())
}

fn is_pose_file(path: &Path) -> bool {
    let ext_ok = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy") || e.eq_ignore_ascii_case("npz"));
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    ext_ok && !stem.starts_with('.') && (stem == "pose" || stem.ends_with("_pose"))
}

fn list(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| AugmentError::io(dir, "list the folder", e))?;
    let mut out = Vec::new();
    for entry in entries {
        out.push(
            entry
                .map_err(|e| AugmentError::io(dir, "list the folder", e))?
                .path(),
        );
    }
    Ok(out)
}

fn read_frame_folder(dir: &Path) -> Result<Vec<FrameSample>> {
    let mut files = Vec::new();
    for entry in list(dir)? {
        if entry.is_dir() {
            files.extend(
                list(&entry)?
                    .into_iter()
                    .filter(|p| p.is_file() && is_pose_file(p)),
            );
        } else if is_pose_file(&entry) {
            files.push(entry);
        }
    }
    if files.is_empty() {
        return Err(AugmentError::track(
            dir,
            "no per-frame pose files in the folder (expected *_pose.npy or */pose.npy files)",
        ));
    }
    let relative = |p: &Path| {
        p.strip_prefix(dir)
            .unwrap_or(p)
            .to_string_lossy()
            .into_owned()
    };
    files.sort_by_key(|p| natural_key(&relative(p)));
    let numbers: Option<Vec<u64>> = files.iter().map(|p| first_number(&relative(p))).collect();
    let frames: Vec<(usize, &PathBuf)> = match numbers {
        Some(numbers) => {
            let base = numbers.iter().copied().min().unwrap_or(0).min(1);
            let mut seen = std::collections::BTreeMap::new();
            for (n, p) in numbers.iter().zip(&files) {
                seen.entry(n - base).or_insert(p);
            }
            let grid_len = seen.keys().next_back().map_or(0, |&k| k + 1);
            check_grid_len(
                dir,
                usize::try_from(grid_len).unwrap_or(usize::MAX),
                seen.len(),
            )?;
            seen.into_iter().map(|(k, p)| (k as usize, p)).collect()
        }
        None => files.iter().enumerate().collect(),
    };
    let grid_len = frames.last().map_or(0, |(k, _)| k + 1);
    let mut samples = vec![FrameSample::Missing; grid_len];
    for (k, file) in frames {
        let array = read_array(file)?;
        let values = array.to_f64_vec()?;
        if !matches!(values.len(), 3 | 6) {
            return Err(AugmentError::track(
                file,
                format!(
                    "expected 6 (or 3) DECA pose parameters for one frame, got shape {:?}",
                    array.shape()
                ),
            ));
        }
        samples[k] = sample_from(&values[..3], || {
            Rotation::from_rotvec([values[0], values[1], values[2]])
        });
    }
    Ok(samples)
}

/// The first run of ASCII digits in `s` (`000012_pose.npy` -> 12); `None` when there is none
/// or it does not fit.
fn first_number(s: &str) -> Option<u64> {
    let start = s.find(|c: char| c.is_ascii_digit())?;
    let digits: String = s[start..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().ok()
}

/// Sorts `frame2` before `frame10`.
fn natural_key(s: &str) -> Vec<(String, u64)> {
    let mut out = Vec::new();
    let mut text = String::new();
    let mut chars = s.chars().peekable();
    while let Some(&c) = chars.peek() {
        if c.is_ascii_digit() {
            let digits: String =
                std::iter::from_fn(|| chars.next_if(char::is_ascii_digit)).collect();
            out.push((
                std::mem::take(&mut text),
                digits.parse().unwrap_or(u64::MAX),
            ));
        } else {
            text.push(c);
            chars.next();
        }
    }
    out.push((text, 0));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_numbers_and_natural_order() {
        assert_eq!(first_number("000012_pose.npy"), Some(12));
        assert_eq!(first_number("000003_001/pose.npy"), Some(3));
        assert_eq!(first_number("pose.npy"), None);
        let mut names = vec!["f10_pose.npy", "f2_pose.npy", "f1_pose.npy"];
        names.sort_by_key(|n| natural_key(n));
        assert_eq!(names, ["f1_pose.npy", "f2_pose.npy", "f10_pose.npy"]);
    }

    #[test]
    fn only_pose_files_are_frames() {
        assert!(is_pose_file(Path::new("a/000001_pose.npy")));
        assert!(is_pose_file(Path::new("a/000001_000/pose.npz")));
        assert!(!is_pose_file(Path::new("a/000001_exp.npy")));
        assert!(!is_pose_file(Path::new("a/000001_pose.txt")));
    }
}
