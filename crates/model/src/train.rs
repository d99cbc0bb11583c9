//! Training steps of both stages: the paper's losses and Adam.
//!
//! Stage 1 loss: `L1(y, y^) + lambda * L1(v, v^)` where `v` is the difference of
//! consecutive frames, so a stage-1 batch must be consecutive frames of one sequence,
//! in order. Stage 2 loss: squared L2 norm of the rotation-vector error. Both are means
//! over elements (frames, vertices) rather than the paper's sums: Adam's update does not
//! depend on the loss scale (up to its epsilon), and means keep values comparable across
//! batch sizes and meshes.
//! Adam is [`crate::adam::Adam`] (PyTorch's: betas 0.9, 0.999, eps 1e-8), the one
//! hava-train's runs take.

use candle_core::{Device, Tensor};
use candle_nn::VarMap;

use crate::adam::{Adam, AdamParams};
use crate::config::ModelConfig;
use crate::error::{ModelError, Result};
use crate::face_network::Stage1;
use crate::init::seeded_var_builder;
use crate::psm::Psm;

/// `mean |pred - target| + velocity_weight * mean |dpred - dtarget|` over (B, N, 3)
/// frames in temporal order (velocity term needs B >= 2, otherwise it is 0).
pub fn stage1_loss(pred: &Tensor, target: &Tensor, velocity_weight: f64) -> Result<Tensor> {
    if pred.dims() != target.dims() {
        return Err(ModelError::Input(format!(
            "prediction {:?} and target {:?} differ in shape",
            pred.dims(),
            target.dims()
        )));
    }
    let diff = (pred - target)?;
    let reconstruction = diff.abs()?.mean_all()?;
    let b = diff.dim(0)?;
    if b < 2 || velocity_weight == 0.0 {
        return Ok(reconstruction);
    }
    // (p_i - p_{i-1}) - (t_i - t_{i-1}) = d_i - d_{i-1}.
    let velocity = (diff.narrow(0, 1, b - 1)? - diff.narrow(0, 0, b - 1)?)?
        .abs()?
        .mean_all()?;
    Ok((reconstruction + (velocity * velocity_weight)?)?)
}

/// Mean over frames of the squared L2 norm of the rotation-vector error, `(B, T, 3)`.
pub fn stage2_loss(pred: &Tensor, target: &Tensor) -> Result<Tensor> {
    if pred.dims() != target.dims() {
        return Err(ModelError::Input(format!(
            "prediction {:?} and target {:?} differ in shape",
            pred.dims(),
            target.dims()
        )));
    }
    Ok((pred - target)?
        .sqr()?
        .sum_keepdim(candle_core::D::Minus1)?
        .mean_all()?)
}

/// Stage 1 with trainable weights and its optimiser.
pub struct Stage1Trainer {
    pub varmap: VarMap,
    pub model: Stage1,
    optimizer: Adam,
    velocity_weight: f64,
}

impl Stage1Trainer {
    /// Fresh weights drawn from `seed`, for the mesh given as CSR.
    pub fn new(
        cfg: &ModelConfig,
        offsets: &[u32],
        indices: &[u32],
        seed: u64,
        device: &Device,
    ) -> Result<Self> {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, seed, device);
        let model = Stage1::new(cfg, offsets, indices, vb)?;
        let optimizer = Adam::new(&varmap, AdamParams::with_lr(cfg.train.stage1.lr))?;
        Ok(Self {
            varmap,
            model,
            optimizer,
            velocity_weight: cfg.train.stage1.velocity_weight,
        })
    }

    /// One Adam step on consecutive frames: features `(B, W, D)`, template `(N, 3)`,
    /// target vertices `(B, N, 3)`. Returns the loss before the step.
    pub fn step(&mut self, features: &Tensor, template: &Tensor, target: &Tensor) -> Result<f32> {
        let pred = self.model.forward(features, template)?;
        let loss = stage1_loss(&pred, target, self.velocity_weight)?;
        self.optimizer.backward_step(&loss)?;
        Ok(loss.to_scalar::<f32>()?)
    }

    pub fn set_learning_rate(&mut self, lr: f64) {
        self.optimizer.set_learning_rate(lr);
    }
}

/// PsM with trainable weights and its optimiser.
pub struct Stage2Trainer {
    pub varmap: VarMap,
    pub model: Psm,
    optimizer: Adam,
}

impl Stage2Trainer {
    /// Fresh weights drawn from `seed`.
    pub fn new(cfg: &ModelConfig, seed: u64, device: &Device) -> Result<Self> {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, seed, device);
        let model = Psm::new(cfg, vb.pp("psm"))?;
        let optimizer = Adam::new(&varmap, AdamParams::with_lr(cfg.train.stage2.lr))?;
        Ok(Self {
            varmap,
            model,
            optimizer,
        })
    }

    /// One Adam step: mels `(B, T, M)`, target rotation vectors `(B, T, 3)`.
    pub fn step(&mut self, mels: &Tensor, target: &Tensor) -> Result<f32> {
        let pred = self.model.forward(mels)?;
        let loss = stage2_loss(&pred, target)?;
        self.optimizer.backward_step(&loss)?;
        Ok(loss.to_scalar::<f32>()?)
    }

    pub fn set_learning_rate(&mut self, lr: f64) {
        self.optimizer.set_learning_rate(lr);
    }
}
