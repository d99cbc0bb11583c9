//! `hava transcribe FILE...`: greedy Whisper base transcription, the check that the
//! speech model behind the features is real.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

#[derive(Args)]
pub struct TranscribeArgs {
    /// Speech files (any format and rate).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Cache folder holding the speech model (see `hava setup`).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
}

pub fn run(args: &TranscribeArgs) -> Result<()> {
    let cache = hava::features::setup::resolve_cache_dir(args.cache_dir.as_deref())?;
    let dir = hava::features::setup::whisper_base_dir(&cache);
    let model = hava::features::whisper::WhisperModel::load(&dir, &hava::model::Device::Cpu)?;
    for path in &args.files {
        let audio = hava::audio::load_mono(path, Some(16_000))?;
        let transcript = hava::features::transcribe::transcribe(&model, &audio.samples)?;
        println!("{}: {}", path.display(), transcript.text.trim());
    }
    Ok(())
}
