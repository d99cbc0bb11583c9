//! What a run measured ([`EvalReport`], written as `results.json`) and what it keeps for the
//! pictures ([`Artefacts`]). A leaf module: the evaluator fills these, the reports and the
//! paper's tables read them.

use hava_pose::PoseTrack;
use serde::{Deserialize, Serialize};

use crate::articulation::{Articulation, Landmarks};
use crate::metrics::{MeshMetrics, PoseMetrics, SequenceMeshMetrics, SequencePoseMetrics};

/// Format tag of the result JSON.
pub const REPORT_FORMAT: &str = "hava-eval/1";

/// The noise setting of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseSetting {
    pub snr_db: f64,
    pub seed: u64,
}

/// The regions a run used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionSummary {
    pub source: String,
    pub lips: usize,
    pub eyes: usize,
    pub upper_face: usize,
}

/// One sequence's metrics under one model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceResult {
    pub mesh: SequenceMeshMetrics,
    pub pose: Option<SequencePoseMetrics>,
    /// Lip gap, mouth width and closures (when the topology has articulation landmarks).
    #[serde(default)]
    pub articulation: Option<Articulation>,
}

/// One model's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelResult {
    pub model: String,
    /// `checkpoint`, `static-template` or `mean-offset`.
    pub kind: String,
    pub checkpoint: Option<String>,
    /// Ablation variant of a checkpoint (`lg-gcn`, `l-gcn`, `g-gcn`, `lg-mlp`).
    pub variant: Option<String>,
    pub feature_backend: Option<String>,
    pub mesh: MeshMetrics,
    /// Articulation over every sequence (when the topology has articulation landmarks).
    #[serde(default)]
    pub articulation: Option<Articulation>,
    /// Stage 2's track (checkpoints with PsM weights).
    pub pose: Option<PoseMetrics>,
    /// The dataset's own tracks over the same sequences, for comparison.
    pub ground_truth_pose: Option<PoseMetrics>,
    pub sequences: Vec<SequenceResult>,
    /// Files written for this model, relative to the output folder.
    pub heatmap: Option<String>,
    pub pose_plots: Vec<String>,
    pub notes: Vec<String>,
}

/// Everything a run measured; written as `results.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub format: String,
    pub dataset: String,
    pub layout: String,
    pub split: String,
    pub fps: f64,
    pub mm_per_unit: f64,
    pub vertices: usize,
    pub sequences: Vec<String>,
    pub frames: usize,
    pub noise: Option<NoiseSetting>,
    pub regions: RegionSummary,
    /// The articulation landmarks used and where they came from; `None`: not measured.
    #[serde(default)]
    pub landmarks: Option<LandmarkSummary>,
    pub results: Vec<ModelResult>,
}

/// The vertices the articulation metrics tracked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LandmarkSummary {
    pub source: String,
    pub vertices: Landmarks,
}

/// A model's per-vertex errors and pose tracks, kept for the pictures.
pub(crate) struct Artefacts {
    pub per_vertex_mm: Vec<f64>,
    /// (sequence key, predicted track, ground-truth track) for the first sequences.
    pub pose_tracks: Vec<(String, PoseTrack, Option<PoseTrack>)>,
}
