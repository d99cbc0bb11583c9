//! The experiment's folder: its settings file (what a resumed run must match), the finished
//! corpus's summary, and atomic text writes.

use std::path::Path;

use crate::error::{ExperimentError, Result};
use crate::features::FeatureChoice;
use crate::options::ExperimentOptions;

/// What a resumed run must share with the run it continues.
pub(crate) fn settings_json(
    options: &ExperimentOptions,
    features: &FeatureChoice,
) -> serde_json::Value {
    serde_json::json!({
        "format": "hava-experiment-settings/1",
        "quick": options.quick,
        "seed": options.seed,
        "sizes": options.sizes,
        "features": features.backend,
        "template": options.template,
        "rig": options.rig,
    })
}

const SETTINGS_FILE: &str = "experiment.json";
pub(crate) const CORPUS_FILE: &str = "corpus.json";

/// Creates `out` (a fresh run: absent or empty) or checks it holds a run with `settings`.
pub(crate) fn prepare_out(out: &Path, resume: bool, settings: &serde_json::Value) -> Result<()> {
    let settings_path = out.join(SETTINGS_FILE);
    // A run killed as it began may have left only a temporary of its settings file: once
    // killed runs' temporaries are gone, such a folder is empty and starts afresh.
    let _ = hava_io::atomic::sweep_stale_temporaries(out, true);
    if out.exists() {
        let mut entries = std::fs::read_dir(out)
            .map_err(|e| ExperimentError::io(out, "cannot read output folder", e))?;
        let empty = entries.next().is_none();
        if resume && !empty {
            let text = std::fs::read_to_string(&settings_path).map_err(|e| {
                ExperimentError::io(&settings_path, "cannot resume: no experiment settings", e)
            })?;
            let saved: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
                ExperimentError::Options(format!("{}: {e}", settings_path.display()))
            })?;
            if &saved != settings {
                return Err(ExperimentError::Options(format!(
                    "{} was started with other settings ({}); resume with the same ones, or choose a new folder",
                    out.display(),
                    saved
                )));
            }
            return Ok(());
        }
        if !empty {
            return Err(ExperimentError::Options(format!(
                "{} is not empty: choose a new folder for the experiment, or pass --resume to continue the run in it",
                out.display()
            )));
        }
    }
    std::fs::create_dir_all(out)
        .map_err(|e| ExperimentError::io(out, "cannot create output folder", e))?;
    write_text(&settings_path, &settings.to_string())
}

/// The corpus summary a previous run of a resumed experiment left, if it finished.
pub(crate) fn finished_corpus(out: &Path) -> Result<Option<hava_synth::SynthSummary>> {
    let path = out.join(CORPUS_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| ExperimentError::Options(format!("{}: {e}", path.display()))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(ExperimentError::io(&path, "cannot read", e)),
    }
}

pub(crate) fn write_text(path: &Path, text: &str) -> Result<()> {
    use std::io::Write as _;
    hava_io::atomic::write_atomically(path, |w| w.write_all(text.as_bytes()))
        .map_err(|e| ExperimentError::io(path, "cannot write", e))
}
