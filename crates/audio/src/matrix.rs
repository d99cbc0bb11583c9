//! A dense row-major `frames x dim` array of `f32`, the shape of every per-frame feature
//! sequence in this crate (log-mel spectrograms, interpolated features, windows).

use crate::{Error, Result};

/// Row-major `frames x dim` matrix: row `i` is the feature vector of frame `i`.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMatrix {
    frames: usize,
    dim: usize,
    data: Vec<f32>,
}

impl FrameMatrix {
    /// Wraps row-major data; `data.len()` must equal `frames * dim`.
    pub fn from_vec(frames: usize, dim: usize, data: Vec<f32>) -> Result<Self> {
        match frames.checked_mul(dim) {
            Some(len) if len == data.len() => Ok(Self { frames, dim, data }),
            _ => Err(Error::InvalidArgument(format!(
                "a {frames} x {dim} matrix needs {} values, got {}",
                frames.saturating_mul(dim),
                data.len()
            ))),
        }
    }

    /// An all-zero matrix.
    pub fn zeros(frames: usize, dim: usize) -> Self {
        Self {
            frames,
            dim,
            data: vec![0.0; frames * dim],
        }
    }

    /// Number of rows (frames).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of columns (feature dimension, e.g. mel bands).
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// `(frames, dim)`.
    pub fn shape(&self) -> (usize, usize) {
        (self.frames, self.dim)
    }

    /// Value at frame `frame`, column `col`; panics when out of range, like slice indexing.
    pub fn get(&self, frame: usize, col: usize) -> f32 {
        assert!(
            col < self.dim,
            "column {col} out of range for dim {}",
            self.dim
        );
        self.data[frame * self.dim + col]
    }

    /// Row `frame` as a slice; panics when out of range, like slice indexing.
    pub fn row(&self, frame: usize) -> &[f32] {
        &self.data[frame * self.dim..(frame + 1) * self.dim]
    }

    /// Mutable row `frame`.
    pub fn row_mut(&mut self, frame: usize) -> &mut [f32] {
        &mut self.data[frame * self.dim..(frame + 1) * self.dim]
    }

    /// Iterator over rows.
    pub fn rows(&self) -> impl ExactSizeIterator<Item = &[f32]> {
        // `max(1)` keeps chunks_exact valid for dim 0 (then there are no values anyway).
        self.data.chunks_exact(self.dim.max(1))
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// Consumes the matrix, returning its row-major values.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }
}
