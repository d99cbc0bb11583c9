//! [`FeatureConfig`]: the `[features]` section of a model config. It lives here, with the
//! backends it selects; `hava_model::config` re-exports it for the model config it is part
//! of (so hava-features does not depend on the model).

use serde::{Deserialize, Serialize};

/// The speech-content features stage 1 consumes: one window of `window` frames of `dim`
/// values per mesh frame, centred on that frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeatureConfig {
    /// Name of the feature extractor (e.g. "deepspeech", "whisper-base"). A checkpoint
    /// only runs on features from the backend it was trained with.
    pub backend: String,
    /// Values per feature frame (DeepSpeech logits: 29; whisper-base encoder: 512).
    pub dim: usize,
    /// Frames per window (W), centred on the mesh frame.
    pub window: usize,
    /// Backend-specific settings (frame rate, model file, layer, ...), stored verbatim
    /// in checkpoints so a mismatch can be reported.
    pub settings: toml::Table,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            backend: "deepspeech".into(),
            dim: 29,
            window: 16,
            settings: toml::Table::new(),
        }
    }
}
