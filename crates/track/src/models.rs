//! The three MediaPipe networks (converted to ONNX by `scripts/assets/convert_mediapipe.py`)
//! loaded with tract, and the geometry data; each takes and returns plain `f32` slices.

use std::path::{Path, PathBuf};

use tract_onnx::prelude::*;

use crate::error::{Result, TrackError};
use crate::geometry::Geometry;

/// File names inside the models folder (`assets/mediapipe/`).
pub const DETECTOR_FILE: &str = "face_detector.onnx";
pub const LANDMARKS_FILE: &str = "face_landmarks_detector.onnx";
pub const BLENDSHAPES_FILE: &str = "face_blendshapes.onnx";
pub const GEOMETRY_FILE: &str = "geometry.json";

type Plan = std::sync::Arc<TypedRunnableModel>;

/// One network: an optimised tract plan for a fixed input shape.
pub struct Network {
    path: PathBuf,
    plan: Plan,
    input_shape: Vec<usize>,
}

impl Network {
    pub fn load(path: &Path, input_shape: &[usize]) -> Result<Self> {
        let bad = |e: TractError| TrackError::Model {
            path: path.to_path_buf(),
            message: format!("not a usable ONNX model: {e}"),
        };
        if !path.is_file() {
            return Err(TrackError::Model {
                path: path.to_path_buf(),
                message: "missing (the models come with hava in assets/mediapipe/)".into(),
            });
        }
        let plan = tract_onnx::onnx()
            .model_for_path(path)
            .and_then(|m| m.with_input_fact(0, f32::fact(input_shape).into()))
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(bad)?;
        Ok(Self {
            path: path.to_path_buf(),
            plan,
            input_shape: input_shape.to_vec(),
        })
    }

    /// Runs on `input` (row-major in the input shape); every output flattened.
    pub fn run(&self, input: &[f32]) -> Result<Vec<Vec<f32>>> {
        let fail = |e: TractError| TrackError::Model {
            path: self.path.clone(),
            message: format!("inference failed: {e}"),
        };
        let tensor = Tensor::from_shape(&self.input_shape, input).map_err(fail)?;
        let outputs = self.plan.run(tvec!(tensor.into())).map_err(fail)?;
        outputs
            .iter()
            .map(|t| {
                Ok(t.to_plain_array_view::<f32>()
                    .map_err(fail)?
                    .iter()
                    .copied()
                    .collect())
            })
            .collect()
    }
}

/// Everything the tracker needs.
pub struct FaceModels {
    pub detector: Network,
    pub landmarks: Network,
    pub blendshapes: Network,
    pub geometry: Geometry,
}

impl FaceModels {
    /// Loads the models from `dir` (normally `assets/mediapipe/`).
    pub fn load(dir: &Path) -> Result<Self> {
        use crate::{blendshapes, detect, landmarks};
        Ok(Self {
            detector: Network::load(
                &dir.join(DETECTOR_FILE),
                &[1, detect::INPUT_SIZE, detect::INPUT_SIZE, 3],
            )?,
            landmarks: Network::load(
                &dir.join(LANDMARKS_FILE),
                &[1, landmarks::INPUT_SIZE, landmarks::INPUT_SIZE, 3],
            )?,
            blendshapes: Network::load(
                &dir.join(BLENDSHAPES_FILE),
                &[1, blendshapes::SUBSET.len(), 2],
            )?,
            geometry: Geometry::load(&dir.join(GEOMETRY_FILE))?,
        })
    }
}
