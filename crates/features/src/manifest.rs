//! `features.json`: what produced the arrays of a feature folder. Written by
//! [`crate::precompute`], checked by the backends that read such a folder.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::speech::SpeechFeatures;

/// Name of the manifest in a feature folder.
pub const MANIFEST_FILE: &str = "features.json";

/// What produced the arrays of a feature folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureManifest {
    pub backend: String,
    pub dim: usize,
    pub fps: f64,
    pub settings: serde_json::Value,
}

impl FeatureManifest {
    /// The manifest `features` would write.
    pub fn of(features: &dyn SpeechFeatures) -> Self {
        Self {
            backend: features.backend().into(),
            dim: features.dim(),
            fps: features.fps(),
            settings: features.settings(),
        }
    }

    /// Reads a `features.json`.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::io(path, "cannot read feature manifest", e))?;
        serde_json::from_str(&text).map_err(|e| Error::FeatureFile {
            path: path.to_path_buf(),
            message: format!("not a feature manifest: {e}"),
        })
    }

    /// Errors unless the folder's features are what `features` computes.
    pub fn check_matches(&self, features: &dyn SpeechFeatures, path: &Path) -> Result<()> {
        let want = Self::of(features);
        if *self != want {
            return Err(Error::FeatureFile {
                path: path.to_path_buf(),
                message: format!(
                    "features here were made by backend '{}' (dim {}, {} fps, settings {}), the config asks for '{}' (dim {}, {} fps, settings {}): re-run `hava features` into another folder",
                    self.backend,
                    self.dim,
                    self.fps,
                    self.settings,
                    want.backend,
                    want.dim,
                    want.fps,
                    want.settings
                ),
            });
        }
        Ok(())
    }
}
