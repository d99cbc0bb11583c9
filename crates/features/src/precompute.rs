//! Features for a whole dataset, computed once: `<out>/<name>.npy` (`T x D` float32) per
//! sequence, plus `features.json` saying which backend and settings made them, so stage-1
//! training reads them (backend setting `features_dir`) instead of re-running the encoder
//! every epoch. Re-running skips sequences already done (resumable).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::backends::SpeechFeatures;
use crate::error::{Error, Result};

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

/// Where one sequence's audio comes from.
#[derive(Debug, Clone)]
pub enum AudioSource {
    /// A speech file (any format and rate `hava_audio` decodes).
    File(PathBuf),
    /// Samples already in memory (VOCASET's pickled audio) at `sample_rate`.
    Samples { samples: Vec<f32>, sample_rate: u32 },
}

impl AudioSource {
    /// Mono samples at 16 kHz.
    pub fn samples_16k(&self) -> Result<Vec<f32>> {
        match self {
            AudioSource::File(path) => {
                Ok(hava_audio::load_mono(path, Some(crate::backends::SAMPLE_RATE))?.samples)
            }
            AudioSource::Samples {
                samples,
                sample_rate,
            } => Ok(hava_audio::resample::resample(
                samples,
                *sample_rate,
                crate::backends::SAMPLE_RATE,
            )?),
        }
    }
}

/// One sequence to compute.
#[derive(Debug, Clone)]
pub struct FeatureJob {
    /// Output file stem (the sequence name, e.g. `FaceTalk_170725_00137_TA_sentence01`).
    pub name: String,
    pub audio: AudioSource,
}

/// Progress report after each sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress<'a> {
    pub done: usize,
    pub total: usize,
    pub name: &'a str,
    /// Whether this one was already there.
    pub skipped: bool,
    /// Seconds of audio this sequence had (0 when skipped).
    pub audio_seconds: f64,
}

/// Totals of a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PrecomputeSummary {
    pub computed: usize,
    pub skipped: usize,
    pub audio_seconds: f64,
    pub compute_seconds: f64,
}

/// Computes `features` for every job into `out`, calling `progress` after each.
pub fn precompute(
    features: &dyn SpeechFeatures,
    jobs: &[FeatureJob],
    out: &Path,
    progress: &mut dyn FnMut(Progress),
) -> Result<PrecomputeSummary> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, "cannot create feature folder", e))?;
    let manifest_path = out.join(MANIFEST_FILE);
    let manifest = FeatureManifest::of(features);
    if manifest_path.is_file() {
        FeatureManifest::read(&manifest_path)?.check_matches(features, &manifest_path)?;
    } else {
        let text = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
        crate::fsutil::write_atomic(&manifest_path, text.as_bytes())?;
    }
    let mut seen = std::collections::HashSet::new();
    for job in jobs {
        if job.name.is_empty() || job.name.contains(['/', '\\']) || !seen.insert(job.name.as_str())
        {
            return Err(Error::Input(format!(
                "sequence name '{}' is empty, has a path separator, or repeats",
                job.name
            )));
        }
    }
    let mut summary = PrecomputeSummary::default();
    let start = std::time::Instant::now();
    for (i, job) in jobs.iter().enumerate() {
        let path = out.join(format!("{}.npy", job.name));
        let (skipped, audio_seconds) = if path.is_file() {
            summary.skipped += 1;
            (true, 0.0)
        } else {
            let samples = job.audio.samples_16k()?;
            let seconds = samples.len() as f64 / f64::from(crate::backends::SAMPLE_RATE);
            let values = features.extract(&samples).map_err(|e| match &job.audio {
                AudioSource::File(p) => Error::Input(format!("{}: {e}", p.display())),
                AudioSource::Samples { .. } => Error::Input(format!("sequence {}: {e}", job.name)),
            })?;
            hava_io::npy::write_f32(&path, &[values.frames(), values.dim()], values.as_slice())?;
            summary.computed += 1;
            summary.audio_seconds += seconds;
            (false, seconds)
        };
        progress(Progress {
            done: i + 1,
            total: jobs.len(),
            name: &job.name,
            skipped,
            audio_seconds,
        });
    }
    summary.compute_seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}
