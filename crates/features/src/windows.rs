//! The stage-1 input: for every mesh frame, a window of `W` speech-feature frames centred on
//! it, after VOCA's linear interpolation from the feature rate to the mesh rate
//! (`hava_audio::align`). Packed as one `(T, W, D)` array.

use candle_core::{Device, Tensor};
use hava_audio::FrameMatrix;
use hava_audio::align::WindowPlacement;

use crate::error::{Error, Result};

/// `frames x window x dim` values, row-major: window `i` is mesh frame `i`'s input.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureWindows {
    pub frames: usize,
    pub window: usize,
    pub dim: usize,
    pub data: Vec<f32>,
}

impl FeatureWindows {
    /// Window `i` as `window * dim` values.
    pub fn window_values(&self, i: usize) -> &[f32] {
        let len = self.window * self.dim;
        &self.data[i * len..(i + 1) * len]
    }

    /// The `(T, W, D)` f32 tensor `hava_model::Stage1` takes.
    pub fn to_tensor(&self, device: &Device) -> Result<Tensor> {
        Ok(Tensor::from_slice(
            &self.data,
            (self.frames, self.window, self.dim),
            device,
        )?)
    }

    /// Frames `range` only, as a `(len, W, D)` tensor (a training batch).
    pub fn batch_tensor(&self, range: std::ops::Range<usize>, device: &Device) -> Result<Tensor> {
        if range.start > range.end || range.end > self.frames {
            return Err(Error::Input(format!(
                "frames {range:?} out of range for {} windows",
                self.frames
            )));
        }
        let len = self.window * self.dim;
        Ok(Tensor::from_slice(
            &self.data[range.start * len..range.end * len],
            (range.len(), self.window, self.dim),
            device,
        )?)
    }
}

/// Interpolates `features` (at `feature_fps`) to `mesh_fps`, forcing `mesh_frames` rows when
/// given (a dataset sequence's length), and cuts one window per frame, placed as `placement`
/// says (a bare length: centred on it; a model's is `FeatureConfig::placement`).
pub fn mesh_windows(
    features: &FrameMatrix,
    feature_fps: f64,
    mesh_fps: f64,
    mesh_frames: Option<usize>,
    placement: impl Into<WindowPlacement>,
) -> Result<FeatureWindows> {
    let placement = placement.into();
    let window = placement.window;
    let windows = hava_audio::align::mesh_frame_windows(
        features,
        feature_fps,
        mesh_fps,
        mesh_frames,
        placement,
    )?;
    let dim = features.dim();
    let mut data = Vec::with_capacity(windows.len() * window * dim);
    for w in &windows {
        data.extend_from_slice(w.as_slice());
    }
    Ok(FeatureWindows {
        frames: windows.len(),
        window,
        dim,
        data,
    })
}
