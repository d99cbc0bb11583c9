//! `hava features DIR`: precompute speech-content features for every sequence of a
//! dataset, so training and evaluation do not rerun the encoder.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use hava::features::precompute::{self, AudioSource, FeatureJob};
use hava::progress::Progress;

use crate::progress;

#[derive(Args)]
pub struct FeaturesArgs {
    /// The dataset folder (any layout `hava data check` accepts).
    pub dir: PathBuf,
    /// Feature backend: whisper-base or log-mel, with its default settings.
    #[arg(long, default_value = "whisper-base", conflicts_with = "config")]
    pub backend: String,
    /// A model config (TOML) whose `[features]` section names the backend and its
    /// settings (e.g. Whisper's `fit_frames`), so the features are the ones that model is
    /// trained on.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder (default: DIR/features/BACKEND, where training looks for them).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Cache folder holding the speech model (see `hava setup`).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
}

pub fn run(args: &FeaturesArgs) -> Result<()> {
    let dataset = hava::data::Dataset::open(&args.dir)?;
    let cache = hava::features::setup::resolve_cache_dir(args.cache_dir.as_deref())?;
    let feature_config = match &args.config {
        Some(path) => hava::model::ModelConfig::load(path)?.features,
        None => hava::model::config::FeatureConfig {
            dim: hava::features::default_dim(&args.backend).with_context(|| {
                format!(
                    "--backend {}: only computing backends (whisper-base, log-mel) can be precomputed",
                    args.backend
                )
            })?,
            backend: args.backend.clone(),
            settings: Default::default(),
            ..Default::default()
        },
    };
    // The fast encoder: the same features (within the engine's tested bound) and settings.
    let features = hava::engine::whisper::open_from_config(&feature_config, Some(&cache))?;
    let backend = features.backend().to_string();
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| hava::features::dataset_feature_dir(&args.dir, &backend));
    // One sequence at a time, so memory holds one clip's audio, not the dataset's.
    let terminal = progress::Terminal::new("features");
    let total = dataset.len() as u64;
    let (mut computed, mut skipped, mut audio_seconds, mut compute_seconds) = (0, 0, 0.0, 0.0);
    for (seq, info) in dataset.sequences().iter().enumerate() {
        let audio = dataset
            .audio(seq)
            .with_context(|| format!("sequence {}", info.key()))?;
        let job = FeatureJob {
            name: info.key(),
            audio: AudioSource::Samples {
                samples: audio.samples,
                sample_rate: audio.sample_rate,
            },
        };
        let summary = precompute::precompute(features.as_ref(), &[job], &out, &())?;
        computed += summary.computed;
        skipped += summary.skipped;
        audio_seconds += summary.audio_seconds;
        compute_seconds += summary.compute_seconds;
        terminal.step(seq as u64 + 1, total, &info.key());
    }
    terminal.finish();
    println!(
        "{} features in {}: {} computed, {} already there, {:.1} s of audio in {:.1} s",
        backend,
        out.display(),
        computed,
        skipped,
        audio_seconds,
        compute_seconds
    );
    Ok(())
}
