//! One stage-1 training step (forward, L1 loss, backward) timed side by side in one run:
//! hava-model's Stage 1 with the fused FsM op ([`hava_engine::fsm_training_op`], what
//! `hava train` uses), the same model composed from candle ops (the reference), and, when
//! PyTorch is importable, the identical network in PyTorch eager
//! (scripts/bench/torch_train_step.py) on the same weights, input and target, which also
//! checks hava's loss and gradients.
//! The optimizer update is left out on every side (it is linear in the parameter count,
//! small beside the step at mesh size).

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor};
use hava_engine::FusedFsmOp;
use hava_model::{ModelConfig, Stage1};

use crate::error::Result;
use crate::mesh::{self, Template};
use crate::reference::{pseudo_random, random_features, reference_stage1};
use crate::twin::{run_twin_script, torch_available, write_twin_inputs};

/// What to measure.
#[derive(Debug, Clone)]
pub struct TrainStepOptions {
    /// Frames in the step's batch.
    pub frames: usize,
    /// Timed repetitions (the best counts; one more warms up).
    pub runs: usize,
    /// Run the PyTorch twin when `python -c "import torch"` works.
    pub torch: bool,
    pub python: String,
    /// The twin script; default `scripts/bench/torch_train_step.py` of this repository.
    pub torch_script: PathBuf,
    pub template: Template,
}

impl TrainStepOptions {
    /// A 16-frame batch on FLAME (the asset, or a generated grid of its size).
    pub fn standard() -> Result<Self> {
        Ok(Self {
            frames: 16,
            runs: 3,
            torch: true,
            python: "python3".into(),
            torch_script: PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../scripts/bench/torch_train_step.py"),
            template: mesh::flame_or_grid()?,
        })
    }
}

/// The PyTorch twin's verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct TorchStep {
    pub version: String,
    /// |torch loss - hava loss|.
    pub loss_abs_diff: f64,
    /// Largest gradient difference relative to the gradient's largest magnitude.
    pub gradient_max_rel_diff: f64,
    pub gradients_compared: usize,
    pub seconds_2_threads: f64,
    pub seconds_best: f64,
    pub best_threads: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TrainStepReport {
    pub source: String,
    pub vertices: usize,
    pub frames: usize,
    pub threads: usize,
    pub fused: Duration,
    pub composite: Duration,
    /// Largest gradient difference, fused against composite, relative to the gradient's
    /// largest magnitude.
    pub gradient_max_rel_diff: f32,
    pub torch: std::result::Result<TorchStep, String>,
}

/// Forward, L1 loss, backward.
fn step(
    model: &Stage1,
    features: &Tensor,
    template: &Tensor,
    target: &Tensor,
) -> Result<(f32, GradStore)> {
    let pred = model.forward(features, template)?;
    let loss = (pred - target)?.abs()?.mean_all()?;
    let grads = loss.backward()?;
    Ok((loss.to_scalar::<f32>()?, grads))
}

fn best_step(
    runs: usize,
    model: &Stage1,
    features: &Tensor,
    template: &Tensor,
    target: &Tensor,
) -> Result<(Duration, f32, GradStore)> {
    let (mut loss, mut grads) = step(model, features, template, target)?;
    let mut best = Duration::MAX;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        (loss, grads) = step(model, features, template, target)?;
        best = best.min(t.elapsed());
    }
    Ok((best, loss, grads))
}

/// Runs the comparison.
pub fn run(opts: &TrainStepOptions) -> Result<TrainStepReport> {
    let cfg = ModelConfig::default();
    let template = &opts.template;
    let n = template.vertex_count();
    let (model, varmap) = reference_stage1(&cfg, template, 7)?;
    let fused_model = model.clone().with_fused_fsm(Arc::new(FusedFsmOp::new(
        &template.offsets,
        &template.indices,
    )?));
    let dev = Device::Cpu;
    let (w, d) = (cfg.features.window, cfg.features.dim);
    let features_flat = random_features(&cfg, opts.frames, 3);
    let features = Tensor::from_slice(&features_flat, (opts.frames, w, d), &dev)?;
    let t = Tensor::from_slice(&template.vertices, (n, 3), &dev)?;
    let target_flat: Vec<f32> = pseudo_random(opts.frames * n * 3, 5)
        .into_iter()
        .zip(template.vertices.iter().cycle())
        .map(|(r, v)| v + 1e-3 * r)
        .collect();
    let target = Tensor::from_slice(&target_flat, (opts.frames, n, 3), &dev)?;

    let (fused, loss, fused_grads) = best_step(opts.runs, &fused_model, &features, &t, &target)?;
    // The composite path is an order of magnitude slower: one timed run after the warm-up.
    let (composite, _, composite_grads) = best_step(1, &model, &features, &t, &target)?;

    let named = hava_model::checkpoint::varmap_tensors(&varmap);
    let data = varmap.data().lock().unwrap_or_else(|p| p.into_inner());
    let mut worst = 0f32;
    let mut grad_tensors = std::collections::HashMap::new();
    for (name, var) in data.iter() {
        let (Some(a), Some(b)) = (
            fused_grads.get(var.as_tensor()),
            composite_grads.get(var.as_tensor()),
        ) else {
            continue;
        };
        let a_values = a.flatten_all()?.to_vec1::<f32>()?;
        let b_values = b.flatten_all()?.to_vec1::<f32>()?;
        let scale = b_values.iter().fold(0f32, |m, v| m.max(v.abs()));
        if scale > 0.0 {
            let diff = a_values
                .iter()
                .zip(&b_values)
                .fold(0f32, |m, (x, y)| m.max((x - y).abs()));
            worst = worst.max(diff / scale);
        }
        grad_tensors.insert(format!("grad.{name}"), a.clone());
    }
    drop(data);

    let torch = if opts.torch {
        run_torch_twin(
            opts,
            &cfg,
            &named,
            &features_flat,
            &target,
            loss,
            grad_tensors,
        )
    } else {
        Err("skipped (--no-torch)".into())
    };
    Ok(TrainStepReport {
        source: template.source.clone(),
        vertices: n,
        frames: opts.frames,
        threads: rayon::current_num_threads(),
        fused,
        composite,
        gradient_max_rel_diff: worst,
        torch,
    })
}

fn run_torch_twin(
    opts: &TrainStepOptions,
    cfg: &ModelConfig,
    weights: &std::collections::BTreeMap<String, Tensor>,
    features: &[f32],
    target: &Tensor,
    loss: f32,
    mut grads: std::collections::HashMap<String, Tensor>,
) -> std::result::Result<TorchStep, String> {
    torch_available(&opts.python, &opts.torch_script)?;
    let dir = tempfile::tempdir().map_err(|e| format!("cannot make a temporary folder: {e}"))?;
    let mut write = |dir: &Path| -> Result<()> {
        // The inference twin's files (weights, features, template, graph); its
        // `reference` output is not used by the training twin.
        let frames = features.len() / (cfg.features.window * cfg.features.dim);
        let placeholder = vec![0f32; frames * opts.template.vertex_count() * 3];
        write_twin_inputs(dir, cfg, &opts.template, weights, features, &placeholder)?;
        grads.insert("target".into(), target.clone());
        grads.insert("loss".into(), Tensor::new(&[loss], &Device::Cpu)?);
        candle_core::safetensors::save(&grads, dir.join("train.safetensors"))?;
        Ok(())
    };
    write(dir.path()).map_err(|e| format!("cannot write the twin's inputs: {e}"))?;
    let v = run_twin_script(&opts.python, &opts.torch_script, dir.path())?;
    let script = opts.torch_script.display();
    let num = |k: &str| {
        v[k].as_f64()
            .ok_or_else(|| format!("{script}: JSON lacks '{k}'"))
    };
    Ok(TorchStep {
        version: v["torch_version"].as_str().unwrap_or("?").to_string(),
        loss_abs_diff: num("loss_abs_diff")?,
        gradient_max_rel_diff: num("gradient_max_rel_diff")?,
        gradients_compared: num("gradients_compared")? as usize,
        seconds_2_threads: num("seconds_2_threads")?,
        seconds_best: num("seconds_best")?,
        best_threads: num("best_threads")? as usize,
    })
}

impl fmt::Display for TrainStepReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let per_frame = |d: f64| d / self.frames as f64;
        let fused = self.fused.as_secs_f64();
        let composite = self.composite.as_secs_f64();
        writeln!(
            f,
            "training step (forward + L1 loss + backward, default widths), {} vertices ({}), batch {} frames, {} threads:",
            self.vertices, self.source, self.frames, self.threads
        )?;
        writeln!(
            f,
            "  hava, fused FsM op (hava train):  {:8.3} s  ({:6.1} ms/frame, {:6.1} frames/s)",
            fused,
            1e3 * per_frame(fused),
            self.frames as f64 / fused
        )?;
        writeln!(
            f,
            "  hava, composite candle layers:    {:8.3} s  ({:6.1} ms/frame)  fused is {:.1}x faster; gradients differ by {:.1e} (relative)",
            composite,
            1e3 * per_frame(composite),
            composite / fused,
            self.gradient_max_rel_diff
        )?;
        match &self.torch {
            Ok(t) => {
                writeln!(
                    f,
                    "  PyTorch {} eager, 2 threads:   {:8.3} s  ({:6.1} ms/frame)  fused is {:.2}x faster",
                    t.version,
                    t.seconds_2_threads,
                    1e3 * per_frame(t.seconds_2_threads),
                    t.seconds_2_threads / fused
                )?;
                writeln!(
                    f,
                    "  PyTorch best ({} threads):        {:8.3} s  fused is {:.2}x faster; loss differs by {:.1e}, {} gradients by at most {:.1e} (relative)",
                    t.best_threads,
                    t.seconds_best,
                    t.seconds_best / fused,
                    t.loss_abs_diff,
                    t.gradients_compared,
                    t.gradient_max_rel_diff
                )
            }
            Err(why) => writeln!(f, "  PyTorch eager: {why}"),
        }
    }
}
