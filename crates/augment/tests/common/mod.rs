//! Paths into the fixtures of scripts/fixtures/pose_formats.py and helpers to compare with
//! its scipy references.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};

use hava_augment::{ImportOptions, PoseFormat};
use hava_pose::EulerConvention;
use serde_json::Value;

pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/pose_formats")
}

pub fn manifest() -> Value {
    let text = std::fs::read_to_string(fixtures().join("manifest.json")).expect("manifest.json");
    serde_json::from_str(&text).expect("valid manifest")
}

/// The fixture folder names, in the manifest's keys, and their formats.
pub const FORMATS: [(&str, PoseFormat); 5] = [
    ("openface", PoseFormat::OpenFace),
    ("deca", PoseFormat::Deca),
    ("mediapipe", PoseFormat::MediaPipe),
    ("rotvec", PoseFormat::AxisAngle),
    ("euler", PoseFormat::EulerDegrees),
];

/// The import options the script's manifest states for a fixture folder.
pub fn import_options(folder: &str, format: PoseFormat) -> ImportOptions {
    let m = manifest();
    let options = &m[folder]["options"];
    let mut import = ImportOptions::new(format);
    import.fps = options["fps"].as_f64();
    import.euler = options["euler"]
        .as_str()
        .map(|s| EulerConvention::parse(s).expect("valid convention"));
    import.min_confidence = m["openface_min_confidence"].as_f64().unwrap();
    import
}

/// A T x 3 float64 reference.
pub fn expected(folder: &str, name: &str) -> Vec<[f64; 3]> {
    let path = fixtures()
        .join("expected")
        .join(folder)
        .join(format!("{name}.npy"));
    let array = hava_io::NpyArray::read(&path).expect("expected array");
    assert_eq!(array.shape()[1], 3);
    array
        .to_f64_vec()
        .unwrap()
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

pub fn assert_close(what: &str, actual: &[[f64; 3]], expected: &[[f64; 3]], tol: f64) {
    assert_eq!(actual.len(), expected.len(), "{what}: frame count");
    let mut worst = 0.0f64;
    for (a, e) in actual.iter().zip(expected) {
        for c in 0..3 {
            worst = worst.max((a[c] - e[c]).abs());
        }
    }
    assert!(
        worst <= tol,
        "{what}: max abs difference {worst:e} > {tol:e}"
    );
}

/// Copies a folder tree (the fixture dataset) so a test can write into it.
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}
