//! The speech-content backend an experiment uses, and why.

use serde::Serialize;

use crate::error::{ExperimentError, Result};
use crate::options::ExperimentOptions;

/// The speech-content backend chosen, and why.
#[derive(Debug, Clone, Serialize)]
pub struct FeatureChoice {
    pub backend: String,
    pub dim: usize,
    /// Set when the default could not be used.
    pub note: Option<String>,
}

/// Chooses the backend: the one asked for, else Whisper base when `hava setup` installed
/// it, else (quick runs only) log-mel.
pub fn choose_features(options: &ExperimentOptions) -> Result<FeatureChoice> {
    let whisper_dir = hava_features::setup::whisper_base_dir(
        &hava_features::setup::resolve_cache_dir(options.cache_dir.as_deref())?,
    );
    let whisper_ok = hava_features::setup::installed(&whisper_dir).is_some();
    let (backend, note) = match options.features.as_deref() {
        Some(name @ ("whisper-base" | "log-mel")) => {
            if name == "whisper-base" && !whisper_ok {
                return Err(ExperimentError::Options(format!(
                    "the Whisper base weights are not installed in {}: run `hava setup`, or choose log-mel features",
                    whisper_dir.display()
                )));
            }
            (name.to_string(), None)
        }
        Some(other) => {
            return Err(ExperimentError::Options(format!(
                "feature backend '{other}': the experiment computes whisper-base or log-mel"
            )));
        }
        None if whisper_ok => ("whisper-base".to_string(), None),
        None if options.quick => (
            "log-mel".to_string(),
            Some(format!(
                "the Whisper base weights are not installed in {} (`hava setup`), so this quick run used log-mel features instead of the project's speech-content backend",
                whisper_dir.display()
            )),
        ),
        None => {
            return Err(ExperimentError::Options(format!(
                "the Whisper base weights are not installed in {}: run `hava setup` (or pass log-mel features, or --quick)",
                whisper_dir.display()
            )));
        }
    };
    let dim = hava_features::default_dim(&backend).ok_or_else(|| {
        ExperimentError::Options(format!("backend '{backend}' has no default width"))
    })?;
    Ok(FeatureChoice { backend, dim, note })
}
