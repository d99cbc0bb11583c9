//! [`FeatureConfig`]: the `[features]` section of a model config. It lives here, with the
//! backends it selects; `hava_model::config` re-exports it for the model config it is part
//! of (so hava-features does not depend on the model).

use hava_audio::align::WindowPlacement;
use serde::{Deserialize, Serialize};

/// The speech-content features stage 1 consumes: one window of `window` frames of `dim`
/// values per mesh frame, centred on that frame or `window_lead` frames after it.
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
    /// Mesh frames the window's centre sits after its frame (0: VOCA's centred window). A
    /// mouth that moves ahead of its sound (the synthetic corpus's viseme lead) is heard
    /// best by a window centred on the sound it prepares for. At most `window / 2`.
    pub window_lead: usize,
    /// Backend-specific settings (frame rate, model file, layer, ...), stored verbatim
    /// in checkpoints so a mismatch can be reported.
    pub settings: toml::Table,
}

impl FeatureConfig {
    /// Where each mesh frame's window sits (the model config checks `window_lead <= window / 2`).
    pub fn placement(&self) -> WindowPlacement {
        let centred = WindowPlacement::centred(self.window);
        WindowPlacement {
            back: centred.back.saturating_sub(self.window_lead),
            ..centred
        }
    }
}

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            backend: "deepspeech".into(),
            dim: 29,
            window: 16,
            window_lead: 0,
            settings: toml::Table::new(),
        }
    }
}
