//! Features for a whole dataset, computed once: `<out>/<name>.npy` (`T x D` float32) per
//! sequence, plus `features.json` saying which backend and settings made them, so stage-1
//! training reads them (backend setting `features_dir`) instead of re-running the encoder
//! every epoch. Re-running skips sequences already done (resumable).

use std::path::{Path, PathBuf};

use hava_progress::Progress;

use crate::error::{Error, Result};
pub use crate::manifest::{FeatureManifest, MANIFEST_FILE};
use crate::speech::{SAMPLE_RATE, SpeechFeatures};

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
            AudioSource::File(path) => Ok(hava_audio::load_mono(path, Some(SAMPLE_RATE))?.samples),
            AudioSource::Samples {
                samples,
                sample_rate,
            } => Ok(hava_audio::resample::resample(
                samples,
                *sample_rate,
                SAMPLE_RATE,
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

/// Totals of a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PrecomputeSummary {
    pub computed: usize,
    pub skipped: usize,
    pub audio_seconds: f64,
    pub compute_seconds: f64,
}

/// Computes `features` for every job into `out`, reporting a step after each (the item
/// names the sequence and says whether it was already there or how much audio it had).
pub fn precompute(
    features: &dyn SpeechFeatures,
    jobs: &[FeatureJob],
    out: &Path,
    progress: &dyn Progress,
) -> Result<PrecomputeSummary> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, "cannot create feature folder", e))?;
    // Killed runs' half-written feature files (best effort; a live run's are kept).
    let _ = hava_io::atomic::sweep_stale_temporaries(out, false);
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
        let item = if path.is_file() {
            summary.skipped += 1;
            format!("{} (already there)", job.name)
        } else {
            let samples = job.audio.samples_16k()?;
            let seconds = samples.len() as f64 / f64::from(SAMPLE_RATE);
            let values = features.extract(&samples).map_err(|e| match &job.audio {
                AudioSource::File(p) => Error::Input(format!("{}: {e}", p.display())),
                AudioSource::Samples { .. } => Error::Input(format!("sequence {}: {e}", job.name)),
            })?;
            hava_io::npy::write_f32(&path, &[values.frames(), values.dim()], values.as_slice())?;
            summary.computed += 1;
            summary.audio_seconds += seconds;
            format!("{} ({seconds:.1} s of audio)", job.name)
        };
        progress.step(i as u64 + 1, jobs.len() as u64, &item);
    }
    summary.compute_seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}
