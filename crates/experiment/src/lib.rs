//! hava's experiments: the paper's protocol reproduced end to end on the synthetic corpus
//! of a template (by default the project's 468-vertex face), as `hava experiment synth`.
//!
//! [`run`] does, into one folder:
//!
//! 1. `corpus/`: a hava-synth corpus laid out by [`plan::CorpusPlan`] (training voices,
//!    held-out voices, held-out sentences, cross-language voices, unseen head shapes) and
//!    `split.txt`, the split file hava-train and hava-eval read;
//! 2. `corpus/features/<backend>/`: the speech-content features, precomputed once
//!    (Whisper base, the project's speech model, unless asked otherwise);
//! 3. `runs/<variant>/`: stage 1 trained four times, the paper's ablations (LG-GCN, L-GCN,
//!    G-GCN, LG-MLP), and `runs/pose/`: stage 2 (PsM);
//! 4. `models/`: the checkpoints evaluated, `lg-gcn.safetensors` holding stage 1 and PsM
//!    (the full model, as `hava animate --model` takes it);
//! 5. `eval/<condition>/<noise>/`: hava-eval on each held-out condition, noiseless and at
//!    20 dB and 10 dB SNR, for the four variants and the baselines (static template, mean
//!    training offset): results, heatmaps, pose curves;
//! 6. `report.md` (tables, figures, the command, corpus facts) and `report.json`.
//!
//! Whatever the numbers are is what the report says. Progress goes through [`Progress`];
//! this crate prints nothing.
//!
//! Resuming ([`ExperimentOptions::resume`]) continues an interrupted run in the same folder
//! with the same settings (`experiment.json` holds them): a finished corpus
//! (`corpus.json`) is kept, features already written are skipped, each training resumes
//! from its last epoch (a finished one is read back as it is), and evaluation and the
//! report are redone.

mod error;
pub mod plan;
pub mod report;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use hava_data::{Dataset, OpenOptions};
use hava_eval::{EvalOptions, EvalReport, ModelChoice};
use hava_features::precompute::{AudioSource, FeatureJob};
use hava_model::{Checkpoint, CheckpointMeta, Device, Expected, ModelConfig, Variant};
use hava_train::{RunSummary, SplitChoice, Stage, TrainOptions};
use serde::Serialize;

pub use error::{ExperimentError, Result};
pub use plan::{Condition, CorpusPlan, Sizes};

/// The stage-1 variants trained, the full model first.
pub const VARIANTS: [Variant; 4] = [Variant::LgGcn, Variant::LGcn, Variant::GGcn, Variant::LgMlp];
/// Noise settings each condition is evaluated under: none, 20 dB and 10 dB SNR.
pub const NOISE_SNR_DB: [Option<f64>; 3] = [None, Some(20.0), Some(10.0)];

/// Folder name of a noise setting.
pub fn noise_slug(snr: Option<f64>) -> String {
    snr.map_or_else(|| "clean".into(), |db| format!("snr{db:.0}db"))
}

/// Progress callbacks (all optional); `()` reports nothing.
pub trait Progress {
    /// A phase begins (`corpus`, `features`, `train lg-gcn`, `eval ...`, `report`).
    fn phase(&self, _name: &str) {}
    /// Item `done` of `total` of the current phase finished (`total` is 0 when the count
    /// is not known in advance).
    fn step(&self, _done: usize, _total: usize, _item: &str) {}
    /// Something worth telling (a fallback taken, a phase's result).
    fn note(&self, _text: &str) {}
}

impl Progress for () {}

/// What to run.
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
    /// How training reports (bars or hidden).
    pub train_progress: hava_train::Progress,
    /// The command line, for the report.
    pub command_line: Vec<String>,
    /// Continue the run already in `out` (same settings) instead of requiring it empty.
    pub resume: bool,
}

impl ExperimentOptions {
    /// Full or quick sizes, seed 0, default features, hidden training bars.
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
            train_progress: hava_train::Progress::hidden(),
            command_line: Vec::new(),
            resume: false,
        }
    }
}

/// The speech-content backend chosen, and why.
#[derive(Debug, Clone, Serialize)]
pub struct FeatureChoice {
    pub backend: String,
    pub dim: usize,
    /// Set when the default could not be used.
    pub note: Option<String>,
}

/// Chooses the backend: the one asked for, else Whisper base when `hava setup` installed
/// it, else (quick runs only) log-mel.
pub fn choose_features(options: &ExperimentOptions) -> Result<FeatureChoice> {
    let whisper_dir = hava_features::setup::whisper_base_dir(
        &hava_features::setup::resolve_cache_dir(options.cache_dir.as_deref())?,
    );
    let whisper_ok = hava_features::setup::installed(&whisper_dir).is_some();
    let (backend, note) = match options.features.as_deref() {
        Some(name @ ("whisper-base" | "log-mel")) => {
            if name == "whisper-base" && !whisper_ok {
                return Err(ExperimentError::Options(format!(
                    "the Whisper base weights are not installed in {}: run `hava setup`, or choose log-mel features",
                    whisper_dir.display()
                )));
            }
            (name.to_string(), None)
        }
        Some(other) => {
            return Err(ExperimentError::Options(format!(
                "feature backend '{other}': the experiment computes whisper-base or log-mel"
            )));
        }
        None if whisper_ok => ("whisper-base".to_string(), None),
        None if options.quick => (
            "log-mel".to_string(),
            Some(format!(
                "the Whisper base weights are not installed in {} (`hava setup`), so this quick run used log-mel features instead of the project's speech-content backend",
                whisper_dir.display()
            )),
        ),
        None => {
            return Err(ExperimentError::Options(format!(
                "the Whisper base weights are not installed in {}: run `hava setup` (or pass log-mel features, or --quick)",
                whisper_dir.display()
            )));
        }
    };
    let dim = hava_features::default_dim(&backend).ok_or_else(|| {
        ExperimentError::Options(format!("backend '{backend}' has no default width"))
    })?;
    Ok(FeatureChoice { backend, dim, note })
}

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

/// What a resumed run must share with the run it continues.
fn settings_json(options: &ExperimentOptions, features: &FeatureChoice) -> serde_json::Value {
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
const CORPUS_FILE: &str = "corpus.json";

/// Creates `out` (a fresh run: absent or empty) or checks it holds a run with `settings`.
fn prepare_out(out: &Path, resume: bool, settings: &serde_json::Value) -> Result<()> {
    let settings_path = out.join(SETTINGS_FILE);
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
fn finished_corpus(out: &Path) -> Result<Option<hava_synth::SynthSummary>> {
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

/// Runs the experiment described by `options`, reporting through `progress`.
pub fn run(options: &ExperimentOptions, progress: &dyn Progress) -> Result<ExperimentSummary> {
    let started = Instant::now();
    let out = options.out.clone();
    let plan = CorpusPlan::new(&options.sizes, options.seed)?;
    let features = choose_features(options)?;
    if !options.template.is_file() || !options.rig.is_file() {
        return Err(ExperimentError::Options(format!(
            "template {} and rig {} must both exist",
            options.template.display(),
            options.rig.display()
        )));
    }
    prepare_out(&out, options.resume, &settings_json(options, &features))?;
    if let Some(note) = &features.note {
        progress.note(note);
    }
    let mut timings = Vec::new();
    let mut phase =
        |name: &str, t: Instant| timings.push((name.to_string(), t.elapsed().as_secs_f64()));

    // 1. Corpus and split.
    progress.phase("corpus");
    let t = Instant::now();
    let corpus_dir = out.join("corpus");
    let mut synth = hava_synth::SynthOptions::new(&options.template, &options.rig, &corpus_dir);
    synth.seed = options.seed;
    synth.fps = options.sizes.fps;
    let previous = if options.resume {
        finished_corpus(&out)?
    } else {
        None
    };
    let corpus = match previous {
        Some(corpus) => {
            progress.note("corpus: kept from the interrupted run");
            corpus
        }
        None => {
            if corpus_dir.exists() {
                // A corpus cut short: generation starts over in an empty folder.
                std::fs::remove_dir_all(&corpus_dir)
                    .map_err(|e| ExperimentError::io(&corpus_dir, "cannot clear", e))?;
            }
            let corpus = hava_synth::generate_plan(&synth, &plan.synth_plan(), &mut |p| {
                progress.step(p.done, p.total, p.item)
            })?;
            let json = serde_json::to_string(&corpus).map_err(|e| {
                ExperimentError::Options(format!("cannot serialise the corpus summary: {e}"))
            })?;
            write_text(&out.join(CORPUS_FILE), &json)?;
            corpus
        }
    };
    let split_file = out.join("split.txt");
    write_text(&split_file, &plan.split_file())?;
    phase("corpus", t);

    // 2. Features.
    progress.phase("features");
    let t = Instant::now();
    let cache = hava_features::setup::resolve_cache_dir(options.cache_dir.as_deref())?;
    let backend = hava_features::open_backend(
        &features.backend,
        features.dim,
        &Default::default(),
        Some(&cache),
    )?;
    // The corpus's own frame rate: the FaceFormer layout would otherwise be read at 60 fps.
    let open = OpenOptions {
        fps: Some(options.sizes.fps),
        ..OpenOptions::default()
    };
    let dataset = Dataset::open_with(&corpus_dir, &open)?;
    let feature_dir = hava_features::dataset_feature_dir(&corpus_dir, &features.backend);
    let total = dataset.len();
    for (seq, info) in dataset.sequences().iter().enumerate() {
        let audio = dataset.audio(seq)?;
        let job = FeatureJob {
            name: info.key(),
            audio: AudioSource::Samples {
                samples: audio.samples,
                sample_rate: audio.sample_rate,
            },
        };
        // One sequence at a time: memory holds one clip's audio.
        hava_features::precompute::precompute(backend.as_ref(), &[job], &feature_dir, &mut |_| {})?;
        progress.step(seq + 1, total, &info.key());
    }
    drop(backend);
    let feature_seconds = t.elapsed().as_secs_f64();
    phase("features", t);

    // 3. Training.
    let mut base = ModelConfig::default();
    base.features.backend = features.backend.clone();
    base.features.dim = features.dim;
    base.features.settings = Default::default();
    base.train.stage1.batch = options.sizes.stage1_batch;
    base.train.stage1.lr = options.sizes.stage1_lr;
    base.train.stage2.lr = options.sizes.stage2_lr;
    // The articulation recipe of the default model (README "The default model"): output
    // in millimetres, normalised features, the mouth weighted, the rate decayed.
    base.fsm.output_scale = 0.001;
    base.train.stage1.normalise_input = true;
    base.train.stage1.mouth_weight = 6.0;
    base.train.stage1.lr_schedule = hava_model::LrSchedule::Cosine;
    let train_options = |stage: Stage, name: &str, cfg: ModelConfig, epochs: usize| {
        let mut o = TrainOptions::new(stage, &corpus_dir, out.join("runs").join(name), cfg);
        o.config_origin = Some(format!("hava experiment synth ({name})"));
        o.data_options = open.clone();
        o.seed = Some(options.seed);
        o.epochs = Some(epochs);
        o.split = SplitChoice::File(split_file.clone());
        o.topology = Some(options.template.clone());
        o.rig = Some(options.rig.clone());
        o.cache_dir = options.cache_dir.clone();
        o.command_line = options.command_line.clone();
        o.resume = options.resume && o.out.join(hava_train::state::STATE_FILE).is_file();
        o
    };
    let mut training = Vec::new();
    for variant in VARIANTS {
        let name = variant.name();
        progress.phase(&format!("train stage 1 {name}"));
        let t = Instant::now();
        let mut cfg = base.clone();
        cfg.variant = variant;
        let summary = hava_train::run(
            &train_options(Stage::Stage1, name, cfg, options.sizes.stage1_epochs),
            &options.train_progress,
        )?;
        progress.note(&training_line(name, &summary));
        training.push(TrainingRecord {
            name: name.into(),
            summary,
            seconds: t.elapsed().as_secs_f64(),
        });
        phase(&format!("train {name}"), t);
    }
    progress.phase("train stage 2 pose");
    let t = Instant::now();
    let pose = hava_train::run(
        &train_options(
            Stage::Stage2,
            "pose",
            base.clone(),
            options.sizes.stage2_epochs,
        ),
        &options.train_progress,
    )?;
    progress.note(&training_line("pose", &pose));
    training.push(TrainingRecord {
        name: "pose".into(),
        summary: pose.clone(),
        seconds: t.elapsed().as_secs_f64(),
    });
    phase("train pose", t);

    // 4. The checkpoints evaluated.
    let models_dir = out.join("models");
    std::fs::create_dir_all(&models_dir)
        .map_err(|e| ExperimentError::io(&models_dir, "cannot create folder", e))?;
    let mut models = Vec::new();
    for (i, variant) in VARIANTS.iter().enumerate() {
        let path = models_dir.join(format!("{}.safetensors", variant.name()));
        let pose_ck = (i == 0).then_some(pose.best_checkpoint.as_path());
        assemble_checkpoint(
            &training[i].summary.best_checkpoint,
            pose_ck,
            options.sizes.fps,
            &path,
        )?;
        models.push(ModelChoice::Checkpoint(path));
    }
    models.push(ModelChoice::StaticTemplate);
    models.push(ModelChoice::MeanOffset);

    // 5. Evaluation.
    let mut evaluations = Vec::new();
    for condition in Condition::ALL {
        for snr in NOISE_SNR_DB {
            let label = format!("eval {} {}", condition.slug(), noise_slug(snr));
            progress.phase(&label);
            let t = Instant::now();
            let rel = format!("eval/{}/{}", condition.slug(), noise_slug(snr));
            let mut e = EvalOptions::new(&corpus_dir, models.clone());
            e.open = open.clone();
            e.split_file = Some(split_file.clone());
            e.split = condition.split().into();
            e.train_split = "train".into();
            e.noise_snr_db = snr;
            e.noise_seed = options.seed;
            e.topology = Some(options.template.clone());
            e.out = Some(out.join(&rel));
            e.feature_cache_dir = options.cache_dir.clone();
            let report = hava_eval::run(&e, &EvalProgress(progress))?;
            evaluations.push(EvaluationRecord {
                condition,
                noise_snr_db: snr,
                dir: rel,
                report,
                seconds: t.elapsed().as_secs_f64(),
            });
            phase(&label, t);
        }
    }

    // 6. Report.
    progress.phase("report");
    let outcome = Outcome {
        out: out.clone(),
        quick: options.quick,
        seed: options.seed,
        command_line: options.command_line.clone(),
        template: options.template.clone(),
        sizes: options.sizes.clone(),
        features,
        plan,
        identity_mm: synth.identity_mm,
        corpus,
        feature_seconds,
        training,
        evaluations,
        timings,
        total_seconds: started.elapsed().as_secs_f64(),
    };
    let report_md = out.join("report.md");
    let report_json = out.join("report.json");
    write_text(&report_md, &report::markdown(&outcome))?;
    let json = serde_json::to_string_pretty(&report::json(&outcome))
        .map_err(|e| ExperimentError::Options(format!("cannot serialise the report: {e}")))?;
    write_text(&report_json, &json)?;
    Ok(ExperimentSummary {
        report_md,
        report_json,
        outcome,
    })
}

fn training_line(name: &str, s: &RunSummary) -> String {
    let val = s.best_val.as_ref().map_or(f64::NAN, |l| l.total);
    format!(
        "{name}: {} steps, {} epochs, best val loss {val:.6} (epoch {}), trivial prediction {:.6}, {:.0} frames/s",
        s.steps,
        s.epochs_completed,
        s.best_epoch.map_or(0, |e| e + 1),
        s.baseline_val.total,
        s.frames_per_second
    )
}

/// Writes the checkpoint evaluated for a variant: its stage-1 weights and, with
/// `pose`, the PsM weights of that stage-2 checkpoint (the full model, one file).
/// `mesh_fps` is recorded in the provenance, where `hava animate` looks for the rate.
pub fn assemble_checkpoint(
    stage1: &Path,
    pose: Option<&Path>,
    mesh_fps: f64,
    out: &Path,
) -> Result<()> {
    let device = Device::Cpu;
    let s1 = Checkpoint::load(stage1, &Expected::default(), &device)?;
    let mut tensors: BTreeMap<_, _> = s1
        .tensors
        .into_iter()
        .filter(|(k, _)| !k.starts_with("psm."))
        .collect();
    let mut meta: CheckpointMeta = s1.meta;
    if let Some(pose) = pose {
        let s2 = Checkpoint::load(pose, &Expected::default(), &device)?;
        let psm: Vec<_> = s2
            .tensors
            .into_iter()
            .filter(|(k, _)| k.starts_with("psm."))
            .collect();
        if psm.is_empty() {
            return Err(ExperimentError::Options(format!(
                "{}: the stage-2 checkpoint holds no PsM weights",
                pose.display()
            )));
        }
        tensors.extend(psm);
        meta.config.psm = s2.meta.config.psm.clone();
        meta.config.train.stage2 = s2.meta.config.train.stage2.clone();
        meta.provenance = serde_json::json!({
            "assembled_by": "hava experiment synth",
            "stage1": meta.provenance,
            "stage2": s2.meta.provenance,
        });
    }
    if let Some(p) = meta.provenance.as_object_mut() {
        p.insert("mesh_fps".into(), serde_json::json!(mesh_fps));
    }
    hava_model::checkpoint::save(out, &meta, &tensors)?;
    Ok(())
}

/// hava-eval's progress, forwarded (item counts are unknown up front: `total` is 0).
struct EvalProgress<'a>(&'a dyn Progress);

impl hava_eval::Progress for EvalProgress<'_> {
    fn sequence_done(&self, model: &str, key: &str) {
        self.0.step(0, 0, &format!("{model}: {key}"));
    }
}
