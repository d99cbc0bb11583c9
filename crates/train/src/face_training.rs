//! Stage 1: speech-feature windows -> vertices, trained on chunks of consecutive frames of
//! one sequence (so the velocity term compares true neighbours), loss
//! `L1(y, y^) + lambda * L1(velocity)` exactly as `hava_model::train::stage1_loss`.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use hava_audio::align::WindowPlacement;
use hava_data::Dataset;
use hava_engine::FusedFsmOp;
use hava_mesh::{Csr, Mesh};
use hava_model::checkpoint::{Checkpoint, Expected};
use hava_model::init::seeded_var_builder;
use hava_model::{ModelConfig, Stage1};
use hava_progress::Progress;
use serde_json::json;

use crate::error::{Result, TrainError};
use crate::inputs::{
    RowPerturbation, RowStore, aligned_rows, input_statistics, insert_input_statistics,
    stage1_backend,
};
use crate::options::{Losses, RunSummary, TrainOptions};
use crate::plan::{Span, sequential_chunks, stage1_epoch};
use crate::run::{Loop, Split, Sums, Task, cache_dir, split_dataset, tensor, with_frames};
use hava_model::adam::Adam;

/// The graph stage 1 convolves over: neighbour lists, topology hash, where it came from.
pub struct Topology {
    pub csr: Csr,
    pub hash: u64,
    pub source: String,
}

/// The faces from `options.topology`, else the dataset's own; checked against the
/// dataset's vertex count.
pub fn topology(options: &TrainOptions, dataset: &Dataset, vertices: usize) -> Result<Topology> {
    let (faces, source, path) = match &options.topology {
        Some(path) => {
            let mesh = Mesh::load(path)?;
            if mesh.vertices.len() != vertices {
                return Err(TrainError::Dataset {
                    path: path.clone(),
                    message: format!(
                        "topology mesh has {} vertices, the dataset's meshes {vertices}",
                        mesh.vertices.len()
                    ),
                });
            }
            (mesh.faces, path.display().to_string(), path.clone())
        }
        None => match dataset.faces() {
            Some(f) => (f.to_vec(), "dataset".to_string(), options.data.clone()),
            None => {
                return Err(TrainError::Dataset {
                    path: options.data.clone(),
                    message: "the dataset stores no faces: pass the template mesh whose \
                              faces give the graph (--topology, e.g. FLAME's template PLY)"
                        .into(),
                });
            }
        },
    };
    let csr = Csr::from_faces(vertices, &faces).map_err(|e| TrainError::Dataset {
        path,
        message: e.to_string(),
    })?;
    Ok(Topology {
        csr,
        hash: hava_mesh::topology::topology_hash(vertices, &faces),
        source,
    })
}

/// The common vertex count of `seqs`; an error if they disagree.
fn vertex_count(dataset: &Dataset, seqs: &[usize], data: &Path) -> Result<usize> {
    let mut n = None;
    for &s in seqs {
        let info = dataset.info(s)?;
        match n {
            None => n = Some(info.vertices),
            Some(v) if v != info.vertices => {
                return Err(TrainError::Dataset {
                    path: data.to_path_buf(),
                    message: format!(
                        "{} has {} vertices, other sequences {v}: stage 1 trains one topology",
                        info.key(),
                        info.vertices
                    ),
                });
            }
            _ => {}
        }
    }
    n.ok_or_else(|| TrainError::Dataset {
        path: data.to_path_buf(),
        message: "no sequences to train on".into(),
    })
}

pub(crate) struct Stage1Task<'a> {
    dataset: &'a Dataset,
    model: Stage1,
    inputs: RowStore,
    templates: HashMap<String, Tensor>,
    train: Vec<(usize, usize)>,
    val: Vec<(usize, usize)>,
    batch: usize,
    placement: WindowPlacement,
    vertices: usize,
    velocity_weight: f64,
    /// `(1, N, 1)` per-vertex loss weights (`train.stage1.mouth_weight`), `None`: uniform.
    vertex_weights: Option<Tensor>,
    micro_batch: Option<usize>,
    seed: u64,
    mm_per_unit: f64,
    device: Device,
    augment: Option<InputAugment>,
}

/// `train.stage1.input_noise` / `input_shift`: training batches' feature rows perturbed in
/// units of each dimension's std over the training frames. Drawn from the seed and the
/// optimiser's step count, so a resumed run draws what the uninterrupted one did.
pub(crate) struct InputAugment {
    /// Per dimension: the noise's std (`input_noise` x the dimension's std), the shift's.
    noise_std: Vec<f32>,
    shift_std: Vec<f64>,
    noisy: bool,
}

impl InputAugment {
    /// Whether the options ask for any perturbation (both 0: off).
    pub(crate) fn wanted(noise: f64, shift: f64) -> bool {
        noise > 0.0 || shift > 0.0
    }

    pub(crate) fn new(noise: f64, shift: f64, std: Vec<f32>) -> Option<Self> {
        Self::wanted(noise, shift).then(|| Self {
            noise_std: std.iter().map(|&s| (noise * s as f64) as f32).collect(),
            shift_std: std.iter().map(|&s| shift * s as f64).collect(),
            noisy: noise > 0.0,
        })
    }

    /// The perturbation of step `step`: the same shift for every row, noise per frame.
    pub(crate) fn perturbation(&self, seed: u64, step: u64) -> impl FnMut(usize, &mut [f32]) + '_ {
        let mut shift_rng = hava_rng::SplitMix64::derive(seed, "stage1-input-shift", step);
        let shift: Vec<f32> = self
            .shift_std
            .iter()
            .map(|&s| (s * shift_rng.normal()) as f32)
            .collect();
        let (noise_std, noisy) = (&self.noise_std, self.noisy);
        move |frame, row| {
            // Frames index below 2^24 per sequence (over 93 hours at 50 fps).
            let mut rng = hava_rng::SplitMix64::derive(
                seed,
                "stage1-input-noise",
                (step << 24) | (frame as u64 & 0xff_ffff),
            );
            for ((x, &o), &s) in row.iter_mut().zip(&shift).zip(noise_std) {
                *x += o;
                if noisy {
                    *x += s * rng.normal() as f32;
                }
            }
        }
    }
}

/// `diff (B, N, 3)` times the per-vertex weights `(1, N, 1)`: `|w d| = w |d|` for the
/// positive weights, so both loss terms weigh each vertex by `w`.
fn weighted(diff: Tensor, vertex_weights: Option<&Tensor>) -> Result<Tensor> {
    Ok(match vertex_weights {
        Some(w) => diff.broadcast_mul(w)?,
        None => diff,
    })
}

/// `(total, reconstruction, velocity)`; the total is `hava_model::train::stage1_loss`'s
/// (with every vertex weight 1).
pub(crate) fn loss_parts(
    pred: &Tensor,
    target: &Tensor,
    velocity_weight: f64,
    vertex_weights: Option<&Tensor>,
) -> Result<(Tensor, Tensor, Option<Tensor>)> {
    let diff = weighted((pred - target)?, vertex_weights)?;
    let reconstruction = diff.abs()?.mean_all()?;
    let b = diff.dim(0)?;
    if b < 2 {
        return Ok((reconstruction.clone(), reconstruction, None));
    }
    let velocity = (diff.narrow(0, 1, b - 1)? - diff.narrow(0, 0, b - 1)?)?
        .abs()?
        .mean_all()?;
    if velocity_weight == 0.0 {
        return Ok((reconstruction.clone(), reconstruction, Some(velocity)));
    }
    let total = (&reconstruction + (&velocity * velocity_weight)?)?;
    Ok((total, reconstruction, Some(velocity)))
}

impl Stage1Task<'_> {
    /// The span's feature windows, perturbed as step `step` of training draws when given.
    fn features(&self, span: &Span, step: Option<u64>) -> Result<Tensor> {
        let frames = self.dataset.info(span.seq)?.frames;
        let mut perturbation = match (&self.augment, step) {
            (Some(augment), Some(step)) => Some(augment.perturbation(self.seed, step)),
            _ => None,
        };
        let values = self.inputs.windows(
            span.seq,
            frames,
            span.start,
            span.len,
            self.placement,
            perturbation.as_mut().map(|p| p as &mut RowPerturbation),
        )?;
        tensor(
            values,
            &[span.len, self.placement.window, self.inputs.dim()],
            &self.device,
        )
    }

    fn target(&self, span: &Span) -> Result<Tensor> {
        let mut values = vec![0f32; span.len * self.vertices * 3];
        self.dataset
            .read_frames(span.seq, span.start..span.start + span.len, &mut values)?;
        tensor(values, &[span.len, self.vertices, 3], &self.device)
    }

    fn template(&self, seq: usize) -> Result<&Tensor> {
        let subject = &self.dataset.info(seq)?.subject;
        self.templates.get(subject).ok_or_else(|| {
            TrainError::Options(format!("no template was loaded for subject {subject}"))
        })
    }

    /// The step of [`Task::step`] in parts of `micro` frames: part `k` owns frames
    /// `k * micro ..` and also reads the frame before them, so the velocity pair across
    /// the boundary is counted once. Its loss is its share of the batch's sums, so the
    /// parts' losses (and gradients) add up to the batch's.
    fn accumulated_step(&mut self, span: &Span, micro: usize, adam: &mut Adam) -> Result<Losses> {
        let n3 = (self.vertices * 3) as f64;
        let elems = span.len as f64 * n3;
        let pairs = (span.len - 1) as f64 * n3;
        let with_velocity = self.velocity_weight != 0.0;
        let end = span.start + span.len;
        let (mut rec_sum, mut vel_sum) = (0f64, 0f64);
        let mut grads = adam.grad_sum();
        let step = adam.step_count();
        let mut own = span.start;
        while own < end {
            let own_end = (own + micro).min(end);
            let first = if own > span.start { own - 1 } else { own };
            let part = Span {
                seq: span.seq,
                start: first,
                len: own_end - first,
            };
            let pred = self
                .model
                .forward(&self.features(&part, Some(step))?, self.template(span.seq)?)?;
            let diff = weighted((pred - self.target(&part)?)?, self.vertex_weights.as_ref())?;
            let rec = diff
                .narrow(0, own - first, own_end - own)?
                .abs()?
                .sum_all()?;
            let mut loss = (&rec / elems)?;
            if part.len >= 2 {
                let b = part.len;
                let vel = (diff.narrow(0, 1, b - 1)? - diff.narrow(0, 0, b - 1)?)?
                    .abs()?
                    .sum_all()?;
                vel_sum += vel.to_scalar::<f32>()? as f64;
                if with_velocity {
                    loss = (loss + (vel * (self.velocity_weight / pairs))?)?;
                }
            }
            rec_sum += rec.to_scalar::<f32>()? as f64;
            adam.accumulate(&mut grads, &loss.backward()?)?;
            own = own_end;
        }
        adam.step_sum(&grads)?;
        let (reconstruction, velocity) = (rec_sum / elems, vel_sum / pairs);
        let total = if with_velocity {
            reconstruction + self.velocity_weight * velocity
        } else {
            reconstruction
        };
        Ok(Losses {
            total,
            parts: BTreeMap::from([
                ("reconstruction".to_string(), reconstruction),
                ("velocity".to_string(), velocity),
            ]),
        })
    }

    /// Validation sums for predictions from `predict`.
    fn evaluate(&self, predict: &dyn Fn(&Span) -> Result<Tensor>) -> Result<Losses> {
        let mut sums = Sums::default();
        for span in sequential_chunks(&self.val, self.batch) {
            let pred = predict(&span)?;
            let target = self.target(&span)?;
            let diff = (pred - target)?;
            let elems = (span.len * self.vertices * 3) as f64;
            let loss_diff = weighted(diff.clone(), self.vertex_weights.as_ref())?;
            sums.add(
                "reconstruction",
                loss_diff.abs()?.sum_all()?.to_scalar::<f32>()? as f64,
                elems,
            );
            let dist = diff.sqr()?.sum_keepdim(2)?.sqrt()?.sum_all()?;
            sums.add(
                "mve",
                dist.to_scalar::<f32>()? as f64,
                (span.len * self.vertices) as f64,
            );
            if span.len >= 2 {
                let b = span.len;
                let v = (loss_diff.narrow(0, 1, b - 1)? - loss_diff.narrow(0, 0, b - 1)?)?.abs()?;
                sums.add(
                    "velocity",
                    v.sum_all()?.to_scalar::<f32>()? as f64,
                    ((b - 1) * self.vertices * 3) as f64,
                );
            }
        }
        let reconstruction = sums.mean("reconstruction");
        let velocity = sums.mean("velocity");
        Ok(Losses {
            total: reconstruction + self.velocity_weight * velocity,
            parts: BTreeMap::from([
                ("reconstruction".to_string(), reconstruction),
                ("velocity".to_string(), velocity),
                ("mve_mm".to_string(), sums.mean("mve") * self.mm_per_unit),
            ]),
        })
    }
}

impl Task for Stage1Task<'_> {
    type Batch = Span;

    fn plan(&self, epoch: u64) -> Vec<Span> {
        stage1_epoch(&self.train, self.batch, self.seed, epoch)
    }

    fn frames(&self, batch: &Span) -> usize {
        batch.len
    }

    fn step(&mut self, span: &Span, adam: &mut Adam) -> Result<Losses> {
        if let Some(m) = self.micro_batch.filter(|&m| m < span.len) {
            return self.accumulated_step(span, m.max(1), adam);
        }
        let features = self.features(span, Some(adam.step_count()))?;
        let target = self.target(span)?;
        let pred = self.model.forward(&features, self.template(span.seq)?)?;
        let (total, reconstruction, velocity) = loss_parts(
            &pred,
            &target,
            self.velocity_weight,
            self.vertex_weights.as_ref(),
        )?;
        adam.backward_step(&total)?;
        let mut parts = BTreeMap::from([(
            "reconstruction".to_string(),
            reconstruction.to_scalar::<f32>()? as f64,
        )]);
        if let Some(v) = velocity {
            parts.insert("velocity".into(), v.to_scalar::<f32>()? as f64);
        }
        Ok(Losses {
            total: total.to_scalar::<f32>()? as f64,
            parts,
        })
    }

    fn validate(&self) -> Result<Losses> {
        self.evaluate(&|span| {
            let features = self.features(span, None)?;
            Ok(self.model.forward(&features, self.template(span.seq)?)?)
        })
    }

    fn baseline(&self) -> Result<Losses> {
        self.evaluate(&|span| {
            let t = self.template(span.seq)?;
            Ok(t.unsqueeze(0)?
                .broadcast_as((span.len, self.vertices, 3))?
                .contiguous()?)
        })
    }
}

/// Everything built from the options before the loop: dataset, split, inputs, graph.
struct Prepared {
    dataset: Dataset,
    split: Split,
    cfg: ModelConfig,
    topology: Topology,
    vertices: usize,
    inputs: RowStore,
    backend_settings: serde_json::Value,
}

fn prepare(options: &TrainOptions, seed: u64, progress: &dyn Progress) -> Result<Prepared> {
    crate::run::check_options(options)?;
    let cfg = options.effective_config();
    let dataset = Dataset::open_with(&options.data, &options.data_options)?;
    let split = split_dataset(&dataset, options, seed)?;
    let mut all: Vec<usize> = split.train.iter().chain(&split.val).copied().collect();
    all.sort_unstable();
    all.dedup();
    let vertices = vertex_count(&dataset, &all, &options.data)?;
    let topology = topology(options, &dataset, vertices)?;
    let backend = stage1_backend(&cfg, &options.data, options.cache_dir.as_deref())?;
    progress.phase("stage1 speech features");
    let inputs = RowStore::build(
        &dataset,
        &all,
        cfg.features.dim,
        &cache_dir(&options.out, &format!("features-{}", cfg.features.backend)),
        options.memory_budget,
        &mut |seq| aligned_rows(&dataset, seq, backend.as_ref()),
        progress,
    )?;
    let backend_settings = json!({"backend": backend.backend(), "fps": backend.fps(),
        "settings": backend.settings()});
    Ok(Prepared {
        dataset,
        split,
        cfg,
        topology,
        vertices,
        inputs,
        backend_settings,
    })
}

fn templates(
    dataset: &Dataset,
    seqs: &[usize],
    device: &Device,
) -> Result<HashMap<String, Tensor>> {
    let mut out = HashMap::new();
    for &s in seqs {
        let subject = dataset.info(s)?.subject.clone();
        if out.contains_key(&subject) {
            continue;
        }
        let t = dataset
            .template(&subject)
            .ok_or_else(|| TrainError::Dataset {
                path: dataset.root().to_path_buf(),
                message: format!("no template for subject {subject}"),
            })?;
        let values: Vec<f32> = t.iter().flatten().copied().collect();
        out.insert(subject, tensor(values, &[t.len(), 3], device)?);
    }
    Ok(out)
}

fn task<'a>(
    dataset: &'a Dataset,
    split: &Split,
    cfg: &ModelConfig,
    inputs: RowStore,
    model: Stage1,
    seed: u64,
    options: &TrainOptions,
) -> Result<Stage1Task<'a>> {
    let all: Vec<usize> = split.train.iter().chain(&split.val).copied().collect();
    let vertex_weights = mouth_weights(options, cfg, dataset, &all, model.vertex_count())?;
    Ok(Stage1Task {
        augment: None,
        dataset,
        vertex_weights,
        vertices: model.vertex_count(),
        model,
        templates: templates(dataset, &all, &options.device)?,
        inputs,
        train: with_frames(dataset, &split.train)?,
        val: with_frames(dataset, &split.val)?,
        batch: cfg.train.stage1.batch,
        placement: cfg.features.placement(),
        velocity_weight: cfg.train.stage1.velocity_weight,
        micro_batch: options.micro_batch,
        seed,
        mm_per_unit: dataset.mm_per_unit(),
        device: options.device.clone(),
    })
}

/// The per-vertex loss weights of `train.stage1.mouth_weight` (`None` when it is 1): `1 +
/// (mouth_weight - 1) g_v` with `g` the rig group's weights, divided by their mean. The
/// rig is `options.rig`, else the default face's for 468-vertex meshes; it is resolved on
/// the first sequence's template.
fn mouth_weights(
    options: &TrainOptions,
    cfg: &ModelConfig,
    dataset: &Dataset,
    seqs: &[usize],
    vertices: usize,
) -> Result<Option<Tensor>> {
    let t1 = &cfg.train.stage1;
    if t1.mouth_weight == 1.0 {
        return Ok(None);
    }
    let Some(rig) = hava_rig::Rig::load_or_default(options.rig.as_deref(), vertices)? else {
        return Err(TrainError::Options(format!(
            "train.stage1.mouth_weight = {} needs the template's rig (--rig) for {vertices}-vertex meshes",
            t1.mouth_weight
        )));
    };
    let first = seqs
        .first()
        .ok_or_else(|| TrainError::Options("no sequences to train on".into()))?;
    let subject = &dataset.info(*first)?.subject;
    let template = dataset
        .template(subject)
        .ok_or_else(|| TrainError::Dataset {
            path: dataset.root().to_path_buf(),
            message: format!("no template for subject {subject}"),
        })?;
    let resolved = rig.resolve_with_regions(template, options.regions.as_deref())?;
    let group = resolved.groups.get(&t1.mouth_group).ok_or_else(|| {
        TrainError::Options(format!(
            "train.stage1.mouth_group {:?} is not a group of {}",
            t1.mouth_group,
            rig.path.display()
        ))
    })?;
    let mut w: Vec<f32> = group
        .dense(vertices)
        .iter()
        .map(|g| 1.0 + (t1.mouth_weight as f32 - 1.0) * g)
        .collect();
    let mean = w.iter().map(|&x| f64::from(x)).sum::<f64>() / vertices as f64;
    for x in &mut w {
        *x = (f64::from(*x) / mean) as f32;
    }
    Ok(Some(tensor(w, &[1, vertices, 1], &options.device)?))
}

/// Trains (or resumes) stage 1 as `options` say.
pub fn train(options: &TrainOptions, seed: u64, progress: &dyn Progress) -> Result<RunSummary> {
    let p = prepare(options, seed, progress)?;
    let varmap = VarMap::new();
    let t1 = &p.cfg.train.stage1;
    let statistics = if t1.normalise_input || InputAugment::wanted(t1.input_noise, t1.input_shift) {
        Some(input_statistics(&p.inputs, &p.dataset, &p.split.train)?)
    } else {
        None
    };
    if let Some(stats) = statistics.as_ref().filter(|_| t1.normalise_input) {
        insert_input_statistics(&varmap, "", stats.clone(), &options.device)?;
    }
    let vb = seeded_var_builder(&varmap, seed, &options.device);
    let (offsets, indices) = (&p.topology.csr.offsets, &p.topology.csr.indices);
    let mut model = Stage1::new(&p.cfg, offsets, indices, vb)?;
    // The fused op reads LeakyReLU's slope off the output's sign, which needs slope > 0.
    let fused = options.fused_graph_conv && options.device.is_cpu() && p.cfg.fsm.leaky_slope > 0.0;
    if fused {
        model = model.with_fused_fsm(Arc::new(FusedFsmOp::new(offsets, indices)?));
    }
    let provenance_extra = json!({"topology": p.topology.source, "features": p.backend_settings,
        "inputs_on_disk": p.inputs.on_disk(), "fused_graph_conv": fused});
    let mut task = task(&p.dataset, &p.split, &p.cfg, p.inputs, model, seed, options)?;
    if let Some((_, std)) = statistics {
        task.augment = InputAugment::new(t1.input_noise, t1.input_shift, std);
    }
    let train_frames = task.train.iter().map(|t| t.1).sum();
    let lp = Loop {
        options,
        cfg: p.cfg.clone(),
        seed,
        epochs: p.cfg.train.stage1.epochs as u64,
        lr: p.cfg.train.stage1.lr,
        lr_schedule: (
            p.cfg.train.stage1.lr_schedule,
            p.cfg.train.stage1.lr_final_ratio,
        ),
        varmap,
        split: p.split,
        train_frames,
        vertex_count: p.vertices,
        topology_hash: p.topology.hash,
        provenance_extra,
    };
    lp.run(&mut task, progress)
}

/// The validation losses of a stage-1 checkpoint on the validation split `options`
/// select (the same numbers a run reports for its epochs).
pub fn evaluate(
    options: &TrainOptions,
    seed: u64,
    checkpoint: &Path,
    progress: &dyn Progress,
) -> Result<Losses> {
    let p = prepare(options, seed, progress)?;
    let expected = Expected {
        vertex_count: Some(p.vertices),
        topology_hash: Some(p.topology.hash),
        feature_backend: Some(p.cfg.features.backend.clone()),
        feature_dim: Some(p.cfg.features.dim),
    };
    let ck = Checkpoint::load(checkpoint, &expected, &options.device)?;
    let model = ck.stage1(&p.topology.csr.offsets, &p.topology.csr.indices)?;
    task(&p.dataset, &p.split, &p.cfg, p.inputs, model, seed, options)?.validate()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loss_parts_add_up_to_hava_models_stage1_loss() {
        let values = |n: usize, k: f32| (0..n).map(|i| (i as f32 * k).sin()).collect::<Vec<_>>();
        let pred = Tensor::from_vec(values(5 * 4 * 3, 0.7), (5, 4, 3), &Device::Cpu).unwrap();
        let target = Tensor::from_vec(values(5 * 4 * 3, 1.3), (5, 4, 3), &Device::Cpu).unwrap();
        for weight in [0.0, 10.0] {
            let (total, _, _) = loss_parts(&pred, &target, weight, None).unwrap();
            let reference = hava_model::train::stage1_loss(&pred, &target, weight).unwrap();
            assert_eq!(
                total.to_scalar::<f32>().unwrap(),
                reference.to_scalar::<f32>().unwrap()
            );
        }
        // One frame: no velocity term.
        let (total, rec, vel) = loss_parts(
            &pred.narrow(0, 0, 1).unwrap(),
            &target.narrow(0, 0, 1).unwrap(),
            10.0,
            None,
        )
        .unwrap();
        assert!(vel.is_none());
        assert_eq!(
            total.to_scalar::<f32>().unwrap(),
            rec.to_scalar::<f32>().unwrap()
        );
    }

    #[test]
    fn input_augment_is_seeded_per_step_and_frame_and_scaled_by_each_std() {
        assert!(InputAugment::new(0.0, 0.0, vec![1.0; 4]).is_none());
        let std = vec![1.0f32, 2.0, 0.0, 4.0];
        let draw = |a: &InputAugment, seed, step, frame| {
            let mut row = vec![10f32; 4];
            a.perturbation(seed, step)(frame, &mut row);
            row.iter().map(|x| x - 10.0).collect::<Vec<_>>()
        };
        let noise = InputAugment::new(0.5, 0.0, std.clone()).unwrap();
        // The same (seed, step, frame) draws the same; any other draws differently.
        assert_eq!(draw(&noise, 1, 7, 3), draw(&noise, 1, 7, 3));
        assert_ne!(draw(&noise, 1, 7, 3), draw(&noise, 1, 7, 4));
        assert_ne!(draw(&noise, 1, 7, 3), draw(&noise, 1, 8, 3));
        assert_ne!(draw(&noise, 1, 7, 3), draw(&noise, 2, 7, 3));
        // A dimension of zero spread is never moved; the others by 0.5 of their std.
        let (n, mut sq) = (4000, [0f64; 4]);
        for frame in 0..n {
            for (s, d) in sq.iter_mut().zip(draw(&noise, 1, 0, frame)) {
                *s += f64::from(d * d);
            }
        }
        for (d, s) in std.iter().enumerate() {
            let got = (sq[d] / n as f64).sqrt();
            let want = 0.5 * f64::from(*s);
            assert!(
                (got - want).abs() <= 0.05 * want.max(1e-9),
                "dim {d}: {got} vs {want}"
            );
        }
        // The shift is one offset per step, the same for every frame.
        let shift = InputAugment::new(0.0, 1.0, std).unwrap();
        assert_eq!(draw(&shift, 1, 5, 0), draw(&shift, 1, 5, 99));
        assert_ne!(draw(&shift, 1, 5, 0), draw(&shift, 1, 6, 0));
        assert_eq!(draw(&shift, 1, 5, 0)[2], 0.0);
    }
}
