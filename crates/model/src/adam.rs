//! Adam over a candle [`VarMap`] with its state in the open, so a killed run can resume
//! exactly: candle-nn's optimiser keeps its moments private, hence this small copy. The
//! one Adam of the workspace: hava-train's runs and [`crate::train`]'s small trainers.
//!
//! The update is PyTorch's `torch.optim.Adam` (no weight decay, no amsgrad):
//!
//! ```text
//! t += 1
//! m = beta1 * m + (1 - beta1) * g
//! v = beta2 * v + (1 - beta2) * g^2
//! p -= lr * (m / (1 - beta1^t)) / (sqrt(v / (1 - beta2^t)) + eps)
//! ```
//!
//! Variables are visited in name order, so the same state always gives the same update.

use std::collections::{BTreeMap, HashMap};

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use candle_nn::VarMap;

use crate::error::{ModelError, Result};

/// Adam's hyper-parameters (PyTorch's defaults apart from the learning rate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamParams {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl AdamParams {
    /// PyTorch's defaults (betas 0.9, 0.999, eps 1e-8) at learning rate `lr`.
    pub fn with_lr(lr: f64) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

struct Slot {
    name: String,
    var: Var,
    m: Tensor,
    v: Tensor,
}

/// Gradients of an [`Adam`]'s variables summed over several backward passes.
pub struct GradSum(Vec<Option<Tensor>>);

/// Adam over every variable of a VarMap.
pub struct Adam {
    params: AdamParams,
    slots: Vec<Slot>,
    step: u64,
}

impl Adam {
    /// Zero moments for every variable currently in `varmap`.
    pub fn new(varmap: &VarMap, params: AdamParams) -> Result<Self> {
        let data = varmap
            .data()
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let mut named: Vec<(&String, &Var)> = data.iter().collect();
        named.sort_by(|a, b| a.0.cmp(b.0));
        let slots = named
            .into_iter()
            .map(|(name, var)| {
                let zeros = var.as_tensor().zeros_like()?;
                Ok(Slot {
                    name: name.clone(),
                    var: var.clone(),
                    m: zeros.clone(),
                    v: zeros,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            params,
            slots,
            step: 0,
        })
    }

    pub fn params(&self) -> AdamParams {
        self.params
    }

    pub fn set_learning_rate(&mut self, lr: f64) {
        self.params.lr = lr;
    }

    /// Updates taken so far (`t`).
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Backpropagates `loss` and takes one step.
    pub fn backward_step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        self.step(&grads)
    }

    /// One update from gradients; variables without a gradient are left alone (their
    /// moments too), as PyTorch skips parameters whose `.grad` is None.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        let mut sum = self.grad_sum();
        self.accumulate(&mut sum, grads)?;
        self.step_sum(&sum)
    }

    /// An empty gradient sum for [`Adam::accumulate`] (gradient accumulation: a batch
    /// split into parts whose losses add up to the batch's).
    pub fn grad_sum(&self) -> GradSum {
        GradSum(vec![None; self.slots.len()])
    }

    /// Adds the variables' gradients from `grads` to `sum`. Only the variables' gradients
    /// are kept, so the store (which holds one per graph node) can be dropped at once.
    pub fn accumulate(&self, sum: &mut GradSum, grads: &GradStore) -> Result<()> {
        for (slot, acc) in self.slots.iter().zip(sum.0.iter_mut()) {
            if let Some(g) = grads.get(slot.var.as_tensor()) {
                *acc = Some(match acc.take() {
                    None => g.clone(),
                    Some(prev) => (prev + g)?,
                });
            }
        }
        Ok(())
    }

    /// One update from accumulated gradients.
    pub fn step_sum(&mut self, sum: &GradSum) -> Result<()> {
        self.step += 1;
        let AdamParams {
            lr,
            beta1,
            beta2,
            eps,
        } = self.params;
        let t = self.step as i32;
        let correction1 = 1.0 - beta1.powi(t);
        let correction2 = 1.0 - beta2.powi(t);
        for (slot, g) in self.slots.iter_mut().zip(&sum.0) {
            let Some(g) = g else {
                continue;
            };
            let m = ((&slot.m * beta1)? + (g * (1.0 - beta1))?)?;
            let v = ((&slot.v * beta2)? + (g.sqr()? * (1.0 - beta2))?)?;
            let m_hat = (&m / correction1)?;
            let v_hat = (&v / correction2)?;
            let update = ((m_hat / (v_hat.sqrt()? + eps)?)? * lr)?;
            slot.var.set(&slot.var.as_tensor().sub(&update)?)?;
            slot.m = m;
            slot.v = v;
        }
        Ok(())
    }

    /// The moments as named tensors (`m.<var>`, `v.<var>`), for saving.
    pub fn state_tensors(&self) -> BTreeMap<String, Tensor> {
        let mut out = BTreeMap::new();
        for slot in &self.slots {
            out.insert(format!("m.{}", slot.name), slot.m.clone());
            out.insert(format!("v.{}", slot.name), slot.v.clone());
        }
        out
    }

    /// Restores moments saved by [`Adam::state_tensors`] and the step count. Every
    /// variable must have both moments of its own shape.
    pub fn load_state(&mut self, tensors: &HashMap<String, Tensor>, step: u64) -> Result<()> {
        for slot in &mut self.slots {
            for (prefix, target) in [("m", &mut slot.m), ("v", &mut slot.v)] {
                let key = format!("{prefix}.{}", slot.name);
                let t = tensors
                    .get(&key)
                    .ok_or_else(|| ModelError::Optimiser(format!("'{key}' is missing")))?;
                if t.dims() != slot.var.as_tensor().dims() {
                    return Err(ModelError::Optimiser(format!(
                        "'{key}' is {:?}, the variable is {:?}",
                        t.dims(),
                        slot.var.as_tensor().dims()
                    )));
                }
                *target = t.to_device(slot.var.device())?;
            }
        }
        self.step = step;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    /// PyTorch's update written out in f64 scalars, independent of the tensor code.
    fn reference(p0: f64, grads: &[f64], params: AdamParams) -> f64 {
        let (mut p, mut m, mut v) = (p0, 0.0, 0.0);
        for (i, &g) in grads.iter().enumerate() {
            let t = (i + 1) as i32;
            m = params.beta1 * m + (1.0 - params.beta1) * g;
            v = params.beta2 * v + (1.0 - params.beta2) * g * g;
            let denom = (v / (1.0 - params.beta2.powi(t))).sqrt() + params.eps;
            p -= params.lr / (1.0 - params.beta1.powi(t)) * m / denom;
        }
        p
    }

    #[test]
    fn first_step_moves_each_weight_by_lr_against_its_gradient_sign() {
        // After one step m_hat = g and v_hat = g^2, so the move is lr * g / (|g| + eps).
        let varmap = VarMap::new();
        varmap
            .get(
                (3,),
                "w",
                candle_nn::Init::Const(0.0),
                DType::F32,
                &Device::Cpu,
            )
            .unwrap();
        let var = varmap.data().lock().unwrap()["w"].clone();
        var.set(&Tensor::new(&[1.0f32, -2.0, 0.5], &Device::Cpu).unwrap())
            .unwrap();
        let mut adam = Adam::new(&varmap, AdamParams::with_lr(0.1)).unwrap();
        // loss = sum(c * w) with c = (3, -0.5, 0): gradient c; the zero gradient stays put.
        let c = Tensor::new(&[3.0f32, -0.5, 0.0], &Device::Cpu).unwrap();
        let loss = (var.as_tensor() * &c).unwrap().sum_all().unwrap();
        adam.backward_step(&loss).unwrap();
        let got = var.as_tensor().to_vec1::<f32>().unwrap();
        let expected = [
            1.0 - 0.1 * 3.0 / (3.0 + 1e-8),
            -2.0 + 0.1 * 0.5 / (0.5 + 1e-8),
            0.5,
        ];
        for (g, e) in got.iter().zip(expected) {
            assert!((f64::from(*g) - e).abs() < 1e-6, "{got:?} vs {expected:?}");
        }
        assert_eq!(adam.step_count(), 1);
    }

    #[test]
    fn several_steps_follow_pytorchs_formula() {
        // loss = 0.5 * a * (w - target)^2 has gradient a * (w - target), which changes
        // as w moves: compare a trajectory of 5 steps with the scalar reference.
        let params = AdamParams {
            lr: 0.05,
            beta1: 0.8,
            beta2: 0.95,
            eps: 1e-3,
        };
        let (a, target, w0) = (4.0f64, 0.25f64, 1.5f64);
        let varmap = VarMap::new();
        varmap
            .get(
                (1,),
                "w",
                candle_nn::Init::Const(w0),
                DType::F32,
                &Device::Cpu,
            )
            .unwrap();
        let var = varmap.data().lock().unwrap()["w"].clone();
        let mut adam = Adam::new(&varmap, params).unwrap();
        let mut p = w0;
        let mut grads_seen = Vec::new();
        for _ in 0..5 {
            let diff = (var.as_tensor() - target).unwrap();
            let loss = (diff.sqr().unwrap() * (0.5 * a))
                .unwrap()
                .sum_all()
                .unwrap();
            grads_seen.push(a * (p - target));
            adam.backward_step(&loss).unwrap();
            p = reference(w0, &grads_seen, params);
            let got = f64::from(var.as_tensor().to_vec1::<f32>().unwrap()[0]);
            assert!(
                (got - p).abs() < 1e-5,
                "step {}: {got} vs {p}",
                grads_seen.len()
            );
        }
        // The hand-computed first step: m_hat = g = 5, v_hat = 25: 1.5 - 0.05 * 5 / 5.001.
        let first = reference(w0, &grads_seen[..1], params);
        assert!((first - (1.5 - 0.05 * 5.0 / 5.001)).abs() < 1e-12);
    }

    #[test]
    fn saved_state_continues_identically() {
        let make = || {
            let varmap = VarMap::new();
            varmap
                .get(
                    (4,),
                    "w",
                    candle_nn::Init::Const(1.0),
                    DType::F32,
                    &Device::Cpu,
                )
                .unwrap();
            varmap
        };
        let loss_of = |varmap: &VarMap, k: f64| {
            let var = varmap.data().lock().unwrap()["w"].clone();
            (var.as_tensor().sqr().unwrap() * k)
                .unwrap()
                .sum_all()
                .unwrap()
        };
        let straight = make();
        let mut adam = Adam::new(&straight, AdamParams::with_lr(0.01)).unwrap();
        for k in 1..=4 {
            adam.backward_step(&loss_of(&straight, k as f64)).unwrap();
        }

        let first = make();
        let mut adam1 = Adam::new(&first, AdamParams::with_lr(0.01)).unwrap();
        for k in 1..=2 {
            adam1.backward_step(&loss_of(&first, k as f64)).unwrap();
        }
        let saved: HashMap<String, Tensor> = adam1.state_tensors().into_iter().collect();
        let weights = first.data().lock().unwrap()["w"]
            .as_tensor()
            .copy()
            .unwrap();
        let second = make();
        second.data().lock().unwrap()["w"].set(&weights).unwrap();
        let mut adam2 = Adam::new(&second, AdamParams::with_lr(0.01)).unwrap();
        adam2.load_state(&saved, adam1.step_count()).unwrap();
        for k in 3..=4 {
            adam2.backward_step(&loss_of(&second, k as f64)).unwrap();
        }
        let a = straight.data().lock().unwrap()["w"]
            .as_tensor()
            .to_vec1::<f32>()
            .unwrap();
        let b = second.data().lock().unwrap()["w"]
            .as_tensor()
            .to_vec1::<f32>()
            .unwrap();
        assert_eq!(a, b);
    }
}
