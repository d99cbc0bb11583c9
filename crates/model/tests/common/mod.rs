//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::PathBuf;

use hava_model::{Device, ModelConfig, Tensor, Variant};

pub fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/model_parity")
}

pub fn load_fixture(name: &str) -> HashMap<String, Tensor> {
    let path = fixture_dir().join(name);
    candle_core::safetensors::load(&path, &Device::Cpu).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (run scripts/fixtures/torch/model_parity.py)",
            path.display()
        )
    })
}

pub fn tiny_config(variant: Variant) -> ModelConfig {
    let mut cfg = ModelConfig::load(&fixture_dir().join("tiny.toml")).expect("tiny.toml loads");
    cfg.variant = variant;
    cfg
}

/// CSR neighbour lists of an undirected edge list `(E, 2)`, each edge in both directions.
pub fn csr_from_edges(vertex_count: usize, edges: &[[u32; 2]]) -> (Vec<u32>, Vec<u32>) {
    let mut lists = vec![Vec::new(); vertex_count];
    for &[a, b] in edges {
        lists[a as usize].push(b);
        lists[b as usize].push(a);
    }
    let mut offsets = vec![0u32];
    let mut indices = Vec::new();
    for list in lists.iter_mut() {
        list.sort_unstable();
        indices.extend_from_slice(list);
        offsets.push(indices.len() as u32);
    }
    (offsets, indices)
}

pub fn edges_of(t: &Tensor) -> Vec<[u32; 2]> {
    t.to_dtype(candle_core::DType::I64)
        .unwrap()
        .to_vec2::<i64>()
        .unwrap()
        .into_iter()
        .map(|e| [e[0] as u32, e[1] as u32])
        .collect()
}

/// Asserts `a` and `b` have one shape and agree to `tol` relative to the reference's scale.
pub fn assert_close(what: &str, a: &Tensor, b: &Tensor, tol: f32) {
    assert_eq!(a.dims(), b.dims(), "{what}: shapes differ");
    let a = a.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let b = b.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let scale = b.iter().fold(1f32, |m, v| m.max(v.abs()));
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(
        worst <= tol * scale,
        "{what}: max difference {worst:e} > {:e}",
        tol * scale
    );
}

/// Deterministic pseudo-random values in [-1, 1) (xorshift), for inputs made in Rust.
pub use hava_rng::xorshift_symmetric as pseudo_random;

/// Overwrites every variable with pseudo-random values in [-scale, scale), so outputs
/// depend on every weight (fresh output layers start at zero).
pub fn randomise(varmap: &candle_nn::VarMap, seed: u64, scale: f32) {
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<_> = data.keys().cloned().collect();
    names.sort();
    for (i, name) in names.iter().enumerate() {
        let var = &data[name];
        let values: Vec<f32> = pseudo_random(var.elem_count(), seed + i as u64)
            .into_iter()
            .map(|v| v * scale)
            .collect();
        let t = Tensor::from_vec(values, var.shape(), var.device())
            .unwrap()
            .to_dtype(var.dtype())
            .unwrap();
        var.set(&t).unwrap();
    }
}
