//! Shared helpers for the integration tests: fixture paths and JSON array decoding.

#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};

use serde_json::Value;

pub fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/mesh_formats")
}

pub fn fixture(name: &str) -> PathBuf {
    fixture_dir().join(name)
}

pub fn read_json(name: &str) -> Value {
    let text = std::fs::read_to_string(fixture(name))
        .unwrap_or_else(|e| panic!("{name}: {e} (run scripts/fixtures/mesh_formats.py)"));
    serde_json::from_str(&text).unwrap()
}

/// The FLAME template in shared/assets, or `None` (with a loud message) when absent.
pub fn flame_path() -> Option<PathBuf> {
    hava_testkit::shared_asset_or_skip("flame/FLAME_sample.ply", "FLAME template")
}

pub fn f32_rows<const N: usize>(value: &Value) -> Vec<[f32; N]> {
    value
        .as_array()
        .unwrap()
        .iter()
        .map(|row| {
            let row = row.as_array().unwrap();
            assert_eq!(row.len(), N);
            std::array::from_fn(|k| row[k].as_f64().unwrap() as f32)
        })
        .collect()
}

pub fn u32_rows<const N: usize>(value: &Value) -> Vec<[u32; N]> {
    value
        .as_array()
        .unwrap()
        .iter()
        .map(|row| {
            let row = row.as_array().unwrap();
            assert_eq!(row.len(), N);
            std::array::from_fn(|k| u32::try_from(row[k].as_u64().unwrap()).unwrap())
        })
        .collect()
}

pub fn f64_list(value: &Value) -> Vec<f64> {
    value
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}
