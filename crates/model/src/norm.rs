//! Input normalisation shared by stage 1 (speech features) and stage 2 (log-mel): per
//! channel `(x - mean) / std` with constants computed from the training corpus and stored in
//! the checkpoint next to the module's weights (`input_norm.{mean,std}`). Never trained.

use candle_core::Tensor;
use candle_nn::VarBuilder;

use crate::error::{ModelError, Result};

/// Names of the input statistics under a module's path (`psm.input_norm.*`, and stage 1's
/// `input_norm.*` at the root).
pub const INPUT_MEAN: &str = "input_norm.mean";
/// The path segment every input statistic lives under.
pub const INPUT_NORM_PATH: &str = "input_norm.";
pub const INPUT_STD: &str = "input_norm.std";

/// Smallest standard deviation a band is divided by (a constant band stays finite).
pub const MIN_INPUT_STD: f32 = 1e-3;

/// Per-channel mean and standard deviation of input rows (log-mel bands, speech-feature
/// dimensions), as the input normalisations store them, accumulated (in f64) a block of
/// rows at a time so a corpus never has to be in memory at once.
#[derive(Debug, Clone)]
pub struct InputStatistics {
    n: usize,
    sum: Vec<f64>,
    sq: Vec<f64>,
}

impl InputStatistics {
    /// No rows yet, `mels` bands.
    pub fn new(mels: usize) -> Self {
        Self {
            n: 0,
            sum: vec![0.0; mels],
            sq: vec![0.0; mels],
        }
    }

    /// Adds `rows` (whole rows of `mels` values, row after row).
    pub fn add(&mut self, rows: &[f32]) {
        let m = self.sum.len();
        for row in rows.chunks_exact(m) {
            for ((s, q), &v) in self.sum.iter_mut().zip(&mut self.sq).zip(row) {
                *s += f64::from(v);
                *q += f64::from(v) * f64::from(v);
            }
            self.n += 1;
        }
    }

    /// `(mean, std)` per band (population std, at least [`MIN_INPUT_STD`]); `None` when no
    /// row was added.
    pub fn finish(&self) -> Option<(Vec<f32>, Vec<f32>)> {
        if self.n == 0 {
            return None;
        }
        let n = self.n as f64;
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        let std = self
            .sq
            .iter()
            .zip(&mean)
            .map(|(q, mu)| ((q / n - mu * mu).max(0.0).sqrt() as f32).max(MIN_INPUT_STD))
            .collect();
        Some((mean.iter().map(|&v| v as f32).collect(), std))
    }
}

/// `(x - mean) / std` per channel, shapes `(1, 1, M)`; detached from any training variable.
#[derive(Debug, Clone)]
pub(crate) struct InputNorm {
    mean: Tensor,
    inv_std: Tensor,
}

impl InputNorm {
    /// The statistics under `vb` (`dim` values each), `None` when `vb` holds none.
    pub(crate) fn load(mels: usize, vb: &VarBuilder) -> Result<Option<Self>> {
        if !vb.contains_tensor(INPUT_MEAN) {
            return Ok(None);
        }
        let mean = vb.get(mels, INPUT_MEAN)?.detach();
        let std = vb.get(mels, INPUT_STD)?.detach();
        let values = std.to_vec1::<f32>()?;
        if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(ModelError::Input(format!(
                "{}{INPUT_STD} holds {v}; every channel's standard deviation must be positive",
                match vb.prefix() {
                    p if p.is_empty() => p,
                    p => p + ".",
                }
            )));
        }
        Ok(Some(Self {
            mean: mean.reshape((1, 1, mels))?,
            inv_std: std.recip()?.reshape((1, 1, mels))?,
        }))
    }

    /// `x (B, T, dim)` normalised.
    pub(crate) fn apply(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.broadcast_sub(&self.mean)?.broadcast_mul(&self.inv_std)?)
    }
}
