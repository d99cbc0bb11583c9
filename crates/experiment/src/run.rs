//! [`run`]: the experiment's phases in order (corpus, features, training, the checkpoints
//! evaluated, evaluation, report), each a function here.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use hava_data::{Dataset, OpenOptions};
use hava_eval::{EvalOptions, ModelChoice};
use hava_features::precompute::{AudioSource, FeatureJob};
use hava_model::ModelConfig;
use hava_progress::Progress;
use hava_train::{RunSummary, SplitChoice, Stage, TrainOptions};

use crate::checkpoint::assemble_checkpoint;
use crate::error::{ExperimentError, Result};
use crate::features::{FeatureChoice, choose_features};
use crate::folder::{CORPUS_FILE, finished_corpus, prepare_out, settings_json, write_text};
use crate::options::{ExperimentOptions, NOISE_SNR_DB, VARIANTS, noise_slug};
use crate::outcome::{EvaluationRecord, ExperimentSummary, Outcome, TrainingRecord};
use crate::plan::{Condition, CorpusPlan};
use crate::report;

/// Runs the experiment described by `options`, reporting through `progress`.
pub fn run(options: &ExperimentOptions, progress: &dyn Progress) -> Result<ExperimentSummary> {
    let started = Instant::now();
    let plan = CorpusPlan::new(&options.sizes, options.seed)?;
    let features = choose_features(options)?;
    if !options.template.is_file() || !options.rig.is_file() {
        return Err(ExperimentError::Options(format!(
            "template {} and rig {} must both exist",
            options.template.display(),
            options.rig.display()
        )));
    }
    prepare_out(
        &options.out,
        options.resume,
        &settings_json(options, &features),
    )?;
    if let Some(note) = &features.note {
        progress.note(note);
    }
    let mut phases = Phases::new(options, progress);
    let (corpus, identity_mm) = phases.corpus(&plan)?;
    let feature_seconds = phases.features(&features)?;
    let training = phases.training(&features)?;
    let models = phases.models(&training)?;
    let evaluations = phases.evaluation(&models)?;

    progress.phase("report");
    let outcome = Outcome {
        out: options.out.clone(),
        quick: options.quick,
        seed: options.seed,
        command_line: options.command_line.clone(),
        template: options.template.clone(),
        sizes: options.sizes.clone(),
        features,
        plan,
        identity_mm,
        corpus,
        feature_seconds,
        training,
        evaluations,
        timings: phases.timings,
        total_seconds: started.elapsed().as_secs_f64(),
    };
    write_report(outcome)
}

/// What the phases share: the options, where the corpus and its split are, how the corpus
/// is opened, and the seconds each phase took.
struct Phases<'a> {
    options: &'a ExperimentOptions,
    progress: &'a dyn Progress,
    corpus_dir: PathBuf,
    split_file: PathBuf,
    open: OpenOptions,
    timings: Vec<(String, f64)>,
}

impl<'a> Phases<'a> {
    fn new(options: &'a ExperimentOptions, progress: &'a dyn Progress) -> Self {
        Phases {
            options,
            progress,
            corpus_dir: options.out.join("corpus"),
            split_file: options.out.join("split.txt"),
            // The corpus's own frame rate: the FaceFormer layout would otherwise be read
            // at 60 fps.
            open: OpenOptions {
                fps: Some(options.sizes.fps),
                ..OpenOptions::default()
            },
            timings: Vec::new(),
        }
    }

    fn timed(&mut self, name: &str, since: Instant) {
        self.timings
            .push((name.to_string(), since.elapsed().as_secs_f64()));
    }

    /// 1. The corpus (kept when a resumed run finished it) and the split file; also the
    ///    identity amplitude it was made with.
    fn corpus(&mut self, plan: &CorpusPlan) -> Result<(hava_synth::SynthSummary, f64)> {
        let (options, progress) = (self.options, self.progress);
        progress.phase("corpus");
        let t = Instant::now();
        let mut synth =
            hava_synth::SynthOptions::new(&options.template, &options.rig, &self.corpus_dir);
        synth.seed = options.seed;
        synth.fps = options.sizes.fps;
        let previous = if options.resume {
            finished_corpus(&options.out)?
        } else {
            None
        };
        let corpus = match previous {
            Some(corpus) => {
                progress.note("corpus: kept from the interrupted run");
                corpus
            }
            None => {
                if self.corpus_dir.exists() {
                    // A corpus cut short: generation starts over in an empty folder.
                    std::fs::remove_dir_all(&self.corpus_dir)
                        .map_err(|e| ExperimentError::io(&self.corpus_dir, "cannot clear", e))?;
                }
                let corpus = hava_synth::generate_plan(&synth, &plan.synth_plan(), progress)?;
                let json = serde_json::to_string(&corpus).map_err(|e| {
                    ExperimentError::Options(format!("cannot serialise the corpus summary: {e}"))
                })?;
                write_text(&options.out.join(CORPUS_FILE), &json)?;
                corpus
            }
        };
        write_text(&self.split_file, &plan.split_file())?;
        self.timed("corpus", t);
        Ok((corpus, synth.identity_mm))
    }

    /// 2. The speech-content features of every sequence, precomputed once; returns the
    ///    seconds it took.
    fn features(&mut self, features: &FeatureChoice) -> Result<f64> {
        let progress = self.progress;
        progress.phase("features");
        let t = Instant::now();
        let cache = hava_features::setup::resolve_cache_dir(self.options.cache_dir.as_deref())?;
        let backend = hava_features::open_backend(
            &features.backend,
            features.dim,
            &Default::default(),
            Some(&cache),
        )?;
        let dataset = Dataset::open_with(&self.corpus_dir, &self.open)?;
        let feature_dir = hava_features::dataset_feature_dir(&self.corpus_dir, &features.backend);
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
            hava_features::precompute::precompute(backend.as_ref(), &[job], &feature_dir, &())?;
            progress.step(seq as u64 + 1, total as u64, &info.key());
        }
        drop(backend);
        let feature_seconds = t.elapsed().as_secs_f64();
        self.timed("features", t);
        Ok(feature_seconds)
    }

    /// 3. Stage 1 once per variant of [`VARIANTS`], then stage 2 (`pose`, the last record).
    fn training(&mut self, features: &FeatureChoice) -> Result<Vec<TrainingRecord>> {
        let (options, progress) = (self.options, self.progress);
        let base = base_config(options, features);
        let mut training = Vec::new();
        for variant in VARIANTS {
            let name = variant.name();
            progress.phase(&format!("train stage 1 {name}"));
            let t = Instant::now();
            let mut cfg = base.clone();
            cfg.variant = variant;
            let summary = hava_train::run(
                &self.train_options(Stage::Stage1, name, cfg, options.sizes.stage1_epochs),
                progress,
            )?;
            progress.note(&training_line(name, &summary));
            training.push(TrainingRecord {
                name: name.into(),
                summary,
                seconds: t.elapsed().as_secs_f64(),
            });
            self.timed(&format!("train {name}"), t);
        }
        progress.phase("train stage 2 pose");
        let t = Instant::now();
        let pose = hava_train::run(
            &self.train_options(Stage::Stage2, "pose", base, options.sizes.stage2_epochs),
            progress,
        )?;
        progress.note(&training_line("pose", &pose));
        training.push(TrainingRecord {
            name: "pose".into(),
            summary: pose,
            seconds: t.elapsed().as_secs_f64(),
        });
        self.timed("train pose", t);
        Ok(training)
    }

    fn train_options(
        &self,
        stage: Stage,
        name: &str,
        cfg: ModelConfig,
        epochs: usize,
    ) -> TrainOptions {
        let options = self.options;
        let mut o = TrainOptions::new(
            stage,
            &self.corpus_dir,
            options.out.join("runs").join(name),
            cfg,
        );
        o.config_origin = Some(format!("hava experiment synth ({name})"));
        o.data_options = self.open.clone();
        o.seed = Some(options.seed);
        o.epochs = Some(epochs);
        o.split = SplitChoice::File(self.split_file.clone());
        o.topology = Some(options.template.clone());
        o.rig = Some(options.rig.clone());
        o.cache_dir = options.cache_dir.clone();
        o.command_line = options.command_line.clone();
        o.resume = options.resume && o.out.join(hava_train::state::STATE_FILE).is_file();
        o
    }

    /// 4. `models/<variant>.safetensors` (the first holding PsM too), then the baselines.
    fn models(&self, training: &[TrainingRecord]) -> Result<Vec<ModelChoice>> {
        let models_dir = self.options.out.join("models");
        std::fs::create_dir_all(&models_dir)
            .map_err(|e| ExperimentError::io(&models_dir, "cannot create folder", e))?;
        let pose = &training[VARIANTS.len()].summary;
        let mut models = Vec::new();
        for (i, variant) in VARIANTS.iter().enumerate() {
            let path = models_dir.join(format!("{}.safetensors", variant.name()));
            let pose_ck = (i == 0).then_some(pose.best_checkpoint.as_path());
            assemble_checkpoint(
                &training[i].summary.best_checkpoint,
                pose_ck,
                self.options.sizes.fps,
                &path,
            )?;
            models.push(ModelChoice::Checkpoint(path));
        }
        models.push(ModelChoice::StaticTemplate);
        models.push(ModelChoice::MeanOffset);
        Ok(models)
    }

    /// 5. hava-eval on every held-out condition under every noise setting.
    fn evaluation(&mut self, models: &[ModelChoice]) -> Result<Vec<EvaluationRecord>> {
        let (options, progress) = (self.options, self.progress);
        let mut evaluations = Vec::new();
        for condition in Condition::ALL {
            for snr in NOISE_SNR_DB {
                let label = format!("eval {} {}", condition.slug(), noise_slug(snr));
                progress.phase(&label);
                let t = Instant::now();
                let rel = format!("eval/{}/{}", condition.slug(), noise_slug(snr));
                let mut e = EvalOptions::new(&self.corpus_dir, models.to_vec());
                e.open = self.open.clone();
                e.split_file = Some(self.split_file.clone());
                e.split = condition.split().into();
                e.train_split = "train".into();
                e.noise_snr_db = snr;
                e.noise_seed = options.seed;
                e.topology = Some(options.template.clone());
                e.out = Some(options.out.join(&rel));
                e.feature_cache_dir = options.cache_dir.clone();
                let report = hava_eval::run(&e, &EvalProgress::new(progress))?;
                evaluations.push(EvaluationRecord {
                    condition,
                    noise_snr_db: snr,
                    dir: rel,
                    report,
                    seconds: t.elapsed().as_secs_f64(),
                });
                self.timed(&label, t);
            }
        }
        Ok(evaluations)
    }
}

/// The configuration every training starts from: the chosen features and the sizes'
/// batch and rates, with the default model's articulation recipe.
fn base_config(options: &ExperimentOptions, features: &FeatureChoice) -> ModelConfig {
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
    base
}

/// 6. `report.md` and `report.json` from the outcome.
fn write_report(outcome: Outcome) -> Result<ExperimentSummary> {
    let report_md = outcome.out.join("report.md");
    let report_json = outcome.out.join("report.json");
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

/// hava-eval's progress, forwarded as items of the experiment's evaluation phase: each
/// sequence as `<model>: <key>` (item counts are not known up front: `total` is 0), the
/// model taken from the phase hava-eval starts for it.
struct EvalProgress<'a> {
    outer: &'a dyn Progress,
    model: Mutex<String>,
}

impl<'a> EvalProgress<'a> {
    fn new(outer: &'a dyn Progress) -> Self {
        EvalProgress {
            outer,
            model: Mutex::new(String::new()),
        }
    }
}

impl Progress for EvalProgress<'_> {
    fn phase(&self, model: &str) {
        *self.model.lock().unwrap_or_else(|e| e.into_inner()) = model.to_string();
    }
    fn step(&self, _done: u64, _total: u64, key: &str) {
        let model = self.model.lock().unwrap_or_else(|e| e.into_inner()).clone();
        self.outer.step(0, 0, &format!("{model}: {key}"));
    }
}
