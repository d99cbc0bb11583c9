//! Finite-difference checks of the backward passes training relies on (some
//! candle 0.11 backward ops are wrong, `scatter_add`'s among them, so every one used is
//! checked). In f64, against
//! central differences.

mod common;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use common::{csr_from_edges, pseudo_random};
use hava_model::NeighbourGraph;
use hava_model::conv::TimeConv;
use hava_model::psm::LstmLayer;

/// Compares d loss / d x from backprop with central differences, for every element of `x`.
fn check_gradient(what: &str, x: &Tensor, loss: impl Fn(&Tensor) -> Tensor) {
    let var = Var::from_tensor(x).unwrap();
    let grads = loss(var.as_tensor()).backward().unwrap();
    let analytic = grads
        .get(var.as_tensor())
        .unwrap_or_else(|| panic!("{what}: no gradient"))
        .flatten_all()
        .unwrap()
        .to_vec1::<f64>()
        .unwrap();
    let base = x.flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let eps = 1e-6;
    let eval = |v: &[f64]| {
        let t = Tensor::from_slice(v, x.shape(), x.device()).unwrap();
        loss(&t).to_scalar::<f64>().unwrap()
    };
    let mut worst = 0f64;
    for i in 0..base.len() {
        let mut plus = base.clone();
        plus[i] += eps;
        let mut minus = base.clone();
        minus[i] -= eps;
        let numeric = (eval(&plus) - eval(&minus)) / (2.0 * eps);
        let err = (numeric - analytic[i]).abs() / (1.0 + numeric.abs());
        worst = worst.max(err);
    }
    assert!(
        worst < 1e-6,
        "{what}: gradient differs from finite differences by {worst:e}"
    );
}

fn random(shape: &[usize], seed: u64) -> Tensor {
    let n = shape.iter().product();
    let v: Vec<f64> = pseudo_random(n, seed).into_iter().map(f64::from).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

/// A weighted sum, so every output element gets its own gradient weight.
fn weighted_sum(y: &Tensor, seed: u64) -> Tensor {
    (y * random(y.dims(), seed)).unwrap().sum_all().unwrap()
}

#[test]
fn neighbour_sum_gradient_matches_finite_differences() {
    // Irregular degrees (a hub, a leaf, an isolated vertex) so wrong scatter rules show.
    let edges = [[0, 1], [0, 2], [0, 3], [0, 4], [1, 2], [3, 4], [4, 5]];
    let (offsets, indices) = csr_from_edges(7, &edges);
    let graph = NeighbourGraph::from_csr(&offsets, &indices, &Device::Cpu).unwrap();
    let x = random(&[2, 7, 3], 1);
    check_gradient("neighbour sum", &x, |x| {
        weighted_sum(&graph.neighbour_sum(x).unwrap(), 2)
    });
}

fn time_conv(weight: &Tensor, bias: &Tensor, stride: usize, padding: usize) -> TimeConv {
    let (out, inp, kernel) = weight.dims3().unwrap();
    let tensors = std::collections::HashMap::from([
        ("c.weight".to_string(), weight.clone()),
        ("c.bias".to_string(), bias.clone()),
    ]);
    let vb = VarBuilder::from_tensors(tensors, DType::F64, &Device::Cpu);
    TimeConv::new(inp, out, kernel, stride, padding, vb.pp("c")).unwrap()
}

#[test]
fn time_conv_gradients_match_finite_differences_for_alm_and_agm_shapes() {
    // ALM's valid stride-1 convolution, AGM's strided padded one, and AGM's last layer
    // (two frames in, one out), where candle's own conv1d backward panics.
    for (len, kernel, stride, padding) in [(9, 4, 1, 0), (9, 3, 2, 1), (2, 3, 2, 1)] {
        let what = format!("len {len} k{kernel} s{stride} p{padding}");
        let x = random(&[2, len, 3], 3);
        let w = random(&[4, 3, kernel], 4);
        let b = random(&[4], 5);
        check_gradient(&format!("conv input, {what}"), &x, |x| {
            weighted_sum(&time_conv(&w, &b, stride, padding).forward(x).unwrap(), 6)
        });
        check_gradient(&format!("conv weight, {what}"), &w, |w| {
            weighted_sum(&time_conv(w, &b, stride, padding).forward(&x).unwrap(), 6)
        });
        check_gradient(&format!("conv bias, {what}"), &b, |b| {
            weighted_sum(&time_conv(&w, b, stride, padding).forward(&x).unwrap(), 6)
        });
    }
}

#[test]
fn leaky_relu_gradient_matches_finite_differences() {
    // Values kept away from 0, where the derivative jumps.
    let x = random(&[3, 5], 6);
    let x = (x.sign().unwrap() * 0.05 + x).unwrap();
    check_gradient("leaky relu", &x, |x| {
        weighted_sum(&candle_nn::ops::leaky_relu(x, 0.2).unwrap(), 7)
    });
}

#[test]
fn lstm_step_gradients_match_finite_differences() {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F64, &Device::Cpu);
    let layer = LstmLayer::new(3, 4, 0, vb.pp("lstm")).unwrap();
    let x = random(&[2, 3], 8);
    let h = random(&[2, 4], 9);
    let c = random(&[2, 4], 10);
    let loss = |x: &Tensor, h: &Tensor, c: &Tensor| {
        let (h1, c1) = layer.step(x, h, c).unwrap();
        (weighted_sum(&h1, 11) + weighted_sum(&c1, 12)).unwrap()
    };
    check_gradient("lstm input", &x, |x| loss(x, &h, &c));
    check_gradient("lstm h", &h, |h| loss(&x, h, &c));
    check_gradient("lstm c", &c, |c| loss(&x, &h, c));
    // The weights: rebuild the layer from a perturbed w_hh.
    let w_hh = varmap.data().lock().unwrap()["lstm.weight_hh_l0"]
        .as_tensor()
        .clone();
    check_gradient("lstm weight_hh", &w_hh, |w| {
        let mut tensors: std::collections::HashMap<String, Tensor> = varmap
            .data()
            .lock()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
            .collect();
        tensors.insert("lstm.weight_hh_l0".into(), w.clone());
        let vb = VarBuilder::from_tensors(tensors, DType::F64, &Device::Cpu);
        let l = LstmLayer::new(3, 4, 0, vb.pp("lstm")).unwrap();
        let (h1, c1) = l.step(&x, &h, &c).unwrap();
        (weighted_sum(&h1, 11) + weighted_sum(&c1, 12)).unwrap()
    });
}
