//! Criterion benchmarks of the fast paths: one GraphConv layer (CSR neighbour sum, one
//! product against the stacked `[W0 + I; W1]`, bias + LeakyReLU epilogue) as the fused
//! kernel for every instruction set the CPU has and as the earlier three passes over the
//! gemm crate, the machine's GEMM rate on the same gemm crate, stage 1
//! per chunk of frames and stage 2 (PsM) per chunk, at the default face size (468
//! vertices). `HAVA_BENCH_FLAME=1` adds the FLAME size (5023 vertices), which takes
//! several times longer. `cargo bench -p hava-engine` runs them; `hava bench` prints the
//! whole side-by-side report instead.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use hava_bench::mesh::{self, Template};
use hava_bench::reference::{
    pseudo_random, random_features, random_mels, reference_psm, reference_stage1,
};
use hava_engine::face_engine::DEFAULT_CHUNK_FRAMES;
use hava_engine::graph_conv::{self, GraphConvParams, Isa};
use hava_engine::kernels::{Graph, MatRef, graph_conv_epilogue, matmul};
use hava_engine::{PsmEngine, Stage1Engine, Workspace};
use hava_model::ModelConfig;

fn meshes() -> Vec<(&'static str, Template)> {
    let mut m = vec![(
        "face",
        Template::grid(mesh::FACE_VERTICES).expect("face grid"),
    )];
    if std::env::var_os("HAVA_BENCH_FLAME").is_some_and(|v| v != "0") {
        m.push(("flame", mesh::flame_or_grid().expect("FLAME-sized mesh")));
    }
    m
}

fn graph_conv_layer(c: &mut Criterion) {
    let h = ModelConfig::default().fsm.hidden;
    let mut group = c.benchmark_group("graph_conv_layer");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3));
    for (label, t) in meshes() {
        let csr = Graph::new(&t.offsets, &t.indices).expect("valid graph");
        let n = csr.vertex_count();
        let stride = 2 * h;
        let w = pseudo_random(2 * h * h, 1);
        let b0 = pseudo_random(h, 2);
        let b1 = pseudo_random(h, 3);
        let mut a = pseudo_random(n * stride, 4);
        let mut y = vec![0f32; n * stride];
        // Throughput in FLOP (2 per multiply-add of the product), comparable with the
        // GEMM group's.
        group.throughput(Throughput::Elements((2 * n * 2 * h * h) as u64));
        group.bench_function(format!("{label}/gemm_3_pass"), |bench| {
            bench.iter(|| {
                csr.neighbour_sum_in_place(&mut a, stride, h);
                matmul(
                    &mut y,
                    stride,
                    MatRef::strided(&a, n, 2 * h, stride),
                    MatRef::dense(&w, 2 * h, h),
                    false,
                    1,
                );
                graph_conv_epilogue(&mut y, stride, csr.degrees(), &b0, Some(&b1), 0.2);
                black_box(&y);
            })
        });
        let x = pseudo_random(n * h, 4);
        let mut y = vec![0f32; n * h];
        let params = GraphConvParams {
            w: &w,
            k: h,
            h,
            edges: true,
            row_const: None,
            b0: &b0,
            b1: Some(&b1),
            slope: 0.2,
        };
        for isa in Isa::available() {
            group.bench_function(format!("{label}/fused_{}", isa.name()), |bench| {
                bench.iter(|| {
                    graph_conv::graph_conv_layer(isa, &csr, &params, &x, h, &mut y, h);
                    black_box(&y);
                })
            });
        }
    }
    group.finish();
}

/// The same gemm crate on a square product one thread runs (the GraphConv layers run one
/// frame per thread), for the rate the layers are compared with.
fn gemm_rate(c: &mut Criterion) {
    let n = 512;
    let a = pseudo_random(n * n, 8);
    let b = pseudo_random(n * n, 9);
    let mut out = vec![0f32; n * n];
    let mut group = c.benchmark_group("gemm");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements((2 * n * n * n) as u64));
    group.bench_function(format!("{n}x{n}x{n}_1_thread"), |bench| {
        bench.iter(|| {
            matmul(
                &mut out,
                n,
                MatRef::dense(&a, n, n),
                MatRef::dense(&b, n, n),
                false,
                1,
            );
            black_box(&out);
        })
    });
    group.finish();
}

fn stage1_chunk(c: &mut Criterion) {
    let cfg = ModelConfig::default();
    let chunk = DEFAULT_CHUNK_FRAMES;
    let mut group = c.benchmark_group("stage1_chunk");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5))
        .throughput(Throughput::Elements(chunk as u64));
    for (label, t) in meshes() {
        let (_, varmap) = reference_stage1(&cfg, &t, 7).expect("reference model");
        let engine = Stage1Engine::from_varmap(&cfg, &t.offsets, &t.indices, &varmap)
            .expect("engine builds");
        let features = random_features(&cfg, chunk, 3);
        let mut ws = Workspace::new(chunk);
        let mut out = vec![0f32; chunk * t.vertex_count() * 3];
        group.bench_function(label, |bench| {
            bench.iter(|| {
                engine
                    .forward_into(&mut ws, &features, Some(&t.vertices), &mut out)
                    .expect("forward");
                black_box(&out);
            })
        });
    }
    group.finish();
}

fn stage2_chunk(c: &mut Criterion) {
    let cfg = ModelConfig::default();
    let chunk = DEFAULT_CHUNK_FRAMES;
    let (_, varmap) = reference_psm(&cfg, 13).expect("reference PsM");
    let engine = PsmEngine::from_varmap(&cfg, &varmap).expect("engine builds");
    let mels = random_mels(engine.mels(), chunk, 6);
    let mut stream = engine.new_stream();
    let mut out = vec![0f32; chunk * 3];
    let mut group = c.benchmark_group("stage2_chunk");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(chunk as u64));
    // Streaming: each iteration is the next chunk of one long clip (the state carries).
    group.bench_function("psm", |bench| {
        bench.iter(|| {
            engine
                .forward_chunk(&mut stream, &mels, &mut out)
                .expect("forward");
            black_box(&out);
        })
    });
    group.finish();
}

criterion_group!(
    benches,
    gemm_rate,
    graph_conv_layer,
    stage1_chunk,
    stage2_chunk
);
criterion_main!(benches);
