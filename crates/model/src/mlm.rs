//! Mesh local module (MLM): a fixed Fourier embedding of each vertex's index.
//!
//! The index i of N vertices is normalised to x = 2 i / (N - 1) - 1 in [-1, 1] (x = 0 for a
//! single vertex). The embedding is `[x, sin(2^0 pi x) .. sin(2^(F-1) pi x),
//! cos(2^0 pi x) .. cos(2^(F-1) pi x)]`: octave-spaced frequencies (NeRF's positional
//! encoding), so the lowest separates the two halves of the mesh and the highest differs
//! between neighbouring indices. With F = 20 that is the paper's 41 dims. It is computed
//! in f64 (2^19 pi x needs it) and has no weights.

use candle_core::{Device, Tensor};

use crate::error::Result;

/// The `(N, 2F + 1)` embedding, as f32.
pub fn fourier_embedding(
    vertex_count: usize,
    frequencies: usize,
    device: &Device,
) -> Result<Tensor> {
    let dim = 2 * frequencies + 1;
    let mut data = Vec::with_capacity(vertex_count * dim);
    for i in 0..vertex_count {
        let x = if vertex_count > 1 {
            2.0 * i as f64 / (vertex_count - 1) as f64 - 1.0
        } else {
            0.0
        };
        data.push(x as f32);
        let angles = (0..frequencies).map(|k| 2f64.powi(k as i32) * std::f64::consts::PI * x);
        data.extend(angles.clone().map(|a| a.sin() as f32));
        data.extend(angles.map(|a| a.cos() as f32));
    }
    Ok(Tensor::from_vec(data, (vertex_count, dim), device)?)
}
