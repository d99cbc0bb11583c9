//! A tiny dataset written by the tests themselves in the FaceFormer layout (hava-io's npy
//! and pickle writers, hound for the wavs), where motion is a known function of the
//! audio: the speech is two tones whose loudness follows slow envelopes `a(t)` and
//! `b(t)`; every vertex moves along its own direction by `a(t) - mean`, and the head
//! turns about a fixed axis at an angular speed of `b(t) - mean` (so the turn since any
//! frame is the integral of the loudness since then, a causal function of the past
//! audio). A model that hears the envelopes can predict both; the static template and
//! the zero pose cannot.
#![allow(dead_code)]

use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

use hava_io::npy::{ArrayData, NpyArray};
use hava_io::pickle::PyValue;
use hava_mesh::Mesh;
use hava_model::ModelConfig;
use hava_train::{Progress, Stage, TrainOptions};

pub const SAMPLE_RATE: u32 = hava_audio::SPEECH_SAMPLE_RATE;
pub const FPS: f64 = 60.0;
pub const GRID: (usize, usize) = (4, 6);
/// Vertex displacement per unit of envelope (metres).
pub const MOTION: f64 = 0.01;
/// Head angular speed per unit of envelope (radians per second).
pub const TURN_RATE: f64 = 0.5;
pub const AXIS: [f64; 3] = [0.6, 0.8, 0.0];

/// The workspace's generator (its `uniform()` is the same [0, 1) draw as before).
pub use hava_rng::SplitMix64 as Rng;

/// A slow envelope in [0.1, 1]: three sinusoids between 0.3 and 1.5 Hz.
pub struct Envelope {
    parts: [(f64, f64); 3],
}

impl Envelope {
    pub fn random(rng: &mut Rng) -> Self {
        let mut part = || (0.3 + 1.2 * rng.uniform(), TAU * rng.uniform());
        Self {
            parts: [part(), part(), part()],
        }
    }
    pub fn at(&self, t: f64) -> f64 {
        let s: f64 = self
            .parts
            .iter()
            .map(|&(f, p)| (TAU * f * t + p).sin())
            .sum();
        0.55 + 0.45 * s / 3.0
    }
}

pub struct Spec {
    pub subjects: usize,
    pub sentences: usize,
    pub seconds: f64,
    pub with_pose: bool,
}

fn grid_faces() -> Vec<[u32; 3]> {
    let (rows, cols) = GRID;
    let id = |r: usize, c: usize| (r * cols + c) as u32;
    let mut faces = Vec::new();
    for r in 0..rows - 1 {
        for c in 0..cols - 1 {
            faces.push([id(r, c), id(r + 1, c), id(r, c + 1)]);
            faces.push([id(r + 1, c), id(r + 1, c + 1), id(r, c + 1)]);
        }
    }
    faces
}

pub fn vertex_count() -> usize {
    GRID.0 * GRID.1
}

/// Writes the dataset into `dir` (and `dir/topology.obj`); returns the topology path.
pub fn write_dataset(dir: &Path, spec: &Spec, seed: u64) -> PathBuf {
    let n = vertex_count();
    let mut rng = Rng::new(seed);
    for sub in ["wav", "vertices_npy", "poses_npy"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    let directions: Vec<[f64; 3]> = (0..n)
        .map(|_| {
            [
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
            ]
        })
        .collect();
    let mut templates = Vec::new();
    let cols = GRID.1;
    for s in 0..spec.subjects {
        let subject = format!("Subj{s}");
        let template: Vec<[f32; 3]> = (0..n)
            .map(|i| {
                let (r, c) = (i / cols, i % cols);
                [
                    0.02 * c as f32 + 0.003 * rng.uniform() as f32,
                    0.02 * r as f32 + 0.003 * rng.uniform() as f32,
                    0.01 * (s as f32 + rng.uniform() as f32),
                ]
            })
            .collect();
        for k in 0..spec.sentences {
            let key = format!("{subject}_sentence{:02}", k + 1);
            let (a, b) = (Envelope::random(&mut rng), Envelope::random(&mut rng));
            let samples = (spec.seconds * f64::from(SAMPLE_RATE)) as usize;
            let mut wav = hound::WavWriter::create(
                dir.join("wav").join(format!("{key}.wav")),
                hound::WavSpec {
                    channels: 1,
                    sample_rate: SAMPLE_RATE,
                    bits_per_sample: 16,
                    sample_format: hound::SampleFormat::Int,
                },
            )
            .unwrap();
            for i in 0..samples {
                let t = i as f64 / f64::from(SAMPLE_RATE);
                let x = 0.3 * a.at(t) * (TAU * 440.0 * t).sin()
                    + 0.3 * b.at(t) * (TAU * 3000.0 * t).sin()
                    + 0.01 * (rng.uniform() - 0.5);
                wav.write_sample((x * 32767.0) as i16).unwrap();
            }
            wav.finalize().unwrap();
            let frames = (spec.seconds * FPS) as usize;
            let mut verts = Vec::with_capacity(frames * n * 3);
            let mut pose = Vec::with_capacity(frames * 3);
            let mut turn = 0.0;
            for f in 0..frames {
                let t = f as f64 / FPS;
                let drive = MOTION * (a.at(t) - 0.55);
                for (p, d) in template.iter().zip(&directions) {
                    for c in 0..3 {
                        verts.push(p[c] + (drive * d[c]) as f32);
                    }
                }
                turn += TURN_RATE * (b.at(t) - 0.55) / FPS;
                pose.extend(AXIS.map(|c| c * turn));
            }
            hava_io::npy::write_f32(
                dir.join("vertices_npy").join(format!("{key}.npy")),
                &[frames, n * 3],
                &verts,
            )
            .unwrap();
            if spec.with_pose {
                hava_io::npy::write_f64(
                    dir.join("poses_npy").join(format!("{key}.npy")),
                    &[frames, 3],
                    &pose,
                )
                .unwrap();
            }
        }
        if s == 0 {
            let mesh = Mesh::new(template.clone(), grid_faces()).unwrap();
            mesh.save(dir.join("topology.obj")).unwrap();
        }
        let values: Vec<f32> = template.iter().flatten().copied().collect();
        let array = NpyArray::new(vec![n, 3], ArrayData::Float32(values), false).unwrap();
        templates.push((subject, PyValue::Array(array)));
    }
    hava_io::pickle_writer::write(
        dir.join("templates.pkl"),
        &hava_io::pickle_writer::str_dict(templates),
    )
    .unwrap();
    dir.join("topology.obj")
}

/// Tiny widths; log-mel speech features (8 bands) computed by the run itself.
pub fn tiny_config(lr: f64) -> ModelConfig {
    hava_testkit::tiny_config(&format!(
        r#"
variant = "lg-gcn"
[features]
dim = 8
[features.settings]
n_mels = 8
[alm]
linear_layers = 4
[agm]
conv_filters = [8, 8, 8, 8]
[fsm]
layers = 3
hidden = 16
[psm]
conv_layers = 3
conv_channels = 16
lstm_hidden = 24
[train.stage1]
lr = {lr}
batch = 16
epochs = 4
[train.stage2]
lr = {lr}
batch = 4
seq_len = 30
epochs = 10
"#
    ))
}

pub fn options(stage: Stage, data: &Path, out: &Path, topology: &Path, lr: f64) -> TrainOptions {
    let mut o = TrainOptions::new(stage, data, out, tiny_config(lr));
    o.topology = Some(topology.to_path_buf());
    o.holdout_fraction = 0.2;
    o.seed = Some(7);
    o.command_line = vec!["hava".into(), "train".into(), stage.name().into()];
    o
}

pub fn quiet() -> impl Progress {}
