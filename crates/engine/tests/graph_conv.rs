//! The fused GraphConv kernel against a plain reference (naive neighbour sum, naive
//! product, epilogue), for every instruction set this CPU has (the AVX-512, AVX2 and
//! scalar kernels), on odd shapes that exercise the partial row blocks and the masked
//! last column vector.

use hava_bench::mesh::Template;
use hava_bench::reference::pseudo_random;
use hava_engine::graph_conv::{GraphConvParams, Isa, graph_conv_layer};
use hava_engine::kernels::Graph;

/// A graph of `n` vertices: a triangulated grid (mesh-like degrees), or for tiny `n` a
/// path, plus one isolated vertex when `n >= 3` (degree 0 must work).
fn graph(n: usize) -> Graph {
    if n >= 9 {
        let t = Template::grid(n).expect("grid");
        return Graph::new(&t.offsets, &t.indices).expect("valid");
    }
    let mut lists: Vec<Vec<u32>> = vec![Vec::new(); n];
    let linked = if n >= 3 { n - 1 } else { n };
    for i in 1..linked {
        lists[i].push((i - 1) as u32);
        lists[i - 1].push(i as u32);
    }
    let mut offsets = vec![0u32];
    let mut indices = Vec::new();
    for l in &lists {
        indices.extend(l);
        offsets.push(indices.len() as u32);
    }
    Graph::new(&offsets, &indices).expect("valid")
}

struct Case {
    n: usize,
    k: usize,
    h: usize,
    edges: bool,
    row_const: bool,
    b1: bool,
    x_stride_pad: usize,
    y_stride_pad: usize,
}

/// The layer computed the plain way, in f64.
#[allow(clippy::too_many_arguments)]
fn reference(csr: &Graph, p: &GraphConvParams<'_>, x: &[f32], xs: usize, n: usize) -> Vec<f32> {
    let (k, h) = (p.k, p.h);
    let mut y = vec![0f32; n * h];
    for i in 0..n {
        let mut nb = vec![0f64; k];
        for &j in csr.neighbours(i) {
            for c in 0..k {
                nb[c] += x[j as usize * xs + c] as f64;
            }
        }
        for o in 0..h {
            let mut t = 0f64;
            for c in 0..k {
                t += x[i * xs + c] as f64 * p.w[c * h + o] as f64;
                if p.edges {
                    t += nb[c] * p.w[(k + c) * h + o] as f64;
                }
            }
            if let Some(rc) = p.row_const {
                t += rc[i * h + o] as f64;
            }
            t += p.b0[o] as f64;
            if let Some(b1) = p.b1 {
                t += csr.degrees()[i] as f64 * b1[o] as f64;
            }
            let t = t as f32;
            y[i * h + o] = if t >= 0.0 { t } else { p.slope * t };
        }
    }
    y
}

fn check(case: &Case, seed: u64) {
    let csr = graph(case.n);
    let (n, k, h) = (case.n, case.k, case.h);
    let xs = k + case.x_stride_pad;
    let ys = h + case.y_stride_pad;
    let parts = if case.edges { 2 } else { 1 };
    let x = pseudo_random(n * xs, seed);
    let w = pseudo_random(parts * k * h, seed + 1);
    let b0 = pseudo_random(h, seed + 2);
    let b1 = pseudo_random(h, seed + 3);
    let rc = pseudo_random(n * h, seed + 4);
    let p = GraphConvParams {
        w: &w,
        k,
        h,
        edges: case.edges,
        row_const: case.row_const.then_some(&rc[..]),
        b0: &b0,
        b1: case.b1.then_some(&b1[..]),
        slope: 0.2,
    };
    let want = reference(&csr, &p, &x, xs, n);
    for isa in Isa::available() {
        // Padding columns of y must be left alone: fill them with a sentinel.
        let mut y = vec![7.5f32; n * ys];
        graph_conv_layer(isa, &csr, &p, &x, xs, &mut y, ys);
        for i in 0..n {
            for o in 0..ys {
                let got = y[i * ys + o];
                if o >= h {
                    assert_eq!(
                        got, 7.5,
                        "{isa:?} n={n} k={k} h={h}: wrote padding ({i}, {o})"
                    );
                    continue;
                }
                let expect = want[i * h + o];
                let tol = 1e-5 * (1.0 + expect.abs()) * (1.0 + k as f32).sqrt();
                assert!(
                    (got - expect).abs() <= tol,
                    "{isa:?} n={n} k={k} h={h} edges={} c={} b1={}: y[{i}, {o}] = {got}, want {expect}",
                    case.edges,
                    case.row_const,
                    case.b1
                );
            }
        }
    }
}

#[test]
fn fused_layer_matches_the_plain_reference_on_every_isa() {
    let mut seed = 10;
    for &n in &[1usize, 2, 5, 7, 12, 13, 100] {
        for &(k, h) in &[
            (64usize, 64usize),
            (8, 64),
            (1, 1),
            (5, 3),
            (17, 16),
            (16, 17),
            (33, 70),
            (3, 130),
            (0, 20),
        ] {
            for &edges in &[true, false] {
                seed += 5;
                check(
                    &Case {
                        n,
                        k,
                        h,
                        edges,
                        row_const: seed % 2 == 0,
                        b1: edges,
                        x_stride_pad: (seed % 3) as usize,
                        y_stride_pad: (seed % 4) as usize,
                    },
                    seed,
                );
            }
        }
    }
}

#[test]
fn fused_layer_handles_every_epilogue_combination() {
    for (i, &(row_const, b1)) in [(false, false), (true, false), (false, true), (true, true)]
        .iter()
        .enumerate()
    {
        check(
            &Case {
                n: 23,
                k: 64,
                h: 64,
                edges: true,
                row_const,
                b1,
                x_stride_pad: 0,
                y_stride_pad: 0,
            },
            100 + i as u64,
        );
    }
}

#[test]
fn every_isa_gives_nearly_the_same_bits() {
    // The kernels differ only in summation order and FMA rounding.
    let csr = graph(5023);
    let (k, h) = (64, 64);
    let x = pseudo_random(5023 * k, 1);
    let w: Vec<f32> = pseudo_random(2 * k * h, 2)
        .iter()
        .map(|v| v * 0.2)
        .collect();
    let b0 = pseudo_random(h, 3);
    let b1 = pseudo_random(h, 4);
    let p = GraphConvParams {
        w: &w,
        k,
        h,
        edges: true,
        row_const: None,
        b0: &b0,
        b1: Some(&b1),
        slope: 0.01,
    };
    let mut outs = Vec::new();
    for isa in Isa::available() {
        let mut y = vec![0f32; 5023 * h];
        graph_conv_layer(isa, &csr, &p, &x, k, &mut y, h);
        outs.push((isa, y));
    }
    let (first, base) = &outs[0];
    for (isa, y) in &outs[1..] {
        let d = base
            .iter()
            .zip(y)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(d <= 1e-4, "{first:?} vs {isa:?}: max |diff| {d}");
    }
    assert!(Isa::available().contains(&Isa::detect()));
    assert!(Isa::available().contains(&Isa::Scalar));
}
