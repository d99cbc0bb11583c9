//! What a run did, as the report reads it.

use std::path::PathBuf;

use hava_eval::EvalReport;
use hava_train::RunSummary;
use serde::Serialize;

use crate::features::FeatureChoice;
use crate::plan::{Condition, CorpusPlan, Sizes};

/// One stage-1 or stage-2 training, as the report shows it.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingRecord {
    /// `lg-gcn`, ..., or `pose`.
    pub name: String,
    pub summary: RunSummary,
    pub seconds: f64,
}

/// One evaluation: a condition under a noise setting.
#[derive(Debug, Clone, Serialize)]
pub struct EvaluationRecord {
    pub condition: Condition,
    pub noise_snr_db: Option<f64>,
    /// Folder of results.json, heatmaps and pose curves, relative to the output folder.
    pub dir: String,
    pub report: EvalReport,
    pub seconds: f64,
}

/// Everything a run did; the report is made from it.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    pub out: PathBuf,
    pub quick: bool,
    pub seed: u64,
    pub command_line: Vec<String>,
    pub template: PathBuf,
    pub sizes: Sizes,
    pub features: FeatureChoice,
    pub plan: CorpusPlan,
    /// Typical displacement of each subject's head from the base template, mm.
    pub identity_mm: f64,
    pub corpus: hava_synth::SynthSummary,
    pub feature_seconds: f64,
    pub training: Vec<TrainingRecord>,
    pub evaluations: Vec<EvaluationRecord>,
    /// Seconds per phase, in order.
    pub timings: Vec<(String, f64)>,
    pub total_seconds: f64,
}

/// What [`run`] wrote.
#[derive(Debug, Clone)]
pub struct ExperimentSummary {
    pub report_md: PathBuf,
    pub report_json: PathBuf,
    pub outcome: Outcome,
}
