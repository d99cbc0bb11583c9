//! What an experiment is asked to do: [`ExperimentOptions`], and the variants and noise
//! settings every run covers.

use std::path::PathBuf;

use hava_model::Variant;

use crate::plan::Sizes;

/// The stage-1 variants trained, the full model first.
pub const VARIANTS: [Variant; 4] = [Variant::LgGcn, Variant::LGcn, Variant::GGcn, Variant::LgMlp];
/// Noise settings each condition is evaluated under: none, 20 dB and 10 dB SNR.
pub const NOISE_SNR_DB: [Option<f64>; 3] = [None, Some(20.0), Some(10.0)];

/// Folder name of a noise setting.
pub fn noise_slug(snr: Option<f64>) -> String {
    snr.map_or_else(|| "clean".into(), |db| format!("snr{db:.0}db"))
}

/// What to run. Training reports to the experiment's own progress.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    /// Output folder; must be empty or absent unless resuming.
    pub out: PathBuf,
    /// Base template and its rig.
    pub template: PathBuf,
    pub rig: PathBuf,
    /// Marks the run as the quick one in the report (the sizes say what it is).
    pub quick: bool,
    pub sizes: Sizes,
    /// Speech-content backend: `whisper-base` or `log-mel`; `None`: Whisper base, or
    /// log-mel when its weights are absent and `quick` is set (the report says so).
    pub features: Option<String>,
    pub seed: u64,
    /// Where `hava setup` put the Whisper weights; `None`: its default.
    pub cache_dir: Option<PathBuf>,
    /// The command line, for the report.
    pub command_line: Vec<String>,
    /// Continue the run already in `out` (same settings) instead of requiring it empty.
    pub resume: bool,
}

impl ExperimentOptions {
    /// Full or quick sizes, seed 0, default features.
    pub fn new(
        out: impl Into<PathBuf>,
        template: impl Into<PathBuf>,
        rig: impl Into<PathBuf>,
        quick: bool,
    ) -> Self {
        Self {
            out: out.into(),
            template: template.into(),
            rig: rig.into(),
            quick,
            sizes: if quick { Sizes::quick() } else { Sizes::full() },
            features: None,
            seed: 0,
            cache_dir: None,
            command_line: Vec::new(),
            resume: false,
        }
    }
}
