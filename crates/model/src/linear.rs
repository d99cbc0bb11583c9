//! Linear layers as the modules build them: seeded fresh weights with a zero bias, and one
//! Linear applied to every row of a `(B, N, C)` tensor.

use candle_core::{Module, Tensor};
use candle_nn::{Init, Linear, VarBuilder};

use crate::error::Result;

/// A Linear whose fresh weights are drawn from `weight_init` and whose fresh bias is 0
/// (loaded weights are used as they are).
pub(crate) fn linear_init(
    in_dim: usize,
    out_dim: usize,
    weight_init: Init,
    vb: VarBuilder,
) -> Result<Linear> {
    let weight = vb.get_with_hints((out_dim, in_dim), "weight", weight_init)?;
    let bias = vb.get_with_hints(out_dim, "bias", Init::Const(0.0))?;
    Ok(Linear::new(weight, Some(bias)))
}

/// Applies a Linear to every row of a (B, N, C) tensor as one matrix product.
pub(crate) fn linear_rows(linear: &Linear, x: &Tensor) -> Result<Tensor> {
    let (b, n, c) = x.dims3()?;
    let y = linear.forward(&x.reshape((b * n, c))?)?;
    let out = y.dim(1)?;
    Ok(y.reshape((b, n, out))?)
}
