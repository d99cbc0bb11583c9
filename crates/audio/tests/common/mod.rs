//! Shared helpers for the integration tests: fixture paths, manifests, .npy references.

#![allow(dead_code)] // each test binary uses a subset

use std::path::{Path, PathBuf};

use hava_io::npy::NpyArray;

pub fn crate_dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

pub fn librosa_fixtures() -> PathBuf {
    crate_dir().join("tests/fixtures/librosa_mel")
}

pub fn speech_asset(name: &str) -> PathBuf {
    crate_dir().join("../../../shared/assets/speech").join(name)
}

pub fn manifest(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// (shape, values as f32) of a .npy file.
pub fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let array = NpyArray::read(path).unwrap_or_else(|e| panic!("{e}"));
    (array.shape().to_vec(), array.to_f32_vec().unwrap())
}

/// A named test signal: a generated one from the librosa_mel fixtures, or `faceformer`, the
/// speech asset decoded by hava-audio (None when the asset is absent).
pub fn signal(name: &str) -> Option<Vec<f32>> {
    if name == "faceformer" {
        let path = speech_asset("faceformer_test.wav");
        if !path.exists() {
            eprintln!("SKIPPED: {} not found", path.display());
            return None;
        }
        return Some(hava_audio::decode::load(&path).unwrap().samples);
    }
    Some(read_npy(&librosa_fixtures().join(format!("{name}.npy"))).1)
}

pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).abs())
        .fold(0.0, f64::max)
}
