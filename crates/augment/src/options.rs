//! What `hava augment-pose` is asked to do ([`AugmentOptions`]).

use std::path::PathBuf;

use hava_pose::{Boundary, GaussianSmoothing};

use crate::error::{AugmentError, Result};
use crate::format::{ImportOptions, PoseFormat};
use crate::plot::PlotMode;

/// Everything `hava augment-pose` needs.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentOptions {
    /// The dataset (any layout hava-data opens).
    pub data: PathBuf,
    /// The folder of pose tracks (or a single track file).
    pub poses: PathBuf,
    /// Where `poses_npy/` and `pose_plots/` are written; may be `data`.
    pub out: PathBuf,
    /// Format, track fps, Euler convention, OpenFace confidence cut, basis.
    pub import: ImportOptions,
    /// The smoothing applied after resampling (default: the paper's sigma 1, 29 taps).
    pub smoothing: GaussianSmoothing,
    pub plots: PlotMode,
    /// Report bad tracks in [`AugmentReport::failed`] and write the others, instead of
    /// failing the run on the first bad file.
    pub keep_going: bool,
}

impl AugmentOptions {
    /// Defaults: the paper's smoothing, contact sheets, stop at the first bad file.
    pub fn new(
        data: impl Into<PathBuf>,
        poses: impl Into<PathBuf>,
        format: PoseFormat,
        out: impl Into<PathBuf>,
    ) -> Self {
        AugmentOptions {
            data: data.into(),
            poses: poses.into(),
            out: out.into(),
            import: ImportOptions::new(format),
            smoothing: GaussianSmoothing::paper(),
            plots: PlotMode::default(),
            keep_going: false,
        }
    }

    /// Sets the Gaussian's sigma (frames) and window (odd number of taps); reflect boundary
    /// as scipy.ndimage.
    pub fn with_smoothing(mut self, sigma: f64, window: usize) -> Result<Self> {
        self.smoothing = GaussianSmoothing::new(sigma, window, Boundary::Reflect)
            .map_err(|e| AugmentError::InvalidOption(e.to_string()))?;
        Ok(self)
    }
}
