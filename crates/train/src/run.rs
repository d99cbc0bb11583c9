//! The training loop both stages share: epochs of planned batches, Adam, validation each
//! epoch, best/last checkpoints, resume state, metrics and progress. Each stage supplies
//! a [`Task`]: its batches, its step and its validation.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::Tensor;
use candle_nn::VarMap;
use hava_data::{Dataset, SplitSpec};
use hava_model::checkpoint::{self, Checkpoint, CheckpointMeta, Expected};
use hava_model::{LrSchedule, ModelConfig};
use hava_progress::Progress;
use serde_json::json;

use crate::error::{Result, TrainError};
use crate::options::{Losses, RunSummary, SplitChoice, Stage, TrainOptions};
use crate::plan::{Purpose, rng_for};
use crate::state::{
    Accum, BEST_FILE, LAST_FILE, METRICS_FILE, MetricsLog, PLOT_FILE, Position, STATE_FILE,
    load_state, plot_losses, save_state,
};
use hava_model::adam::{Adam, AdamParams};

/// One stage's part of the loop.
pub(crate) trait Task {
    type Batch;
    /// The batches of `epoch`, in order (a function of the seed and epoch only).
    fn plan(&self, epoch: u64) -> Vec<Self::Batch>;
    /// Mesh frames in a batch (for throughput).
    fn frames(&self, batch: &Self::Batch) -> usize;
    /// Loss of `batch` before the update, its parts, and the update.
    fn step(&mut self, batch: &Self::Batch, adam: &mut Adam) -> Result<Losses>;
    /// Losses over the validation sequences.
    fn validate(&self) -> Result<Losses>;
    /// The same losses for the trivial prediction.
    fn baseline(&self) -> Result<Losses>;
}

/// The sequences a run trains and validates on.
pub(crate) struct Split {
    pub train: Vec<usize>,
    pub val: Vec<usize>,
    pub description: String,
}

/// Resolves the split choice on `dataset`.
pub(crate) fn split_dataset(dataset: &Dataset, options: &TrainOptions, seed: u64) -> Result<Split> {
    let named = |spec: &SplitSpec| -> Result<(Vec<usize>, Vec<usize>)> {
        Ok((
            dataset.split(spec, &options.train_split)?,
            dataset.split(spec, &options.val_split)?,
        ))
    };
    match &options.split {
        SplitChoice::File(path) => {
            let spec = SplitSpec::from_file(path)?;
            let (train, val) = named(&spec)?;
            for (name, list) in [(&options.train_split, &train), (&options.val_split, &val)] {
                if list.is_empty() {
                    return Err(TrainError::Dataset {
                        path: path.clone(),
                        message: format!(
                            "split '{name}' selects no sequence of {}",
                            options.data.display()
                        ),
                    });
                }
            }
            Ok(Split {
                train,
                val,
                description: format!("split file {}", path.display()),
            })
        }
        SplitChoice::Auto => {
            let (train, val) = named(&SplitSpec::vocaset_standard())?;
            if !train.is_empty() && !val.is_empty() {
                return Ok(Split {
                    train,
                    val,
                    description: "vocaset standard".into(),
                });
            }
            tracing::warn!(
                "{}: the subjects are not VOCASET's standard split; holding out {:.0}% of the sequences (seed {seed}) for validation",
                options.data.display(),
                options.holdout_fraction * 100.0
            );
            holdout(dataset, options, seed)
        }
        SplitChoice::Holdout => holdout(dataset, options, seed),
    }
}

fn holdout(dataset: &Dataset, options: &TrainOptions, seed: u64) -> Result<Split> {
    let n = dataset.len();
    let f = options.holdout_fraction;
    if !(f.is_finite() && f > 0.0 && f < 1.0) {
        return Err(TrainError::Options(format!(
            "hold-out fraction {f} must be between 0 and 1"
        )));
    }
    if n < 2 {
        return Err(TrainError::Dataset {
            path: options.data.clone(),
            message: format!("{n} usable sequence(s): need at least 2 to hold one out"),
        });
    }
    let held = ((n as f64 * f).round() as usize).clamp(1, n - 1);
    let mut order: Vec<usize> = (0..n).collect();
    rng_for(seed, Purpose::Holdout, 0).shuffle(&mut order);
    let mut val = order[..held].to_vec();
    let mut train = order[held..].to_vec();
    val.sort_unstable();
    train.sort_unstable();
    Ok(Split {
        train,
        val,
        description: format!("held out {held} of {n} sequences (seed {seed})"),
    })
}

/// The git revision of the source tree this crate was built from, if git can tell.
fn git_revision() -> Option<String> {
    let out = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
}

/// The effective config with the epoch count zeroed: what a resumed run must match.
fn resumable_config(cfg: &ModelConfig) -> String {
    let mut c = cfg.clone();
    c.train.stage1.epochs = 1;
    c.train.stage2.epochs = 1;
    c.to_toml_string()
}

pub(crate) fn losses_json(l: &Losses) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    m.insert("total".into(), json!(l.total));
    for (k, v) in &l.parts {
        m.insert(k.clone(), json!(v));
    }
    serde_json::Value::Object(m)
}

/// Why stored weights do not fit the model's variables.
enum WeightMismatch {
    Missing(String),
    Shape {
        name: String,
        stored: Vec<usize>,
        model: Vec<usize>,
    },
}

/// Sets every variable of `varmap` from `stored` (a resume state's or a checkpoint's
/// weights, by name); the first variable that is missing or of another shape is reported.
fn copy_weights<'a>(
    varmap: &VarMap,
    stored: impl Fn(&str) -> Option<&'a Tensor>,
) -> Result<std::result::Result<(), WeightMismatch>> {
    let vars = varmap.data().lock().unwrap_or_else(|e| e.into_inner());
    for (name, var) in vars.iter() {
        let Some(w) = stored(name) else {
            return Ok(Err(WeightMismatch::Missing(name.clone())));
        };
        if w.dims() != var.as_tensor().dims() {
            return Ok(Err(WeightMismatch::Shape {
                name: name.clone(),
                stored: w.dims().to_vec(),
                model: var.as_tensor().dims().to_vec(),
            }));
        }
        var.set(w)?;
    }
    Ok(Ok(()))
}

/// Everything the loop needs besides the task.
pub(crate) struct Loop<'a> {
    pub options: &'a TrainOptions,
    pub cfg: ModelConfig,
    pub seed: u64,
    pub epochs: u64,
    pub lr: f64,
    /// How the rate moves from `lr` over the run's steps, and the final ratio.
    pub lr_schedule: (LrSchedule, f64),
    pub varmap: VarMap,
    pub split: Split,
    pub train_frames: usize,
    /// What checkpoints record about the mesh: vertex count and topology hash.
    pub vertex_count: usize,
    pub topology_hash: u64,
    /// Extra provenance of the stage (input definitions, topology source, ...).
    pub provenance_extra: serde_json::Value,
}

impl Loop<'_> {
    fn provenance(&self) -> serde_json::Value {
        let data = std::fs::canonicalize(&self.options.data).unwrap_or(self.options.data.clone());
        let git = self.options.git_revision.clone().or_else(git_revision);
        json!({
            "tool": format!("hava-train {}", env!("CARGO_PKG_VERSION")),
            "stage": self.options.stage.name(),
            "command_line": self.options.command_line,
            "data_dir": data,
            "config_origin": self.options.config_origin,
            "epochs": self.epochs,
            "seed": self.seed,
            "lr": self.lr,
            "lr_schedule": self.lr_schedule.0,
            "lr_final_ratio": self.lr_schedule.1,
            "split": self.split.description,
            "git_revision": git,
            "init": self.options.init.as_ref().map(|p| p.display().to_string()),
            "extra": self.provenance_extra,
        })
    }

    fn save_checkpoint(&self, path: &Path, extra: serde_json::Value) -> Result<()> {
        let mut provenance = self.provenance();
        provenance["checkpoint"] = extra;
        let meta = CheckpointMeta {
            config: self.cfg.clone(),
            vertex_count: self.vertex_count,
            topology_hash: self.topology_hash,
            provenance,
        };
        checkpoint::save(path, &meta, &checkpoint::varmap_tensors(&self.varmap))?;
        Ok(())
    }

    /// Copies `path`'s weights into the stage's variables (a warm start): each variable
    /// must be there with its shape, on the same mesh and features.
    fn init_weights(&self, path: &Path) -> Result<()> {
        let mesh = self.vertex_count > 0;
        let expected = Expected {
            vertex_count: mesh.then_some(self.vertex_count),
            topology_hash: mesh.then_some(self.topology_hash),
            feature_backend: mesh.then(|| self.cfg.features.backend.clone()),
            feature_dim: mesh.then_some(self.cfg.features.dim),
        };
        let ck = Checkpoint::load(path, &expected, &self.options.device)?;
        let init_err = |message: String| {
            TrainError::Options(format!(
                "{}: cannot start from this checkpoint: {message}",
                path.display()
            ))
        };
        match copy_weights(&self.varmap, |name| ck.tensors.get(name))? {
            Ok(()) => Ok(()),
            Err(WeightMismatch::Missing(name)) => Err(init_err(format!(
                "it lacks '{name}' (a {} model?)",
                self.options.stage.name()
            ))),
            Err(WeightMismatch::Shape {
                name,
                stored,
                model,
            }) => Err(init_err(format!(
                "'{name}' is {stored:?}, this config's is {model:?}"
            ))),
        }
    }

    /// Runs (or resumes) the loop to the end or to `stop_after`.
    pub fn run<T: Task>(self, task: &mut T, progress: &dyn Progress) -> Result<RunSummary> {
        let files = RunFiles::in_folder(&self.options.out);
        // A killed run's half-written checkpoints and logs (hidden, never under a final
        // name) are of no use to anyone; a live writer's are kept. Best effort: a folder
        // that cannot be read fails just below with a clearer error.
        let _ = hava_io::atomic::sweep_stale_temporaries(&self.options.out, false);
        let mut adam = Adam::new(&self.varmap, AdamParams::with_lr(self.lr))?;
        let baseline = task.baseline()?;
        let (pos, log) = if self.options.resume {
            self.resume(&files, &mut adam)?
        } else {
            self.start(&files, &baseline)?
        };
        let clock = Clock {
            session: Instant::now(),
            elapsed_before: pos.elapsed_s,
            step_seconds: 0.0,
            step_frames: 0,
        };
        let mut state = RunState {
            pos,
            log,
            adam,
            clock,
        };
        let mut finished = true;
        while state.pos.epoch < self.epochs {
            let plan = task.plan(state.pos.epoch);
            progress.phase(&format!(
                "{} epoch {}/{}",
                self.options.stage.name(),
                state.pos.epoch + 1,
                self.epochs
            ));
            if !self.train_epoch(task, &plan, &files, &mut state, progress)? {
                finished = false;
                break;
            }
            self.end_epoch(task, &files, &mut state, progress)?;
        }
        let RunState { pos, clock, .. } = state;

        Ok(RunSummary {
            stage: self.options.stage,
            run_dir: self.options.out.clone(),
            finished,
            steps: pos.step,
            epochs_completed: pos.epoch,
            epochs: self.epochs,
            seed: self.seed,
            split: self.split.description.clone(),
            train_sequences: self.split.train.len(),
            val_sequences: self.split.val.len(),
            train_frames: self.train_frames,
            baseline_val: baseline,
            best_val: pos.best_val,
            best_epoch: pos.best_epoch,
            last_val: pos.last_val,
            frames_per_second: clock.frames_per_second(),
            loss_plot: files.plot.is_file().then_some(files.plot),
            best_checkpoint: files.best,
            last_checkpoint: files.last,
            metrics: files.metrics,
        })
    }

    /// The position, weights and optimiser of the run in the folder, after checking that it
    /// is this stage with this config.
    fn resume(&self, files: &RunFiles, adam: &mut Adam) -> Result<(Position, MetricsLog)> {
        let stage = self.options.stage;
        let saved = load_state(&files.state, &self.options.device)?;
        let p = saved.position;
        let resume_err = |message: String| TrainError::Resume {
            path: files.state.clone(),
            message,
        };
        if p.stage != stage.name() {
            return Err(resume_err(format!(
                "the run in this folder is {}, not {}",
                p.stage,
                stage.name()
            )));
        }
        if p.config != resumable_config(&self.cfg) {
            return Err(resume_err(
                "the model or training config differs from the one the run started with \
                 (only the epoch count may change on resume)"
                    .into(),
            ));
        }
        match copy_weights(&self.varmap, |name| saved.weights.get(name))? {
            Ok(()) => {}
            Err(WeightMismatch::Missing(name)) => {
                return Err(resume_err(format!("weights lack '{name}'")));
            }
            Err(WeightMismatch::Shape {
                name,
                stored,
                model,
            }) => {
                return Err(resume_err(format!(
                    "'{name}' is {stored:?}, the model's is {model:?}"
                )));
            }
        }
        adam.load_state(&saved.optimizer, p.adam_step)
            .map_err(|e| resume_err(e.to_string()))?;
        let mut log = MetricsLog::reopen(&files.metrics, p.metrics_lines)?;
        log.append(
            &json!({"kind": "resume", "stage": stage.name(), "step": p.step,
            "epoch": p.epoch, "batch": p.batch, "time_s": p.elapsed_s}),
        )?;
        Ok((p, log))
    }

    /// A new run in an empty folder: the warm start, the config and the metrics' first line.
    fn start(&self, files: &RunFiles, baseline: &Losses) -> Result<(Position, MetricsLog)> {
        let out = &self.options.out;
        std::fs::create_dir_all(out)
            .map_err(|e| TrainError::io(out, "cannot create run folder", e))?;
        if files.state.exists() {
            return Err(TrainError::Options(format!(
                "{} already holds a run: pass --resume to continue it, or choose another folder",
                out.display()
            )));
        }
        if let Some(init) = &self.options.init {
            self.init_weights(init)?;
        }
        let cfg_path = out.join("config.toml");
        std::fs::write(&cfg_path, self.cfg.to_toml_string())
            .map_err(|e| TrainError::io(&cfg_path, "cannot write run config", e))?;
        let mut log = MetricsLog::create(&files.metrics)?;
        log.append(&json!({"kind": "start", "provenance": self.provenance(),
            "train_sequences": self.split.train.len(), "val_sequences": self.split.val.len(),
            "train_frames": self.train_frames, "baseline_val": losses_json(baseline)}))?;
        let p = Position {
            stage: self.options.stage.name().into(),
            seed: self.seed,
            config: resumable_config(&self.cfg),
            epoch: 0,
            batch: 0,
            step: 0,
            adam_step: 0,
            best_val: None,
            best_epoch: None,
            last_val: None,
            epoch_accum: Accum::default(),
            log_accum: Accum::default(),
            elapsed_s: 0.0,
            metrics_lines: log.lines(),
        };
        Ok((p, log))
    }

    /// Saves the resume state at `pos`.
    fn save(&self, files: &RunFiles, state: &mut RunState) -> Result<()> {
        let RunState {
            pos,
            log,
            adam,
            clock,
        } = state;
        pos.adam_step = adam.step_count();
        pos.metrics_lines = log.lines();
        pos.elapsed_s = clock.elapsed_s();
        save_state(
            &files.state,
            pos,
            &checkpoint::varmap_tensors(&self.varmap),
            &adam.state_tensors(),
        )
    }

    /// The batches of `pos.epoch` from `pos.batch` on; false when `stop_after` stopped it
    /// (the state saved at that batch).
    fn train_epoch<T: Task>(
        &self,
        task: &mut T,
        plan: &[T::Batch],
        files: &RunFiles,
        state: &mut RunState,
        progress: &dyn Progress,
    ) -> Result<bool> {
        let epoch = state.pos.epoch;
        let stage = self.options.stage.name();
        for (k, batch) in plan.iter().enumerate().skip(state.pos.batch as usize) {
            if self.options.stop_after.is_some_and(|n| state.pos.step >= n) {
                state.pos.batch = k as u64;
                self.save(files, state)?;
                progress.note(&format!("stopped at step {}", state.pos.step));
                return Ok(false);
            }
            let frames = task.frames(batch);
            // From the planned position alone, so a resumed run takes the same rates.
            let (schedule, final_ratio) = self.lr_schedule;
            let planned = epoch * plan.len() as u64 + k as u64;
            let total = self.epochs * plan.len() as u64;
            state
                .adam
                .set_learning_rate(schedule.at(self.lr, final_ratio, planned, total));
            let t0 = Instant::now();
            let losses = task.step(batch, &mut state.adam)?;
            state.clock.step_seconds += t0.elapsed().as_secs_f64();
            state.clock.step_frames += frames as u64;
            state.pos.step += 1;
            if !losses.total.is_finite() {
                return Err(TrainError::Diverged {
                    step: state.pos.step,
                    loss: losses.total as f32,
                });
            }
            state
                .pos
                .epoch_accum
                .add(losses.total, &losses.parts, frames);
            state.pos.log_accum.add(losses.total, &losses.parts, frames);
            let fps = state.clock.frames_per_second();
            progress.step(
                k as u64 + 1,
                plan.len() as u64,
                &format!("loss {:.5} | {fps:.1} frames/s", losses.total),
            );
            if state.pos.step.is_multiple_of(self.options.log_every.max(1)) {
                state.log.append(&json!({"kind": "step", "stage": stage, "step": state.pos.step,
                    "epoch": epoch, "batch": k + 1, "train": losses_json(&state.pos.log_accum.mean()),
                    "lr": state.adam.params().lr, "frames_per_s": fps, "time_s": state.clock.elapsed_s()}))?;
                state.pos.log_accum = Accum::default();
            }
            if state
                .pos
                .step
                .is_multiple_of(self.options.save_every.max(1))
                && k + 1 < plan.len()
            {
                state.pos.batch = k as u64 + 1;
                self.save(files, state)?;
            }
        }
        Ok(true)
    }

    /// Validation, the epoch's metrics line and note, the best and last checkpoints, the
    /// resume state and the loss plot.
    fn end_epoch<T: Task>(
        &self,
        task: &T,
        files: &RunFiles,
        state: &mut RunState,
        progress: &dyn Progress,
    ) -> Result<()> {
        let stage = self.options.stage.name();
        let epoch = state.pos.epoch;
        let val = task.validate()?;
        let improved = state
            .pos
            .best_val
            .as_ref()
            .is_none_or(|b| val.total < b.total);
        state
            .log
            .append(&json!({"kind": "epoch", "stage": stage, "epoch": epoch,
            "step": state.pos.step, "train": losses_json(&state.pos.epoch_accum.mean()),
            "val": losses_json(&val), "best": improved, "lr": state.adam.params().lr,
            "time_s": state.clock.elapsed_s()}))?;
        let summary = format!(
            "{stage} epoch {}/{}: train {:.6}, val {:.6}{}",
            epoch + 1,
            self.epochs,
            state.pos.epoch_accum.mean().total,
            val.total,
            if improved { " (best)" } else { "" }
        );
        // A note, which the CLI prints once; at debug level, so logs get it even when
        // the progress is silent without the CLI printing it twice.
        progress.note(&summary);
        tracing::debug!("{summary}");
        let info = json!({"epoch": epoch, "step": state.pos.step, "val": losses_json(&val)});
        if improved {
            self.save_checkpoint(&files.best, info.clone())?;
            state.pos.best_val = Some(val.clone());
            state.pos.best_epoch = Some(epoch);
        }
        self.save_checkpoint(&files.last, info)?;
        state.pos.last_val = Some(val);
        state.pos.epoch += 1;
        state.pos.batch = 0;
        state.pos.epoch_accum = Accum::default();
        self.save(files, state)?;
        if let Err(e) = plot_losses(&files.plot, &state.log.records()?, &format!("hava {stage}")) {
            tracing::warn!("{e}");
        }
        Ok(())
    }
}

/// What the loop moves forward: the position, the metrics log, the optimiser, the clock.
struct RunState {
    pos: Position,
    log: MetricsLog,
    adam: Adam,
    clock: Clock,
}

/// The files a run keeps in its folder.
struct RunFiles {
    state: PathBuf,
    metrics: PathBuf,
    best: PathBuf,
    last: PathBuf,
    plot: PathBuf,
}

impl RunFiles {
    fn in_folder(out: &Path) -> RunFiles {
        RunFiles {
            state: out.join(STATE_FILE),
            metrics: out.join(METRICS_FILE),
            best: out.join(BEST_FILE),
            last: out.join(LAST_FILE),
            plot: out.join(PLOT_FILE),
        }
    }
}

/// Time spent: the run's before this session plus this session's, and the steps' own
/// (for throughput).
struct Clock {
    session: Instant,
    elapsed_before: f64,
    step_seconds: f64,
    step_frames: u64,
}

impl Clock {
    fn elapsed_s(&self) -> f64 {
        self.elapsed_before + self.session.elapsed().as_secs_f64()
    }

    fn frames_per_second(&self) -> f64 {
        self.step_frames as f64 / self.step_seconds.max(1e-9)
    }
}

/// A `(len, ...)` f32 tensor from values.
pub(crate) fn tensor(
    values: Vec<f32>,
    shape: &[usize],
    device: &candle_core::Device,
) -> Result<Tensor> {
    Ok(Tensor::from_vec(values, shape, device)?)
}

/// `(seq, frames)` pairs for sequence indices.
pub(crate) fn with_frames(dataset: &Dataset, seqs: &[usize]) -> Result<Vec<(usize, usize)>> {
    seqs.iter()
        .map(|&s| Ok((s, dataset.info(s)?.frames)))
        .collect()
}

/// The cache folder for inputs of `kind` in the run folder.
pub(crate) fn cache_dir(out: &Path, kind: &str) -> PathBuf {
    out.join("cache").join(kind)
}

/// Validates numbers the loop relies on.
pub(crate) fn check_options(options: &TrainOptions) -> Result<()> {
    if options.log_every == 0 || options.save_every == 0 {
        return Err(TrainError::Options(
            "log and save intervals must be at least 1 step".into(),
        ));
    }
    options
        .effective_config()
        .validate()
        .map_err(TrainError::Options)?;
    if options.stage == Stage::Stage1 && options.effective_config().train.stage1.batch < 1 {
        return Err(TrainError::Options(
            "stage-1 batch must be at least 1 frame".into(),
        ));
    }
    Ok(())
}

/// Per-part sums over elements, turned into means at the end (validation).
#[derive(Default)]
pub(crate) struct Sums {
    sums: BTreeMap<&'static str, (f64, f64)>,
}

impl Sums {
    pub fn add(&mut self, name: &'static str, sum: f64, count: f64) {
        let e = self.sums.entry(name).or_default();
        e.0 += sum;
        e.1 += count;
    }
    pub fn mean(&self, name: &str) -> f64 {
        self.sums
            .get(name)
            .map_or(0.0, |&(s, c)| if c > 0.0 { s / c } else { 0.0 })
    }
}
