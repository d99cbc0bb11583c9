//! Stage 2: log-mel frames (one per mesh frame) -> head rotation, trained on windows of
//! `seq_len` frames from the sequences that have a pose track, loss
//! `hava_model::train::stage2_loss` (mean squared L2 of the rotation-vector error).
//!
//! Targets are the paper's `p_0^-1 p_i` with `p_0` the first frame of each window: the
//! PsM starts every window from a zero state, so it can only know motion since the
//! window began, and at inference it predicts motion since the clip began.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use hava_data::Dataset;
use hava_model::checkpoint::{Checkpoint, Expected};
use hava_model::init::seeded_var_builder;
use hava_model::train::stage2_loss;
use hava_model::{ModelConfig, Psm};
use hava_pose::Rotation;
use hava_progress::Progress;
use serde_json::json;

use crate::error::{Result, TrainError};
use crate::inputs::{
    RowStore, aligned_rows, input_statistics, insert_input_statistics, psm_mel_backend,
};
use crate::options::{Losses, RunSummary, TrainOptions};
use crate::plan::{Span, stage2_epoch, stage2_validation};
use crate::run::{Loop, Split, Sums, Task, cache_dir, split_dataset, tensor, with_frames};
use hava_model::adam::Adam;

/// Predicted rotation vectors of a batch of windows, `B x T x 3` values; `None`: zeros.
type Predictor<'a> = dyn Fn(&[Span]) -> Result<Option<Vec<f32>>> + 'a;

/// PsM inputs and targets of the sequences a run uses.
struct Stage2Inputs {
    mels: RowStore,
    poses: HashMap<usize, Vec<Rotation>>,
}

pub(crate) struct Stage2Task {
    model: Psm,
    mels: RowStore,
    poses: HashMap<usize, Vec<Rotation>>,
    train: Vec<(usize, usize)>,
    val: Vec<(usize, usize)>,
    seq_len: usize,
    batch: usize,
    seed: u64,
    device: Device,
}

impl Stage2Task {
    fn inputs(&self, spans: &[Span]) -> Result<Tensor> {
        let m = self.mels.dim();
        let mut values = vec![0f32; spans.len() * self.seq_len * m];
        for (chunk, s) in values.chunks_exact_mut(self.seq_len * m).zip(spans) {
            self.mels.read(s.seq, s.start..s.start + s.len, chunk)?;
        }
        tensor(values, &[spans.len(), self.seq_len, m], &self.device)
    }

    /// Window-relative rotation vectors, `(B, T, 3)` values.
    fn target_values(&self, spans: &[Span]) -> Result<Vec<f32>> {
        let mut values = Vec::with_capacity(spans.len() * self.seq_len * 3);
        for s in spans {
            let track = self.poses.get(&s.seq).ok_or_else(|| {
                TrainError::Options(format!("no pose loaded for sequence {}", s.seq))
            })?;
            let base = track[s.start];
            for r in &track[s.start..s.start + s.len] {
                values.extend(r.relative_to(&base).to_rotvec().map(|c| c as f32));
            }
        }
        Ok(values)
    }

    /// Validation losses of `predict` (rotation vectors, `None`: the zero pose).
    fn evaluate(&self, predict: &Predictor) -> Result<Losses> {
        let mut sums = Sums::default();
        for spans in stage2_validation(&self.val, self.seq_len, self.batch) {
            let target = self.target_values(&spans)?;
            let pred = predict(&spans)?;
            for (k, t) in target.chunks_exact(3).enumerate() {
                let p = pred
                    .as_ref()
                    .map_or([0.0; 3], |p| [p[3 * k], p[3 * k + 1], p[3 * k + 2]]);
                let sq: f64 = (0..3).map(|i| f64::from(p[i] - t[i]).powi(2)).sum();
                sums.add("sq", sq, 1.0);
                let to = |v: [f32; 3]| Rotation::from_rotvec(v.map(f64::from));
                sums.add(
                    "angle",
                    to(p).angle_to(&to([t[0], t[1], t[2]])).to_degrees(),
                    1.0,
                );
            }
        }
        Ok(Losses {
            total: sums.mean("sq"),
            parts: BTreeMap::from([("angle_deg".to_string(), sums.mean("angle"))]),
        })
    }
}

impl Task for Stage2Task {
    type Batch = Vec<Span>;

    fn plan(&self, epoch: u64) -> Vec<Vec<Span>> {
        stage2_epoch(&self.train, self.seq_len, self.batch, self.seed, epoch)
    }

    fn frames(&self, batch: &Vec<Span>) -> usize {
        batch.iter().map(|s| s.len).sum()
    }

    fn step(&mut self, spans: &Vec<Span>, adam: &mut Adam) -> Result<Losses> {
        let mels = self.inputs(spans)?;
        let target = tensor(
            self.target_values(spans)?,
            &[spans.len(), self.seq_len, 3],
            &self.device,
        )?;
        let pred = self.model.forward(&mels)?;
        let loss = stage2_loss(&pred, &target)?;
        adam.backward_step(&loss)?;
        Ok(Losses {
            total: loss.to_scalar::<f32>()? as f64,
            parts: BTreeMap::new(),
        })
    }

    fn validate(&self) -> Result<Losses> {
        self.evaluate(&|spans| {
            let pred = self.model.forward(&self.inputs(spans)?)?;
            Ok(Some(pred.flatten_all()?.to_vec1::<f32>()?))
        })
    }

    fn baseline(&self) -> Result<Losses> {
        self.evaluate(&|_| Ok(None))
    }
}

struct Prepared {
    dataset: Dataset,
    split: Split,
    cfg: ModelConfig,
    inputs: Stage2Inputs,
    skipped: usize,
}

/// Keeps the sequences with a pose track at least `seq_len` long.
fn with_pose(
    dataset: &Dataset,
    seqs: &[usize],
    seq_len: usize,
    skipped: &mut usize,
) -> Result<Vec<usize>> {
    let mut out = Vec::new();
    for &s in seqs {
        let info = dataset.info(s)?;
        if !info.has_pose {
            tracing::warn!("{}: no pose track; skipped for stage 2", info.key());
            *skipped += 1;
        } else if info.frames < seq_len {
            tracing::warn!(
                "{}: {} frames, shorter than one {seq_len}-frame window; skipped for stage 2",
                info.key(),
                info.frames
            );
            *skipped += 1;
        } else {
            out.push(s);
        }
    }
    Ok(out)
}

fn prepare(options: &TrainOptions, seed: u64, progress: &dyn Progress) -> Result<Prepared> {
    crate::run::check_options(options)?;
    let cfg = options.effective_config();
    let dataset = Dataset::open_with(&options.data, &options.data_options)?;
    let mut split = split_dataset(&dataset, options, seed)?;
    let seq_len = cfg.train.stage2.seq_len;
    let mut skipped = 0;
    split.train = with_pose(&dataset, &split.train, seq_len, &mut skipped)?;
    split.val = with_pose(&dataset, &split.val, seq_len, &mut skipped)?;
    for (name, list) in [("training", &split.train), ("validation", &split.val)] {
        if list.is_empty() {
            return Err(TrainError::Dataset {
                path: options.data.clone(),
                message: format!(
                    "no {name} sequence has a pose track of at least {seq_len} frames \
                     (poses_npy/<subject>_<sentence>.npy; `hava augment-pose` adds them)"
                ),
            });
        }
    }
    let mut all: Vec<usize> = split.train.iter().chain(&split.val).copied().collect();
    all.sort_unstable();
    let mut poses = HashMap::new();
    for &s in &all {
        let track = dataset.pose(s)?.ok_or_else(|| TrainError::Dataset {
            path: options.data.clone(),
            message: format!(
                "{}: pose track vanished",
                dataset.info(s).map(|i| i.key()).unwrap_or_default()
            ),
        })?;
        poses.insert(s, track.rotations());
    }
    let backend = psm_mel_backend(cfg.psm.mels)?;
    progress.phase("stage2 log-mel");
    let mels = RowStore::build(
        &dataset,
        &all,
        cfg.psm.mels,
        &cache_dir(&options.out, "log-mel"),
        options.memory_budget,
        &mut |seq| aligned_rows(&dataset, seq, &backend),
        progress,
    )?;
    Ok(Prepared {
        dataset,
        split,
        cfg,
        inputs: Stage2Inputs { mels, poses },
        skipped,
    })
}

fn task(
    dataset: &Dataset,
    split: &Split,
    cfg: &ModelConfig,
    inputs: Stage2Inputs,
    model: Psm,
    seed: u64,
    options: &TrainOptions,
) -> Result<Stage2Task> {
    Ok(Stage2Task {
        model,
        mels: inputs.mels,
        poses: inputs.poses,
        train: with_frames(dataset, &split.train)?,
        val: with_frames(dataset, &split.val)?,
        seq_len: cfg.train.stage2.seq_len,
        batch: cfg.train.stage2.batch,
        seed,
        device: options.device.clone(),
    })
}

/// Trains (or resumes) stage 2 as `options` say.
pub fn train(options: &TrainOptions, seed: u64, progress: &dyn Progress) -> Result<RunSummary> {
    let p = prepare(options, seed, progress)?;
    let varmap = VarMap::new();
    insert_input_statistics(
        &varmap,
        "psm.",
        input_statistics(&p.inputs.mels, &p.dataset, &p.split.train)?,
        &options.device,
    )?;
    let vb = seeded_var_builder(&varmap, seed, &options.device);
    let model = Psm::new(&p.cfg, vb.pp("psm"))?;
    let mut task = task(&p.dataset, &p.split, &p.cfg, p.inputs, model, seed, options)?;
    let train_frames = task.train.iter().map(|t| t.1).sum();
    let lp = Loop {
        options,
        cfg: p.cfg.clone(),
        seed,
        epochs: p.cfg.train.stage2.epochs as u64,
        lr: p.cfg.train.stage2.lr,
        lr_schedule: (hava_model::LrSchedule::Constant, 1.0),
        varmap,
        split: p.split,
        train_frames,
        // The PsM is mesh-independent.
        vertex_count: 0,
        topology_hash: 0,
        provenance_extra: json!({
            "psm_input": "log-mel (hava-features LogMel, 16 kHz, n_fft 512, hop 160, win 400), \
                          linearly interpolated to the mesh frame rate, normalised per band \
                          by the training frames' mean and std (psm.input_norm.*)",
            "target": "rotation vector of p_0^-1 p_i, p_0 = first frame of each window",
            "sequences_skipped": p.skipped,
        }),
    };
    lp.run(&mut task, progress)
}

/// The validation losses of a stage-2 checkpoint on the validation split `options` select.
pub fn evaluate(
    options: &TrainOptions,
    seed: u64,
    checkpoint: &Path,
    progress: &dyn Progress,
) -> Result<Losses> {
    let p = prepare(options, seed, progress)?;
    let ck = Checkpoint::load(checkpoint, &Expected::default(), &options.device)?;
    let model = ck.psm()?;
    task(&p.dataset, &p.split, &p.cfg, p.inputs, model, seed, options)?.validate()
}
