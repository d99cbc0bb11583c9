//! Fusion module (FsM): GraphConv layers ([`GraphConv`], pytorch3d's, in [`crate::graph`])
//! over the mesh, then Linear -> 3 displacement.
//!
//! Layer 0 maps the concatenated [local, global, mlm] feature to `hidden` and has no
//! residual (its input and output widths differ); layers 1.. are `x + GraphConv(x)`. Every
//! layer is followed by a LeakyReLU. The `lg-mlp` ablation builds its layers without
//! edges. Fresh weights: GraphConv as pytorch3d initialises it; `fsm.out` zero, so training
//! starts from the static template.
//! Weights: `fsm.gcn{k}.w0`, `fsm.gcn{k}.w1`, `fsm.out`.

use candle_core::Tensor;
use candle_nn::{Init, Linear, VarBuilder};

use crate::config::ModelConfig;
use crate::error::Result;
// FsM's layer lives beside the graph it convolves over (the fused op's trait names it
// too); this path stays for the crates that name it here.
pub use crate::graph::GraphConv;
use crate::graph::NeighbourGraph;
use crate::linear::{linear_init, linear_rows};

/// Layer 0's input `[local | global | mlm]` `(B, N, fsm_in_dim)` from its parts
/// (`local (B, N, c)`, `global (B, s)` broadcast to every vertex, `mlm (N, m)` to every
/// frame; at least one of `local` and `global`).
pub fn concat_parts(
    local: Option<&Tensor>,
    global: Option<&Tensor>,
    mlm: &Tensor,
) -> Result<Tensor> {
    let frames = match (local, global) {
        (Some(l), _) => l.dim(0)?,
        (None, Some(g)) => g.dim(0)?,
        (None, None) => {
            return Err(crate::ModelError::Input(
                "FsM needs a local or a global feature".into(),
            ));
        }
    };
    let (n, m) = mlm.dims2()?;
    let mut parts = Vec::with_capacity(3);
    if let Some(l) = local {
        parts.push(l.clone());
    }
    if let Some(g) = global {
        let s = g.dim(1)?;
        parts.push(g.unsqueeze(1)?.broadcast_as((frames, n, s))?);
    }
    parts.push(mlm.unsqueeze(0)?.broadcast_as((frames, n, m))?);
    Ok(Tensor::cat(&parts, 2)?)
}

#[derive(Debug, Clone)]
pub struct Fsm {
    layers: Vec<GraphConv>,
    out: Linear,
    leaky_slope: f64,
    output_scale: f64,
}

impl Fsm {
    /// `vb` is the `fsm` path of the model.
    pub fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let s = &cfg.fsm;
        let mut layers = Vec::with_capacity(s.layers);
        let mut width = cfg.fsm_in_dim();
        for k in 0..s.layers {
            layers.push(GraphConv::new(
                width,
                s.hidden,
                cfg.variant.has_edges(),
                vb.pp(format!("gcn{k}")),
            )?);
            width = s.hidden;
        }
        // Zero-initialised: an untrained model predicts the template itself.
        let out = linear_init(s.hidden, 3, Init::Const(0.0), vb.pp("out"))?;
        Ok(Self {
            layers,
            out,
            leaky_slope: s.leaky_slope,
            output_scale: s.output_scale,
        })
    }

    /// The GraphConv layers, in order.
    pub fn layers(&self) -> &[GraphConv] {
        &self.layers
    }

    /// Output of layer `k` (with residual and activation) for its input `x`.
    pub fn layer_forward(&self, k: usize, x: &Tensor, graph: &NeighbourGraph) -> Result<Tensor> {
        let y = self.layers[k].forward(x, graph)?;
        let y = if k == 0 { y } else { (y + x)? };
        Ok(candle_nn::ops::leaky_relu(&y, self.leaky_slope)?)
    }

    /// Per-vertex features `(B, N, fsm_in_dim)` -> displacements `(B, N, 3)`.
    pub fn forward(&self, x: &Tensor, graph: &NeighbourGraph) -> Result<Tensor> {
        self.reference_forward(x, graph)
    }

    /// [`Fsm::forward`] on layer 0's input given in parts (see
    /// [`crate::graph::FusedFsm`]): the graph's fused op when it carries one, otherwise
    /// the parts concatenated and the layers composed from candle ops.
    pub fn forward_parts(
        &self,
        local: Option<&Tensor>,
        global: Option<&Tensor>,
        mlm: &Tensor,
        graph: &NeighbourGraph,
    ) -> Result<Tensor> {
        if let Some(fused) = graph.fused() {
            let d = fused.forward(
                local,
                global,
                mlm,
                &self.layers,
                &self.out,
                self.leaky_slope,
            )?;
            return self.scaled(d);
        }
        self.reference_forward(&concat_parts(local, global, mlm)?, graph)
    }

    /// FsM composed from candle ops, whatever the graph carries (the reference the fused
    /// op is tested against).
    pub fn reference_forward(&self, x: &Tensor, graph: &NeighbourGraph) -> Result<Tensor> {
        let mut x = x.clone();
        for k in 0..self.layers.len() {
            x = self.layer_forward(k, &x, graph)?;
        }
        self.scaled(linear_rows(&self.out, &x)?)
    }

    /// The output Linear's result in mesh units (`fsm.output_scale`).
    fn scaled(&self, d: Tensor) -> Result<Tensor> {
        if self.output_scale == 1.0 {
            return Ok(d);
        }
        Ok(d.affine(self.output_scale, 0.0)?)
    }
}
