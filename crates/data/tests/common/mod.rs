//! Shared helpers: the fixture folders and the manifest scripts/fixtures/datasets.py wrote.

#![allow(dead_code)]

use std::path::PathBuf;

use serde_json::Value;

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/datasets")
        .join(name)
}

pub fn manifest() -> Value {
    let path = fixture("manifest.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run scripts/fixtures/datasets.py)", path.display()));
    serde_json::from_str(&text).expect("manifest is JSON")
}

pub fn f32s(value: &Value) -> Vec<f32> {
    value
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_f64().expect("number") as f32)
        .collect()
}

pub fn strings(value: &Value) -> Vec<String> {
    value
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_str().expect("string").to_owned())
        .collect()
}

pub fn flatten(points: &[[f32; 3]]) -> Vec<f32> {
    points.iter().flatten().copied().collect()
}
