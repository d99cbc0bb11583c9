//! Behaviour of the fast path beyond parity: chunked streaming equals one pass, memory
//! stays flat in the input length, bad input is an error, and the kernels agree with
//! naive loops.

use hava_bench::mesh::Template;
use hava_bench::reference::{max_abs_diff, pseudo_random, random_features, reference_stage1};
use hava_engine::kernels::{Graph, MatRef, matmul};
use hava_engine::{NamedWeights, Stage1Engine, Workspace};
use hava_model::{ModelConfig, Variant};

fn engine(n: usize, variant: Variant) -> (Stage1Engine, Template, ModelConfig) {
    let cfg = ModelConfig {
        variant,
        ..ModelConfig::default()
    };
    let t = Template::grid(n).unwrap();
    let (_, varmap) = reference_stage1(&cfg, &t, 21).unwrap();
    let e = Stage1Engine::from_varmap(&cfg, &t.offsets, &t.indices, &varmap).unwrap();
    (e, t, cfg)
}

#[test]
fn chunked_streaming_equals_one_pass() {
    let (e, t, cfg) = engine(300, Variant::LgGcn);
    let frames = 11;
    let features = random_features(&cfg, frames, 2);
    let whole = e
        .forward(&mut Workspace::new(64), &features, Some(&t.vertices))
        .unwrap();
    for chunk in [1, 3, 4, 10] {
        let got = e
            .forward(&mut Workspace::new(chunk), &features, Some(&t.vertices))
            .unwrap();
        let diff = max_abs_diff(&got, &whole);
        assert!(diff <= 1e-6, "chunk {chunk}: differs by {diff:e}");
    }
    // Streaming by the caller, frame windows handed over piece by piece.
    let fl = e.feature_len();
    let mut ws = Workspace::new(4);
    let mut streamed = Vec::new();
    for piece in features.chunks(5 * fl) {
        streamed.extend(e.forward(&mut ws, piece, Some(&t.vertices)).unwrap());
    }
    assert!(max_abs_diff(&streamed, &whole) <= 1e-6);
}

#[test]
fn frames_are_independent_and_outputs_depend_on_input() {
    let (e, t, cfg) = engine(200, Variant::LgGcn);
    let a = random_features(&cfg, 2, 3);
    let b = random_features(&cfg, 2, 4);
    let mut ws = Workspace::new(8);
    let ya = e.forward(&mut ws, &a, None).unwrap();
    let yb = e.forward(&mut ws, &b, None).unwrap();
    assert!(
        max_abs_diff(&ya, &yb) > 1e-3,
        "output ignores the speech input"
    );
    // Frame 1 of `a` alone gives the same as inside the pair.
    let fl = e.feature_len();
    let single = e.forward(&mut ws, &a[fl..], None).unwrap();
    assert!(max_abs_diff(&single, &ya[t.vertex_count() * 3..]) <= 1e-6);
}

#[test]
fn memory_is_flat_in_audio_length() {
    let (e, t, cfg) = engine(500, Variant::LgGcn);
    let mut ws = Workspace::new(4);
    let mut out = vec![0f32; 4 * 500 * 3];
    let chunk = random_features(&cfg, 4, 1);
    e.forward_into(&mut ws, &chunk, Some(&t.vertices), &mut out)
        .unwrap();
    let after_one = ws.allocated_bytes();
    for _ in 0..30 {
        e.forward_into(&mut ws, &chunk, Some(&t.vertices), &mut out)
            .unwrap();
    }
    assert_eq!(ws.allocated_bytes(), after_one);
    // A long input in one call is still processed in chunks of 4 frames.
    let long = random_features(&cfg, 40, 1);
    e.forward(&mut ws, &long, None).unwrap();
    assert_eq!(ws.allocated_bytes(), after_one);
}

#[test]
fn bad_input_is_an_error() {
    let (e, t, cfg) = engine(100, Variant::GGcn);
    let mut ws = Workspace::new(4);
    let fl = e.feature_len();
    let err = e
        .forward(&mut ws, &vec![0.0; fl + 1], None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("whole number"), "{err}");
    let mut nan = random_features(&cfg, 2, 1);
    nan[fl + 3] = f32::NAN;
    let err = e.forward(&mut ws, &nan, None).unwrap_err().to_string();
    assert!(err.contains("frame 1"), "{err}");
    let err = e
        .forward(
            &mut ws,
            &random_features(&cfg, 1, 1),
            Some(&t.vertices[3..]),
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("template"), "{err}");
    let mut short = vec![0f32; 10];
    let err = e
        .forward_into(&mut ws, &random_features(&cfg, 1, 1), None, &mut short)
        .unwrap_err()
        .to_string();
    assert!(err.contains("output"), "{err}");
}

#[test]
fn missing_or_misshapen_weights_are_named() {
    let cfg = ModelConfig::default();
    let t = Template::grid(50).unwrap();
    let (_, varmap) = reference_stage1(&cfg, &t, 1).unwrap();
    let mut tensors: std::collections::HashMap<_, _> =
        hava_model::checkpoint::varmap_tensors(&varmap)
            .into_iter()
            .collect();
    tensors.remove("fsm.gcn3.w1.bias");
    let err = Stage1Engine::new(
        &cfg,
        &t.offsets,
        &t.indices,
        &NamedWeights::new(tensors.clone()),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("fsm.gcn3.w1.bias"), "{err}");
    // Weights for another vertex count.
    let other = Template::grid(60).unwrap();
    let err = Stage1Engine::new(
        &cfg,
        &other.offsets,
        &other.indices,
        &NamedWeights::new(tensors),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("alm.fc3.weight"), "{err}");
}

#[test]
fn bad_neighbour_lists_are_errors() {
    assert!(Graph::new(&[], &[]).is_err());
    assert!(Graph::new(&[0, 2, 1], &[1]).is_err());
    assert!(Graph::new(&[0, 1, 2], &[1, 5]).is_err());
    assert!(Graph::new(&[1, 1, 2], &[0]).is_err());
}

#[test]
fn neighbour_sum_matches_a_naive_sum() {
    let t = Template::grid(70).unwrap();
    let csr = Graph::new(&t.offsets, &t.indices).unwrap();
    let width = 5;
    let x = pseudo_random(70 * width, 8);
    // Naive: scatter every directed edge.
    let mut expected = vec![0f32; 70 * width];
    for i in 0..70 {
        for k in t.offsets[i]..t.offsets[i + 1] {
            let j = t.indices[k as usize] as usize;
            for c in 0..width {
                expected[i * width + c] += x[j * width + c];
            }
        }
    }
    let mut wide = vec![0f32; 70 * 2 * width];
    for i in 0..70 {
        wide[i * 2 * width..i * 2 * width + width].copy_from_slice(&x[i * width..(i + 1) * width]);
    }
    csr.neighbour_sum_in_place(&mut wide, 2 * width, width);
    let mut dense = vec![0f32; 70 * width];
    csr.neighbour_sum(&x, width, &mut dense, width, width);
    for i in 0..70 {
        let right = &wide[i * 2 * width + width..(i + 1) * 2 * width];
        assert!(max_abs_diff(right, &expected[i * width..(i + 1) * width]) <= 1e-6);
        assert_eq!(
            &wide[i * 2 * width..i * 2 * width + width],
            &x[i * width..(i + 1) * width]
        );
    }
    assert!(max_abs_diff(&dense, &expected) <= 1e-6);
}

#[test]
fn strided_matmul_matches_a_naive_product() {
    let (m, k, n) = (37, 19, 23);
    let lhs_stride = 25;
    let a = pseudo_random(m * lhs_stride, 1);
    let b = pseudo_random(k * n, 2);
    let dst_stride = 30;
    let start = pseudo_random(m * dst_stride, 3);
    for (accumulate, threads) in [(false, 1), (true, 1), (false, 2), (true, 2)] {
        let mut c = start.clone();
        matmul(
            &mut c,
            dst_stride,
            MatRef::strided(&a, m, k, lhs_stride),
            MatRef::dense(&b, k, n),
            accumulate,
            threads,
        );
        for r in 0..m {
            for j in 0..dst_stride {
                let want = if j < n {
                    let dot: f32 = (0..k).map(|q| a[r * lhs_stride + q] * b[q * n + j]).sum();
                    dot + if accumulate {
                        start[r * dst_stride + j]
                    } else {
                        0.0
                    }
                } else {
                    start[r * dst_stride + j]
                };
                let got = c[r * dst_stride + j];
                assert!((got - want).abs() <= 1e-5, "({r}, {j}) {got} != {want}");
            }
        }
    }
}

#[test]
fn transposed_lhs_matmul_matches_a_naive_product() {
    // lhs is (k, m) with padded rows, read as its transpose (m, k).
    let (m, k, n) = (13, 29, 7);
    let lhs_stride = 17;
    let a = pseudo_random(k * lhs_stride, 4);
    let b = pseudo_random(k * n, 5);
    let dst_stride = 9;
    let start = pseudo_random(m * dst_stride, 6);
    for (accumulate, threads) in [(false, 1), (true, 1), (true, 2)] {
        let mut c = start.clone();
        hava_engine::kernels::matmul_transposed_lhs(
            &mut c,
            dst_stride,
            MatRef::strided(&a, k, m, lhs_stride),
            MatRef::dense(&b, k, n),
            accumulate,
            threads,
        );
        for r in 0..m {
            for j in 0..dst_stride {
                let want = if j < n {
                    let dot: f32 = (0..k).map(|q| a[q * lhs_stride + r] * b[q * n + j]).sum();
                    dot + if accumulate {
                        start[r * dst_stride + j]
                    } else {
                        0.0
                    }
                } else {
                    start[r * dst_stride + j]
                };
                let got = c[r * dst_stride + j];
                assert!((got - want).abs() <= 1e-5, "({r}, {j}) {got} != {want}");
            }
        }
    }
}
