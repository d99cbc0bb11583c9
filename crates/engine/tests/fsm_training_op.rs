//! The fused FsM training op against hava-model's composite candle layers (the reference,
//! whose backward passes are checked by finite differences in hava-model): outputs and
//! every gradient, on an asymmetric graph (so the transposed neighbour sum of the backward
//! is exercised) and through whole stage-1 models of every variant.

use std::sync::Arc;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use hava_bench::mesh::Template;
use hava_bench::reference::{pseudo_random, random_features, redraw_weights, reference_stage1};
use hava_engine::FusedFsmOp;
use hava_model::fsm::Fsm;
use hava_model::{ModelConfig, NeighbourGraph, Variant};

fn small_config(variant: Variant) -> ModelConfig {
    let mut cfg = ModelConfig {
        variant,
        ..ModelConfig::default()
    };
    cfg.fsm.layers = 3;
    cfg.fsm.hidden = 16;
    cfg
}

fn random_tensor(shape: &[usize], seed: u64) -> Tensor {
    let n = shape.iter().product();
    Tensor::from_vec(pseudo_random(n, seed), shape, &Device::Cpu).unwrap()
}

/// `sum(y * r)` for a fixed random `r`: every output element gets its own gradient.
fn weighted_sum(y: &Tensor, seed: u64) -> Tensor {
    (y * random_tensor(y.dims(), seed))
        .unwrap()
        .sum_all()
        .unwrap()
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// Largest difference relative to the reference's largest magnitude.
fn relative_diff(got: &[f32], expected: &[f32]) -> f32 {
    assert_eq!(got.len(), expected.len());
    let scale = expected.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(scale > 0.0, "the reference is all zeros");
    let diff = got
        .iter()
        .zip(expected)
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    diff / scale
}

/// Compares each variable's gradient of two losses over the same VarMap.
fn compare_gradients(what: &str, varmap: &VarMap, fused: &Tensor, reference: &Tensor) {
    let fused_grads = fused.backward().unwrap();
    let reference_grads = reference.backward().unwrap();
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<_> = data.keys().collect();
    names.sort();
    let mut compared = 0;
    for name in names {
        let var = data[name].as_tensor();
        let Some(expected) = reference_grads.get(var) else {
            assert!(
                fused_grads.get(var).is_none(),
                "{what}: {name} has a gradient only on the fused path"
            );
            continue;
        };
        let got = fused_grads
            .get(var)
            .unwrap_or_else(|| panic!("{what}: no fused gradient for {name}"));
        let diff = relative_diff(&values(got), &values(expected));
        assert!(
            diff < 1e-4,
            "{what}: gradient of {name} differs by {diff:e}"
        );
        compared += 1;
    }
    assert!(compared > 0, "{what}: no gradients compared");
}

/// A directed graph (neighbour lists not symmetric, a vertex without neighbours, one
/// with many) on `n` vertices.
fn asymmetric_csr(n: usize) -> (Vec<u32>, Vec<u32>) {
    let mut offsets = vec![0u32];
    let mut indices = Vec::new();
    for i in 0..n {
        if i != 3 {
            for step in [1, 2, 5] {
                indices.push(((i + step) % n) as u32);
            }
            if i % 4 == 0 {
                indices.extend([0u32, (n - 1) as u32]);
            }
        }
        offsets.push(indices.len() as u32);
    }
    (offsets, indices)
}

#[test]
fn fsm_and_its_gradients_match_the_composite_layers_on_an_asymmetric_graph() {
    let n = 23;
    let (offsets, indices) = asymmetric_csr(n);
    let graph = NeighbourGraph::from_csr(&offsets, &indices, &Device::Cpu).unwrap();
    let op = Arc::new(FusedFsmOp::new(&offsets, &indices).unwrap());
    let fused_graph = graph.clone().with_fused(op);
    let variants = [Variant::LgGcn, Variant::LGcn, Variant::GGcn, Variant::LgMlp];
    // Odd widths too, so no kernel relies on whole SIMD vectors.
    let widths = [(8, 16), (4, 16), (3, 5)];
    for (variant, (c_local, hidden)) in variants
        .iter()
        .flat_map(|&v| widths.iter().map(move |&w| (v, w)))
    {
        let mut cfg = small_config(variant);
        cfg.alm.c_local = c_local;
        cfg.fsm.hidden = hidden;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let fsm = Fsm::new(&cfg, vb.pp("fsm")).unwrap();
        redraw_weights(&varmap, 3).unwrap();
        let frames = 3;
        let local = variant
            .has_alm()
            .then(|| Var::from_tensor(&random_tensor(&[frames, n, cfg.alm.c_local], 7)).unwrap());
        let global = variant
            .has_agm()
            .then(|| Var::from_tensor(&random_tensor(&[frames, cfg.agm.out], 8)).unwrap());
        let mlm = random_tensor(&[n, cfg.mlm_dim()], 9);
        let what = variant.name();
        let (l, g) = (
            local.as_ref().map(|v| v.as_tensor()),
            global.as_ref().map(|v| v.as_tensor()),
        );
        let fused = fsm.forward_parts(l, g, &mlm, &fused_graph).unwrap();
        let reference = fsm.forward_parts(l, g, &mlm, &graph).unwrap();
        assert_eq!(fused.dims(), reference.dims());
        let diff = relative_diff(&values(&fused), &values(&reference));
        assert!(diff < 1e-5, "{what}: output differs by {diff:e}");

        let fused_loss = weighted_sum(&fused, 11);
        let reference_loss = weighted_sum(&reference, 11);
        let grads_fused = fused_loss.backward().unwrap();
        let grads_reference = reference_loss.backward().unwrap();
        for (name, input) in [("local", l), ("global", g)] {
            let Some(input) = input else { continue };
            let diff = relative_diff(
                &values(grads_fused.get(input).unwrap()),
                &values(grads_reference.get(input).unwrap()),
            );
            assert!(diff < 1e-4, "{what}: {name} gradient differs by {diff:e}");
        }
        compare_gradients(what, &varmap, &fused_loss, &reference_loss);
    }
}

#[test]
fn the_redrawn_layers_see_both_signs_so_the_slope_is_tested() {
    let n = 23;
    let (offsets, indices) = asymmetric_csr(n);
    let graph = NeighbourGraph::from_csr(&offsets, &indices, &Device::Cpu).unwrap();
    let cfg = small_config(Variant::LgGcn);
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let fsm = Fsm::new(&cfg, vb.pp("fsm")).unwrap();
    redraw_weights(&varmap, 3).unwrap();
    let mut h = random_tensor(&[3, n, cfg.fsm_in_dim()], 7);
    for k in 0..cfg.fsm.layers {
        h = fsm.layer_forward(k, &h, &graph).unwrap();
        let v = values(&h);
        assert!(
            v.iter().any(|&a| a < 0.0) && v.iter().any(|&a| a > 0.0),
            "layer {k} output has one sign only"
        );
    }
}

#[test]
fn whole_models_of_every_variant_train_the_same_with_the_fused_layers() {
    let template = Template::grid(150).unwrap();
    let t = Tensor::from_slice(&template.vertices, (150, 3), &Device::Cpu).unwrap();
    for variant in [Variant::LgGcn, Variant::LGcn, Variant::GGcn, Variant::LgMlp] {
        let cfg = small_config(variant);
        let (model, varmap) = reference_stage1(&cfg, &template, 5).unwrap();
        let op = FusedFsmOp::new(&template.offsets, &template.indices).unwrap();
        let fused_model = model.clone().with_fused_fsm(Arc::new(op));
        let (w, d) = (cfg.features.window, cfg.features.dim);
        let features =
            Tensor::from_vec(random_features(&cfg, 4, 9), (4, w, d), &Device::Cpu).unwrap();
        let fused = fused_model.forward(&features, &t).unwrap();
        let reference = model.forward(&features, &t).unwrap();
        let displacement = values(&reference.broadcast_sub(&t.unsqueeze(0).unwrap()).unwrap());
        assert!(
            displacement.iter().any(|v| v.abs() > 1e-3),
            "{}: the redrawn model does not move the mesh",
            variant.name()
        );
        let diff = relative_diff(&values(&fused), &values(&reference));
        assert!(
            diff < 1e-5,
            "{}: output differs by {diff:e}",
            variant.name()
        );
        compare_gradients(
            variant.name(),
            &varmap,
            &weighted_sum(&fused, 2),
            &weighted_sum(&reference, 2),
        );
    }
}

#[test]
fn wrong_shapes_are_errors_not_panics() {
    let (offsets, indices) = asymmetric_csr(10);
    let cfg = small_config(Variant::LgGcn);
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let fsm = Fsm::new(&cfg, vb.pp("fsm")).unwrap();
    let global = random_tensor(&[2, cfg.agm.out], 2);
    // A graph of 12 vertices carrying an op built for 10.
    let (o12, i12) = asymmetric_csr(12);
    let graph = NeighbourGraph::from_csr(&o12, &i12, &Device::Cpu)
        .unwrap()
        .with_fused(Arc::new(FusedFsmOp::new(&offsets, &indices).unwrap()));
    let local = random_tensor(&[2, 12, cfg.alm.c_local], 1);
    let mlm = random_tensor(&[12, cfg.mlm_dim()], 3);
    let err = fsm
        .forward_parts(Some(&local), Some(&global), &mlm, &graph)
        .unwrap_err()
        .to_string();
    assert!(err.contains("12 vertices"), "{err}");
    // A local feature wider than layer 0's weights expect.
    let graph10 = NeighbourGraph::from_csr(&offsets, &indices, &Device::Cpu)
        .unwrap()
        .with_fused(Arc::new(FusedFsmOp::new(&offsets, &indices).unwrap()));
    let local = random_tensor(&[2, 10, cfg.alm.c_local + 1], 1);
    let mlm = random_tensor(&[10, cfg.mlm_dim()], 3);
    let err = fsm
        .forward_parts(Some(&local), Some(&global), &mlm, &graph10)
        .unwrap_err()
        .to_string();
    assert!(err.contains("layer 0"), "{err}");
    // Frames that disagree between the parts.
    let local = random_tensor(&[3, 10, cfg.alm.c_local], 1);
    let err = fsm
        .forward_parts(Some(&local), Some(&global), &mlm, &graph10)
        .unwrap_err()
        .to_string();
    assert!(err.contains("frames"), "{err}");
    // Broken neighbour lists are refused when the op is built.
    assert!(FusedFsmOp::new(&[0, 2], &[0, 5]).is_err());
}

#[test]
fn the_output_scale_is_applied_alike_by_both_paths_and_the_engine() {
    let template = Template::grid(150).unwrap();
    let mut scaled_cfg = small_config(Variant::LgGcn);
    scaled_cfg.fsm.output_scale = 0.01;
    let plain_cfg = small_config(Variant::LgGcn);
    let (scaled, varmap) = reference_stage1(&scaled_cfg, &template, 5).unwrap();
    let (plain, _) = reference_stage1(&plain_cfg, &template, 5).unwrap();
    let op = FusedFsmOp::new(&template.offsets, &template.indices).unwrap();
    let fused = scaled.clone().with_fused_fsm(Arc::new(op));
    let (w, d) = (scaled_cfg.features.window, scaled_cfg.features.dim);
    let flat = random_features(&scaled_cfg, 3, 9);
    let features = Tensor::from_vec(flat.clone(), (3, w, d), &Device::Cpu).unwrap();
    let plain_d = values(&plain.displacement(&features).unwrap());
    let scaled_d = values(&scaled.displacement(&features).unwrap());
    let fused_d = values(&fused.displacement(&features).unwrap());
    let expected: Vec<f32> = plain_d.iter().map(|v| v * 0.01).collect();
    assert!(relative_diff(&scaled_d, &expected) < 1e-6);
    assert!(relative_diff(&fused_d, &expected) < 1e-5);
    let engine = hava_engine::Stage1Engine::from_varmap(
        &scaled_cfg,
        &template.offsets,
        &template.indices,
        &varmap,
    )
    .unwrap();
    let mut ws = hava_engine::Workspace::new(2);
    let got = engine.forward(&mut ws, &flat, None).unwrap();
    assert!(relative_diff(&got, &expected) < 1e-4);
}
