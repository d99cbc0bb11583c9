//! Stage-1 training throughput (mesh frames per second of Adam steps) at a given vertex
//! count with the default widths, through the public `run()` API on a generated dataset,
//! with the fused GraphConv op and with the composite candle layers side by side.
//!
//! `cargo run --release -p hava-train --example throughput -- VERTICES [BATCH] [STEPS] [MICRO]`
//! (defaults: 5023 vertices, batch 64, 4 steps, whole batch per pass; MICRO frames per
//! forward/backward pass with gradient accumulation). The dataset is one sequence of noise
//! audio and a strip-triangulated mesh; only the cost matters here, not what is learnt.

use std::f64::consts::TAU;

use hava_io::npy::{ArrayData, NpyArray};
use hava_io::pickle::PyValue;
use hava_mesh::Mesh;
use hava_model::ModelConfig;
use hava_train::{Stage, TrainOptions, run};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args
        .get(1)
        .map_or(5023, |a| a.parse().expect("vertex count"));
    let batch: usize = args.get(2).map_or(64, |a| a.parse().expect("batch"));
    let steps: u64 = args.get(3).map_or(4, |a| a.parse().expect("steps"));
    let micro: Option<usize> = args.get(4).map(|a| a.parse().expect("micro-batch frames"));
    let dir = tempfile::tempdir().expect("temp dir");
    let data = dir.path().join("data");
    for sub in ["wav", "vertices_npy"] {
        std::fs::create_dir_all(data.join(sub)).unwrap();
    }
    // Enough frames for `steps + 1` batches.
    let frames = batch * (steps as usize + 2);
    let seconds = frames as f64 / 60.0;
    let rate = 16_000u32;
    let mut wav = hound::WavWriter::create(
        data.join("wav/S_sentence01.wav"),
        hound::WavSpec {
            channels: 1,
            sample_rate: rate,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        },
    )
    .unwrap();
    for i in 0..(seconds * f64::from(rate)) as usize {
        let t = i as f64 / f64::from(rate);
        wav.write_sample(((0.3 * (TAU * 440.0 * t).sin()) * 32767.0) as i16)
            .unwrap();
    }
    wav.finalize().unwrap();
    let template: Vec<[f32; 3]> = (0..n)
        .map(|i| [i as f32 * 1e-4, (i % 7) as f32 * 1e-3, 0.0])
        .collect();
    let verts: Vec<f32> = (0..frames)
        .flat_map(|_| template.iter().flatten().copied())
        .collect();
    hava_io::npy::write_f32(
        data.join("vertices_npy/S_sentence01.npy"),
        &[frames, n * 3],
        &verts,
    )
    .unwrap();
    std::fs::copy(
        data.join("wav/S_sentence01.wav"),
        data.join("wav/S_sentence02.wav"),
    )
    .unwrap();
    std::fs::copy(
        data.join("vertices_npy/S_sentence01.npy"),
        data.join("vertices_npy/S_sentence02.npy"),
    )
    .unwrap();
    let array = NpyArray::new(
        vec![n, 3],
        ArrayData::Float32(template.iter().flatten().copied().collect()),
        false,
    )
    .unwrap();
    hava_io::pickle_writer::write(
        data.join("templates.pkl"),
        &hava_io::pickle_writer::str_dict([("S", PyValue::Array(array))]),
    )
    .unwrap();
    let faces: Vec<[u32; 3]> = (0..n as u32 - 2).map(|i| [i, i + 1, i + 2]).collect();
    let topology = dir.path().join("strip.obj");
    Mesh {
        vertices: template,
        faces,
        uvs: None,
        normals: None,
    }
    .save(&topology)
    .unwrap();

    let mut cfg = ModelConfig::default();
    cfg.features.backend = "log-mel".into();
    cfg.features.dim = 80;
    let mut rates = Vec::new();
    for fused in [true, false] {
        let mut o = TrainOptions::new(
            Stage::Stage1,
            &data,
            dir.path().join(if fused { "fused" } else { "reference" }),
            cfg.clone(),
        );
        o.topology = Some(topology.clone());
        o.batch = Some(batch);
        o.split = hava_train::SplitChoice::Holdout;
        o.holdout_fraction = 0.5;
        o.stop_after = Some(steps);
        o.micro_batch = micro;
        o.fused_graph_conv = fused;
        let start = std::time::Instant::now();
        // Silent: the line below is what this example measures.
        let summary = run(&o, &()).expect("training runs");
        println!(
            "{} GraphConv: {n} vertices, batch {batch} (micro-batch {micro:?}): {} steps, {:.2} frames/s of step time ({:.2} s per step); wall {:.1} s",
            if fused { "fused" } else { "composite" },
            summary.steps,
            summary.frames_per_second,
            batch as f64 / summary.frames_per_second,
            start.elapsed().as_secs_f64()
        );
        rates.push(summary.frames_per_second);
    }
    println!(
        "fused / composite training speed: {:.2}x",
        rates[0] / rates[1]
    );
}
