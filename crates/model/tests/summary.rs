//! The size/cost summary against the models actually built, and against a GraphConv cost
//! computed independently by hand.

mod common;

use candle_nn::{VarBuilder, VarMap};
use common::csr_from_edges;
use hava_model::{DType, Device, ModelConfig, ModelSummary, Psm, Stage1, Variant};

fn built_params(varmap: &VarMap, prefix: &str) -> u64 {
    let data = varmap.data().lock().unwrap();
    data.iter()
        .filter(|(k, _)| k.starts_with(prefix))
        .map(|(_, v)| v.as_tensor().elem_count() as u64)
        .sum()
}

/// A ring of n vertices, each also joined to the one two further on.
fn ring(n: u32) -> Vec<[u32; 2]> {
    (0..n)
        .flat_map(|i| [[i, (i + 1) % n], [i, (i + 2) % n]])
        .collect()
}

#[test]
fn parameter_counts_equal_the_built_models_for_every_variant() {
    let n = 40;
    let edges = ring(n as u32);
    let (offsets, indices) = csr_from_edges(n, &edges);
    for variant in [Variant::LgGcn, Variant::LGcn, Variant::GGcn, Variant::LgMlp] {
        let cfg = ModelConfig {
            variant,
            ..ModelConfig::default()
        };
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        Stage1::new(&cfg, &offsets, &indices, vb.clone()).unwrap();
        Psm::new(&cfg, vb.pp("psm")).unwrap();
        let summary = ModelSummary::new(&cfg, n, indices.len());
        for m in &summary.modules {
            let expected = if m.present {
                built_params(&varmap, &format!("{}.", m.name))
            } else {
                0
            };
            let reported = if m.present { m.params } else { 0 };
            assert_eq!(
                reported,
                expected,
                "{} params of {}",
                variant.name(),
                m.name
            );
        }
        assert_eq!(
            summary.stage1_params() + summary.stage2_params(),
            built_params(&varmap, "")
        );
        let table = summary.to_string();
        assert!(
            table.contains("fsm") && table.contains(variant.name()),
            "{table}"
        );
    }
}

#[test]
fn graphconv_flops_agree_with_design_benchmark_figure() {
    // Counted by hand: 8 GraphConv layers, hidden 64, N = 5023, one second at 60 fps is
    // 39.5 GFLOP (the w0 and w1 products of 64 -> 64 layers). Choose S so the fused input
    // is 64 wide too: 8 + S + 41 = 64.
    let mut cfg = ModelConfig::default();
    cfg.agm.out = 15;
    assert_eq!(cfg.fsm_in_dim(), 64);
    let summary = ModelSummary::new(&cfg, 5023, 2 * 14_995);
    let fsm = summary.modules.iter().find(|m| m.name == "fsm").unwrap();
    let per_second = fsm.flops_per_frame as f64 * 60.0;
    // Ours adds biases, neighbour sums, residuals and the output layer: a few percent more.
    let ratio = per_second / 39.5e9;
    assert!(
        (1.0..1.06).contains(&ratio),
        "{per_second:e} FLOP/s of audio, ratio {ratio}"
    );
}

#[test]
fn no_edges_variant_costs_less() {
    let full = ModelSummary::new(&ModelConfig::default(), 100, 600);
    let cfg = ModelConfig {
        variant: Variant::LgMlp,
        ..ModelConfig::default()
    };
    let mlp = ModelSummary::new(&cfg, 100, 600);
    assert!(mlp.stage1_flops_per_frame() < full.stage1_flops_per_frame());
    assert!(mlp.stage1_params() < full.stage1_params());
}
