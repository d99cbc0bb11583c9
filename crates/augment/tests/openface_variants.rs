//! OpenFace files derived from the fixture in ways real ones differ (no `frame` column, a
//! second face, absurd frame numbers, rows out of order) import to the same scipy reference
//! or fail clearly.

mod common;

use std::path::{Path, PathBuf};

use common::{assert_close, expected, fixtures, import_options};
use hava_augment::{PoseFormat, read_track};
use hava_pose::GaussianSmoothing;

const KEY: &str = "FaceTalk_170725_00137_TA_sentence01";
const FRAMES: usize = 90;

fn fixture_lines() -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(
        fixtures()
            .join("tracks/openface")
            .join(format!("{KEY}.csv")),
    )
    .unwrap();
    text.lines()
        .map(|l| l.split(", ").map(str::to_string).collect())
        .collect()
}

fn write(dir: &Path, name: &str, lines: &[Vec<String>]) -> PathBuf {
    let path = dir.join(name);
    let text: String = lines.iter().map(|l| l.join(", ") + "\n").collect();
    std::fs::write(&path, text).unwrap();
    path
}

fn smoothed(path: &Path) -> Result<Vec<[f64; 3]>, String> {
    let options = import_options("openface", PoseFormat::OpenFace);
    let imported = read_track(path, &options).map_err(|e| e.to_string())?;
    let conformed = imported
        .conform(60.0, FRAMES, &GaussianSmoothing::paper())
        .unwrap();
    Ok(conformed.smoothed.rotvecs().to_vec())
}

fn column(lines: &[Vec<String>], name: &str) -> usize {
    lines[0].iter().position(|c| c.trim() == name).unwrap()
}

#[test]
fn without_a_frame_column_timestamps_place_the_rows() {
    let dir = tempfile::tempdir().unwrap();
    let mut lines = fixture_lines();
    let frame = column(&lines, "frame");
    for l in &mut lines {
        l.remove(frame);
    }
    let path = write(dir.path(), "no_frame.csv", &lines);
    let options = import_options("openface", PoseFormat::OpenFace);
    let imported = read_track(&path, &options).unwrap();
    // Dropped rows are found from the timestamps too; the median step gives 30 fps.
    assert_eq!(imported.track.fps(), 30.0);
    assert_eq!(imported.repaired.missing, 3);
    assert_close(
        "timestamps only",
        &smoothed(&path).unwrap(),
        &expected("openface", &format!("{KEY}_smooth")),
        1e-9,
    );
}

#[test]
fn a_second_face_is_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let mut lines = fixture_lines();
    let face = column(&lines, "face_id");
    let rx = column(&lines, "pose_Rx");
    let mut with_second = vec![lines.remove(0)];
    for l in lines {
        let mut other = l.clone();
        other[face] = "1".into();
        other[rx] = "1.5".into();
        with_second.push(l);
        with_second.push(other);
    }
    // Rows of one frame are adjacent, as FaceLandmarkVidMulti writes them.
    let path = write(dir.path(), "two_faces.csv", &with_second);
    assert_close(
        "two faces",
        &smoothed(&path).unwrap(),
        &expected("openface", &format!("{KEY}_smooth")),
        1e-9,
    );
}

#[test]
fn absurd_or_unordered_frame_numbers_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let lines = fixture_lines();
    let frame = column(&lines, "frame");

    let mut absurd = lines.clone();
    absurd[5][frame] = "1000000000000".into();
    absurd.truncate(6);
    let path = write(dir.path(), "absurd.csv", &absurd);
    let message = smoothed(&path).unwrap_err();
    assert!(
        message.starts_with(&path.display().to_string()),
        "{message}"
    );
    assert!(message.contains("mostly gaps"), "{message}");

    let mut swapped = lines.clone();
    swapped.swap(3, 4);
    let path = write(dir.path(), "swapped.csv", &swapped);
    let message = smoothed(&path).unwrap_err();
    assert!(
        message.contains("line 5: frame 3 does not come after 4"),
        "{message}"
    );

    let mut fractional = lines.clone();
    fractional[2][frame] = "1.5".into();
    let path = write(dir.path(), "fractional.csv", &fractional);
    assert!(
        smoothed(&path)
            .unwrap_err()
            .contains("is not a frame number")
    );

    let mut short = lines;
    short[7].pop();
    let path = write(dir.path(), "short.csv", &short);
    assert!(smoothed(&path).unwrap_err().contains("line 8:"));
}
