//! Stage 1 (all ablation variants) and PsM against the PyTorch reference written in
//! scripts/fixtures/torch/model_parity.py: every intermediate and the outputs.

mod common;

use candle_nn::VarBuilder;
use common::*;
use hava_model::{DType, Device, Psm, Stage1, Variant};

const TOL: f32 = 1e-5;

fn check_stage1(variant: Variant) {
    let name = variant.name();
    let weights = load_fixture(&format!("stage1_{name}.weights.safetensors"));
    let io = load_fixture(&format!("stage1_{name}.io.safetensors"));
    let cfg = tiny_config(variant);
    let n = io["template"].dim(0).unwrap();
    let (offsets, indices) = csr_from_edges(n, &edges_of(&io["edges"]));
    let vb = VarBuilder::from_tensors(weights, DType::F32, &Device::Cpu);
    let model = Stage1::new(&cfg, &offsets, &indices, vb).expect("model builds from torch weights");
    let d = &io["features"];

    match model.alm() {
        Some(alm) => assert_close(
            &format!("{name} alm"),
            &alm.forward(d).unwrap(),
            &io["alm_out"],
            TOL,
        ),
        None => assert!(!io.contains_key("alm_out")),
    }
    match model.agm() {
        Some(agm) => assert_close(
            &format!("{name} agm"),
            &agm.forward(d).unwrap(),
            &io["agm_out"],
            TOL,
        ),
        None => assert!(!io.contains_key("agm_out")),
    }
    assert_close(&format!("{name} mlm"), model.mlm(), &io["mlm"], TOL);
    let fused = model.fused_features(d).unwrap();
    assert_close(&format!("{name} fsm input"), &fused, &io["fsm_in"], TOL);
    // Each GraphConv layer from the reference's own input isolates layer errors.
    let mut x = io["fsm_in"].clone();
    for k in 0..cfg.fsm.layers {
        let y = model.fsm().layer_forward(k, &x, model.graph()).unwrap();
        assert_close(
            &format!("{name} gcn{k}"),
            &y,
            &io[&format!("gcn{k}_out")],
            TOL,
        );
        x = io[&format!("gcn{k}_out")].clone();
    }
    assert_close(
        &format!("{name} displacement"),
        &model.displacement(d).unwrap(),
        &io["displacement"],
        TOL,
    );
    let verts = model.forward(d, &io["template"]).unwrap();
    assert_close(&format!("{name} vertices"), &verts, &io["vertices"], TOL);
}

#[test]
fn stage1_full_model_matches_pytorch() {
    check_stage1(Variant::LgGcn);
}

#[test]
fn stage1_without_global_module_matches_pytorch() {
    check_stage1(Variant::LGcn);
}

#[test]
fn stage1_without_local_module_matches_pytorch() {
    check_stage1(Variant::GGcn);
}

#[test]
fn stage1_without_graph_edges_matches_pytorch() {
    check_stage1(Variant::LgMlp);
}

#[test]
fn psm_matches_pytorch_conv_lstm_linear() {
    let weights = load_fixture("psm.weights.safetensors");
    let io = load_fixture("psm.io.safetensors");
    let cfg = tiny_config(Variant::LgGcn);
    let vb = VarBuilder::from_tensors(weights, DType::F32, &Device::Cpu);
    let psm = Psm::new(&cfg, vb.pp("psm")).expect("psm builds from torch weights");
    let pose = psm.forward(&io["mels"]).unwrap();
    assert_close("psm pose", &pose, &io["pose"], TOL);
}
