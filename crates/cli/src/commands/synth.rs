//! `hava data synth`: a synthetic talking-head corpus (espeak-ng speech, phoneme-driven
//! visemes on a rigged template, blinks, prosody-driven head pose) in the FaceFormer layout.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use hava::synth::SynthOptions;

use crate::progress;

#[derive(Args)]
pub struct SynthArgs {
    /// Template mesh (OBJ/PLY).
    #[arg(long)]
    pub template: PathBuf,
    /// Rig description (TOML) for the template.
    #[arg(long)]
    pub rig: PathBuf,
    /// Region masks the rig refers to (FLAME_masks.pkl for the FLAME rig).
    #[arg(long)]
    pub regions: Option<PathBuf>,
    /// Output dataset folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Sentences per subject.
    #[arg(long, default_value_t = 40)]
    pub sentences: usize,
    /// espeak-ng voices, comma separated (e.g. en-us,fr-fr+m1); default: 10 voices in 5 languages.
    #[arg(long, value_delimiter = ',')]
    pub voices: Vec<String>,
    /// Subjects (template shapes) per voice.
    #[arg(long, default_value_t = 1)]
    pub subjects_per_voice: usize,
    /// Mesh frame rate.
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The mouth's targets this many milliseconds before their phonemes are heard (real
    /// lips anticipate the sound).
    #[arg(long, default_value_t = 0.0)]
    pub viseme_lead_ms: f64,
    /// What moves the faces: rig (the rig's deformations of the template's shapes) or ict
    /// (ICT-FaceKit's identities and ARKit shapes at the template's landmarks, the weights
    /// saved in arkit_npy/; default-face templates).
    #[arg(long, default_value = "rig")]
    pub head: String,
    /// Folder of sentence lists replacing the built-in ones: LANG.txt for each voice's
    /// language (en.txt, fr.txt), one sentence a line, `#` starting a comment.
    #[arg(long)]
    pub corpus_dir: Option<PathBuf>,
}

pub fn run(args: &SynthArgs) -> Result<()> {
    let mut options = SynthOptions::new(args.template.clone(), args.rig.clone(), args.out.clone());
    options.regions = args.regions.clone();
    options.sentences = args.sentences;
    options.voices = args.voices.clone();
    options.subjects_per_voice = args.subjects_per_voice;
    options.fps = args.fps;
    options.seed = args.seed;
    options.viseme_lead_s = args.viseme_lead_ms / 1000.0;
    options.corpus_dir = args.corpus_dir.clone();
    options.ict_head = match args.head.as_str() {
        "rig" => None,
        "ict" => Some(hava::animate::template::default_head_path()?),
        other => bail!("--head {other:?}: choose rig or ict"),
    };
    let terminal = progress::Terminal::new("synth");
    let summary = hava::synth::generate(&options, &terminal)?;
    terminal.finish();
    println!(
        "{}: {} subjects, {} sequences, {} frames, {:.1} s of speech in {:.1} s",
        args.out.display(),
        summary.subjects.len(),
        summary.sequences,
        summary.frames,
        summary.audio_seconds,
        summary.elapsed_seconds
    );
    Ok(())
}
