//! Every format imports and matches the scipy reference of scripts/fixtures/pose_formats.py
//! (gaps slerped, relative, resampled to 60 fps, smoothed); repairs are counted; bad files
//! are clear errors naming the file.

mod common;

use common::{FORMATS, assert_close, expected, fixtures, import_options, manifest};
use hava_augment::{AugmentError, ImportOptions, PoseFormat, RepairCounts, read_track};
use hava_pose::GaussianSmoothing;

fn counts(v: &serde_json::Value) -> RepairCounts {
    let n = |k: &str| v[k].as_u64().unwrap() as usize;
    RepairCounts {
        missing: n("missing"),
        unsuccessful: n("unsuccessful"),
        low_confidence: n("low_confidence"),
        non_finite: n("non_finite"),
    }
}

#[test]
fn every_format_matches_the_scipy_reference() {
    let m = manifest();
    let mesh_fps = m["mesh_fps"].as_f64().unwrap();
    let mut checked = 0;
    for (folder, format) in FORMATS {
        let options = import_options(folder, format);
        for t in m[folder]["tracks"].as_array().unwrap() {
            let key = t["key"].as_str().unwrap();
            let path = fixtures()
                .join("tracks")
                .join(folder)
                .join(t["file"].as_str().unwrap());
            let imported = read_track(&path, &options).unwrap_or_else(|e| panic!("{e}"));
            let what = format!("{folder}/{key}");
            assert_eq!(
                imported.repaired,
                counts(&t["repaired"]),
                "{what}: repair counts"
            );
            assert_eq!(
                imported.track.len(),
                t["source_frames"].as_u64().unwrap() as usize,
                "{what}"
            );
            assert_eq!(
                imported.track.fps(),
                t["source_fps"].as_f64().unwrap(),
                "{what}: fps"
            );
            let frames = m["sequences"][key].as_u64().unwrap() as usize;
            let conformed = imported
                .conform(mesh_fps, frames, &GaussianSmoothing::paper())
                .unwrap();
            assert_eq!(
                conformed.raw.rotvecs()[0],
                [0.0; 3],
                "{what}: relative to frame 0"
            );
            assert_close(
                &format!("{what} raw"),
                conformed.raw.rotvecs(),
                &expected(folder, &format!("{key}_raw")),
                1e-9,
            );
            assert_close(
                &format!("{what} smoothed"),
                conformed.smoothed.rotvecs(),
                &expected(folder, &format!("{key}_smooth")),
                1e-9,
            );
            // The smoothing does something here (the tracks have jitter), so the test
            // would notice it missing.
            let change = |t: &hava_pose::PoseTrack| t.mean_abs_change();
            assert!(
                change(&conformed.smoothed) < change(&conformed.raw),
                "{what}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 12);
}

#[test]
fn smoothing_parameters_are_honoured() {
    let key = "FaceTalk_170725_00137_TA_sentence01";
    let options = import_options("openface", PoseFormat::OpenFace);
    let path = fixtures()
        .join("tracks/openface")
        .join(format!("{key}.csv"));
    let imported = read_track(&path, &options).unwrap();
    let smoothing = GaussianSmoothing::new(2.0, 9, hava_pose::Boundary::Reflect).unwrap();
    let conformed = imported.conform(60.0, 90, &smoothing).unwrap();
    assert_close(
        "sigma 2, 9 taps",
        conformed.smoothed.rotvecs(),
        &expected("openface", &format!("{key}_smooth_s2_w9")),
        1e-9,
    );
}

#[test]
fn a_transposed_mediapipe_file_is_recognised_as_column_major() {
    let key = "FaceTalk_170725_00137_TA_sentence03";
    let source = fixtures()
        .join("tracks/mediapipe")
        .join(format!("{key}.npy"));
    let array = hava_io::NpyArray::read(&source).unwrap();
    let values = array.to_f64_vec().unwrap();
    let transposed: Vec<f64> = values
        .chunks_exact(16)
        .flat_map(|m| (0..16).map(move |i| m[(i % 4) * 4 + i / 4]))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{key}.npy"));
    hava_io::npy::write_f64(&path, &[values.len() / 16, 16], &transposed).unwrap();
    let options = import_options("mediapipe", PoseFormat::MediaPipe);
    let conformed = read_track(&path, &options)
        .unwrap()
        .conform(60.0, 66, &GaussianSmoothing::paper())
        .unwrap();
    // The fixture is float32; the transposed copy is float64 of the same values.
    assert_close(
        "column-major",
        conformed.smoothed.rotvecs(),
        &expected("mediapipe", &format!("{key}_smooth")),
        1e-9,
    );
}

fn error_of(file: &str, format: PoseFormat, fps: Option<f64>) -> String {
    let path = fixtures().join("bad").join(file);
    let mut options = ImportOptions::new(format);
    options.fps = fps;
    let err = read_track(&path, &options).expect_err(file);
    let message = err.to_string();
    assert!(
        message.contains(&path.display().to_string()),
        "the error for {file} does not name the file: {message}"
    );
    assert!(!message.contains('\n'), "one line: {message}");
    message
}

#[test]
fn bad_files_are_clear_errors_naming_the_file() {
    use PoseFormat::*;
    let cases: [(&str, PoseFormat, Option<f64>, &str); 12] = [
        ("empty.csv", OpenFace, None, "empty file"),
        ("empty.csv", AxisAngle, Some(30.0), "no data rows"),
        ("header_only.csv", OpenFace, None, "no data rows"),
        (
            "missing_columns.csv",
            OpenFace,
            None,
            "missing OpenFace column(s) pose_Rz",
        ),
        (
            "all_invalid.csv",
            OpenFace,
            None,
            "no valid frame among 10 (invalid: 10 (10 unsuccessful))",
        ),
        (
            "bad_number.csv",
            OpenFace,
            None,
            "line 6, column \"pose_Rx\": \"abc\" is not a number",
        ),
        (
            "all_nan.npy",
            AxisAngle,
            Some(30.0),
            "no valid frame among 12",
        ),
        ("all_nan.npy", Deca, Some(25.0), "no valid frame among 12"),
        (
            "wrong_shape.npy",
            MediaPipe,
            Some(30.0),
            "expected (T, 4, 4) facial transformation matrices",
        ),
        (
            "wrong_shape.npy",
            Deca,
            Some(25.0),
            "expected a (T, 6) or (T, 3) array",
        ),
        (
            "wrong_width.csv",
            MediaPipe,
            Some(30.0),
            "line 1: 12 values, expected 16",
        ),
        (
            "not_affine.npy",
            MediaPipe,
            Some(30.0),
            "is not an affine transform",
        ),
    ];
    for (file, format, fps, needle) in cases {
        let message = error_of(file, format, fps);
        assert!(
            message.contains(needle),
            "{file} as {format}: {message:?} lacks {needle:?}"
        );
    }
}

#[test]
fn options_that_cannot_work_are_refused_before_reading() {
    let path = fixtures().join("tracks/deca/FaceTalk_170725_00137_TA_sentence02.npy");
    let err = read_track(&path, &ImportOptions::new(PoseFormat::Deca)).unwrap_err();
    assert!(matches!(err, AugmentError::InvalidOption(_)), "{err}");
    assert!(err.to_string().contains("--fps"));
    let mut euler = ImportOptions::new(PoseFormat::EulerDegrees);
    euler.fps = Some(24.0);
    assert!(
        read_track(&path, &euler)
            .unwrap_err()
            .to_string()
            .contains("--euler")
    );
    let mut bad_fps = ImportOptions::new(PoseFormat::Deca);
    bad_fps.fps = Some(f64::NAN);
    assert!(read_track(&path, &bad_fps).is_err());
}

#[test]
fn a_missing_file_is_an_error_naming_it() {
    let mut options = ImportOptions::new(PoseFormat::AxisAngle);
    options.fps = Some(30.0);
    for name in ["nope.csv", "nope.npy"] {
        let path = fixtures().join("bad").join(name);
        let message = read_track(&path, &options).unwrap_err().to_string();
        assert!(message.contains(&path.display().to_string()), "{message}");
    }
}
