//! Training actually learns: on generated data where the motion is a known function of
//! the input, both stages beat the trivial prediction (static template / zero pose) on
//! held-out data by at least half within a few hundred Adam steps (stage 1: 1000 steps of
//! 16 frames, stage 2: 300 steps of 8 clips); and seeded initialisation is reproducible.
//!
//! The learning rate here is 3e-3, not the paper's 1e-4: the paper's rate is for full
//! widths and 50 epochs over ~100k frames; these tiny networks made no measurable
//! progress in 300 steps at 1e-4, and the suite must stay fast.

mod common;

use common::{csr_from_edges, pseudo_random, tiny_config};
use hava_model::checkpoint::varmap_tensors;
use hava_model::train::{Stage1Trainer, Stage2Trainer, stage1_loss, stage2_loss};
use hava_model::{Device, ModelConfig, Tensor, Variant};

const LR: f64 = 3e-3;
const STAGE1_STEPS: usize = 1000;

fn config() -> ModelConfig {
    let mut cfg = tiny_config(Variant::LgGcn);
    cfg.train.stage1.lr = LR;
    cfg.train.stage2.lr = LR;
    cfg
}

fn grid_edges(rows: u32, cols: u32) -> Vec<[u32; 2]> {
    let id = |r: u32, c: u32| r * cols + c;
    let mut edges = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            if c + 1 < cols {
                edges.push([id(r, c), id(r, c + 1)]);
            }
            if r + 1 < rows {
                edges.push([id(r, c), id(r + 1, c)]);
            }
        }
    }
    edges
}

fn tensor(data: Vec<f32>, shape: &[usize]) -> Tensor {
    Tensor::from_vec(data, shape, &Device::Cpu).unwrap()
}

/// A smooth random feature track `(len, dim)`: moving average of 4 random frames.
fn smooth_track(len: usize, dim: usize, seed: u64) -> Tensor {
    let raw = tensor(pseudo_random((len + 3) * dim, seed), &[len + 3, dim]);
    let sum = (0..4)
        .map(|k| raw.narrow(0, k, len).unwrap())
        .reduce(|a, b| (a + b).unwrap())
        .unwrap();
    (sum * 0.5).unwrap()
}

#[test]
fn stage1_learns_motion_driven_by_the_speech_window() {
    let cfg = config();
    let (w, d) = (cfg.features.window, cfg.features.dim);
    let n = 12;
    let (offsets, indices) = csr_from_edges(n, &grid_edges(3, 4));
    let frames = 320;
    // Sliding windows over one track, as real speech features overlap frame to frame.
    let track = smooth_track(frames + w, d, 5);
    let windows: Vec<Tensor> = (0..frames)
        .map(|i| track.narrow(0, i, w).unwrap())
        .collect();
    let features = Tensor::stack(&windows, 0).unwrap();
    let template = tensor(pseudo_random(n * 3, 6), &[n, 3]);
    // Each vertex moves along its own direction by the centre frame's first feature.
    let directions = (tensor(pseudo_random(n * 3, 7), &[1, n, 3]) * 0.3).unwrap();
    let drive = features
        .narrow(1, w / 2, 1)
        .unwrap()
        .narrow(2, 0, 1)
        .unwrap(); // (F, 1, 1)
    let targets = drive
        .broadcast_mul(&directions)
        .unwrap()
        .broadcast_add(&template.unsqueeze(0).unwrap())
        .unwrap();

    let (train, val) = (256, frames - 256);
    let val_features = features.narrow(0, train, val).unwrap();
    let val_targets = targets.narrow(0, train, val).unwrap();
    let error = |pred: &Tensor| {
        stage1_loss(pred, &val_targets, 0.0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    };
    let static_error = error(
        &template
            .unsqueeze(0)
            .unwrap()
            .broadcast_as(val_targets.shape())
            .unwrap(),
    );

    let mut trainer = Stage1Trainer::new(&cfg, &offsets, &indices, 1, &Device::Cpu).unwrap();
    let batch = 16;
    for step in 0..STAGE1_STEPS {
        let start = (step * batch) % train;
        let f = features.narrow(0, start, batch).unwrap();
        let t = targets.narrow(0, start, batch).unwrap();
        let loss = trainer.step(&f, &template, &t).unwrap();
        assert!(loss.is_finite(), "step {step}: loss {loss}");
    }
    let trained = error(&trainer.model.forward(&val_features, &template).unwrap());
    eprintln!("stage 1: validation L1 {trained} vs static template {static_error}");
    assert!(
        trained < 0.5 * static_error,
        "validation L1 {trained} vs static template {static_error}"
    );
}

#[test]
fn stage2_learns_pose_driven_by_past_mel_frames() {
    let cfg = config();
    let m = cfg.psm.mels;
    let (clips, t) = (24, 30);
    let mels = tensor(pseudo_random(clips * t * m, 8), &[clips, t, m]);
    // The pose follows a running mean of two mel bands (a causal function of the input).
    let mut target = vec![0f32; clips * t * 3];
    for (c, clip) in mels.to_vec3::<f32>().unwrap().iter().enumerate() {
        let mut acc = [0f32; 2];
        for (i, frame) in clip.iter().enumerate() {
            acc[0] = 0.8 * acc[0] + 0.2 * frame[0];
            acc[1] = 0.8 * acc[1] + 0.2 * frame[1];
            let o = (c * t + i) * 3;
            target[o..o + 3].copy_from_slice(&[acc[0], acc[1], 0.5 * acc[0] - acc[1]]);
        }
    }
    let target = tensor(target, &[clips, t, 3]);
    let (train, val) = (16, clips - 16);
    let val_mels = mels.narrow(0, train, val).unwrap();
    let val_target = target.narrow(0, train, val).unwrap();
    let zero_error = stage2_loss(&val_target.zeros_like().unwrap(), &val_target)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();

    let mut trainer = Stage2Trainer::new(&cfg, 2, &Device::Cpu).unwrap();
    for step in 0..300 {
        let start = (step * 8) % train;
        trainer
            .step(
                &mels.narrow(0, start, 8).unwrap(),
                &target.narrow(0, start, 8).unwrap(),
            )
            .unwrap();
    }
    let pred = trainer.model.forward(&val_mels).unwrap();
    let trained = stage2_loss(&pred, &val_target)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    eprintln!("stage 2: validation squared error {trained} vs zero pose {zero_error}");
    assert!(
        trained < 0.5 * zero_error,
        "validation squared error {trained} vs zero pose {zero_error}"
    );
}

#[test]
fn same_seed_gives_same_initial_weights() {
    let cfg = config();
    let (offsets, indices) = csr_from_edges(12, &grid_edges(3, 4));
    let weights = |seed| {
        let t = Stage1Trainer::new(&cfg, &offsets, &indices, seed, &Device::Cpu).unwrap();
        varmap_tensors(&t.varmap)
            .into_iter()
            .map(|(k, v)| (k, v.flatten_all().unwrap().to_vec1::<f32>().unwrap()))
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (weights(3), weights(3), weights(4));
    assert_eq!(a, b);
    assert_ne!(a, c);
}
