//! What one evaluation run is asked to do: the models ([`ModelChoice`]) and the run's
//! options ([`EvalOptions`]). A leaf module: the evaluator and the reports both read it.

use std::path::PathBuf;

use hava_data::OpenOptions;

/// What produces the predicted meshes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelChoice {
    /// A hava-model checkpoint (stage 1, and stage 2 if it holds PsM weights).
    Checkpoint(PathBuf),
    /// Baseline: every frame is the subject's neutral template.
    StaticTemplate,
    /// Baseline: the template plus the mean training offset.
    MeanOffset,
}

impl ModelChoice {
    /// `template` / `static-template` and `mean-offset` name the baselines; anything else is
    /// a checkpoint path.
    pub fn parse(text: &str) -> Self {
        match text {
            "template" | "static-template" => Self::StaticTemplate,
            "mean-offset" | "mean-training-offset" => Self::MeanOffset,
            path => Self::Checkpoint(PathBuf::from(path)),
        }
    }

    /// Name in reports.
    pub fn label(&self) -> String {
        match self {
            Self::Checkpoint(path) => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| path.display().to_string()),
            Self::StaticTemplate => "static template".into(),
            Self::MeanOffset => "mean training offset".into(),
        }
    }

    /// `checkpoint`, `static-template` or `mean-offset`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Checkpoint(_) => "checkpoint",
            Self::StaticTemplate => "static-template",
            Self::MeanOffset => "mean-offset",
        }
    }
}

/// Options of one evaluation run.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Dataset folder (any layout hava-data opens).
    pub data: PathBuf,
    pub open: OpenOptions,
    /// Models to evaluate, in report order.
    pub models: Vec<ModelChoice>,
    /// Split file (hava-data text or JSON); `None`: VOCASET's standard split.
    pub split_file: Option<PathBuf>,
    /// Split evaluated (`test`).
    pub split: String,
    /// Split the mean-offset baseline averages over (`train`).
    pub train_split: String,
    /// White Gaussian noise at this SNR (dB) is added to the audio before feature
    /// extraction.
    pub noise_snr_db: Option<f64>,
    /// Seed of the noise; each sequence's generator is seeded with it and the sequence key.
    pub noise_seed: u64,
    /// Region file (`FLAME_masks.pkl`, `regions.json`); `None`: built-in for the default face.
    pub regions: Option<PathBuf>,
    /// Rig whose `[landmarks]` name the vertices of the articulation metrics; `None`: the
    /// default face's rig for 468-vertex meshes, else articulation is not measured.
    pub rig: Option<PathBuf>,
    /// Mesh whose faces give the graph and the heatmaps; `None`: the dataset's faces, else
    /// the default face's for 468-vertex meshes.
    pub topology: Option<PathBuf>,
    /// Where reports, heatmaps and pose curves go; `None`: nothing is written.
    pub out: Option<PathBuf>,
    /// Frames per stage-1 batch and per ground-truth read.
    pub frame_chunk: usize,
    /// Run stage 2 when the checkpoint has PsM weights.
    pub pose: bool,
    /// Render per-vertex error heatmaps (needs faces).
    pub heatmaps: bool,
    /// Pose-curve PNGs per model (the first sequences with a predicted track).
    pub pose_plots: usize,
    /// Where `hava setup` put feature-model weights (Whisper), if not the default.
    pub feature_cache_dir: Option<PathBuf>,
}

impl EvalOptions {
    /// Defaults: test split of VOCASET's standard split, no noise, chunks of 16 frames,
    /// pose, heatmaps and 4 pose curves per model.
    pub fn new(data: impl Into<PathBuf>, models: Vec<ModelChoice>) -> Self {
        Self {
            data: data.into(),
            open: OpenOptions::default(),
            models,
            split_file: None,
            split: "test".into(),
            train_split: "train".into(),
            noise_snr_db: None,
            noise_seed: 0,
            regions: None,
            rig: None,
            topology: None,
            out: None,
            frame_chunk: 16,
            pose: true,
            heatmaps: true,
            pose_plots: 4,
            feature_cache_dir: None,
        }
    }
}
