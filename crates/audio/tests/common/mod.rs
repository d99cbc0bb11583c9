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
    hava_testkit::shared_asset("speech").join(name)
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
        let path = hava_testkit::shared_asset_or_skip("speech/faceformer_test.wav", "speech")?;
        return Some(hava_audio::decode::load(&path).unwrap().samples);
    }
    Some(read_npy(&librosa_fixtures().join(format!("{name}.npy"))).1)
}

/// Largest difference, in f64.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    hava_testkit::max_abs_diff_f64(a, b)
}
