//! The mesh neighbour structure, the neighbour sum `out_i = sum_{j in N(i)} x_j` and the
//! GraphConv layer built on it.
//!
//! The sum is built on `index_select` + `index_add`, whose backward passes are correct in
//! candle 0.11 (its `scatter_add` backward is not: `tests/gradients.rs` shows both). The tests check the
//! gradient by finite differences.
//!
//! A graph may also carry a [`FusedFsm`]: the whole fusion module (GraphConv layers and
//! output Linear) as one differentiable op (hava-engine's fused kernels), which
//! [`crate::fsm::Fsm`] then uses instead of composing candle ops; the composite path stays
//! the reference it is tested against. The graph, its layer and the fused op's trait name
//! one another, so they share this module (FsM builds on it, not the other way round).
//!
//! GraphConv is pytorch3d's: `y_i = w0(x_i) + sum_{j in N(i)} w1(x_j)` where `w0` and `w1`
//! are Linear layers with biases (so the neighbour term carries `deg(i) * b1`); the
//! `lg-mlp` ablation drops `w1` and the neighbour term. Fresh weights as pytorch3d
//! initialises them (normal, std 0.01, zero bias).

use std::sync::Arc;

use candle_core::{Device, Tensor};
use candle_nn::{Init, Linear, VarBuilder};

use crate::error::{ModelError, Result};
use crate::linear::{linear_init, linear_rows};

/// FsM as one differentiable op: the GraphConv `layers` (LeakyReLU after each, residual
/// from layer 1) then the `out` Linear, on layer 0's input `[local | global | mlm]` given
/// in parts (`local (B, N, c)`, `global (B, s)` for every vertex, `mlm (N, m)` for every
/// frame; at least one of `local` and `global`), `-> (B, N, out)`, with gradients for
/// `local`, `global` and every weight.
pub trait FusedFsm: std::fmt::Debug + Send + Sync {
    fn forward(
        &self,
        local: Option<&Tensor>,
        global: Option<&Tensor>,
        mlm: &Tensor,
        layers: &[GraphConv],
        out: &Linear,
        leaky_slope: f64,
    ) -> Result<Tensor>;
}

/// Neighbour lists of a mesh, in CSR form, ready for the neighbour sum.
#[derive(Debug, Clone)]
pub struct NeighbourGraph {
    vertex_count: usize,
    directed_edges: usize,
    /// For every stored (row, neighbour) pair: the neighbour (gathered from).
    sources: Tensor,
    /// For every stored pair: the row (accumulated into).
    targets: Tensor,
    fused: Option<Arc<dyn FusedFsm>>,
}

impl NeighbourGraph {
    /// Builds the graph from CSR slices: the neighbours of vertex `i` are
    /// `indices[offsets[i]..offsets[i + 1]]`. Each undirected mesh edge should appear once
    /// in each direction (as `hava_mesh::topology::Csr` provides).
    pub fn from_csr(offsets: &[u32], indices: &[u32], device: &Device) -> Result<Self> {
        let Some((&first, _)) = offsets.split_first() else {
            return Err(ModelError::Graph(
                "offsets is empty (needs vertex_count + 1 entries)".into(),
            ));
        };
        let vertex_count = offsets.len() - 1;
        if vertex_count == 0 {
            return Err(ModelError::Graph("the mesh has no vertices".into()));
        }
        if first != 0 {
            return Err(ModelError::Graph(format!(
                "offsets[0] = {first}, must be 0"
            )));
        }
        if let Some(i) = offsets.windows(2).position(|w| w[1] < w[0]) {
            return Err(ModelError::Graph(format!(
                "offsets decrease at vertex {i}: {} then {}",
                offsets[i],
                offsets[i + 1]
            )));
        }
        let last = offsets[vertex_count] as usize;
        if last != indices.len() {
            return Err(ModelError::Graph(format!(
                "offsets end at {last} but there are {} indices",
                indices.len()
            )));
        }
        if let Some(bad) = indices.iter().find(|&&j| j as usize >= vertex_count) {
            return Err(ModelError::Graph(format!(
                "neighbour index {bad} out of range for {vertex_count} vertices"
            )));
        }
        let targets: Vec<u32> = (0..vertex_count)
            .flat_map(|i| {
                let n = offsets[i + 1] - offsets[i];
                std::iter::repeat_n(i as u32, n as usize)
            })
            .collect();
        Ok(Self {
            vertex_count,
            directed_edges: indices.len(),
            sources: Tensor::new(indices, device)?,
            targets: Tensor::new(targets.as_slice(), device)?,
            fused: None,
        })
    }

    /// The same graph, whose FsM runs as `fused` (built for this mesh).
    pub fn with_fused(mut self, fused: Arc<dyn FusedFsm>) -> Self {
        self.fused = Some(fused);
        self
    }

    /// The fused FsM op, when one is attached.
    pub fn fused(&self) -> Option<&dyn FusedFsm> {
        self.fused.as_deref()
    }

    /// Number of vertices N.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Number of stored (vertex, neighbour) pairs: twice the undirected edge count.
    pub fn directed_edges(&self) -> usize {
        self.directed_edges
    }

    /// `out[b, i, :] = sum_{j in N(i)} x[b, j, :]` for `x` of shape (B, N, C).
    pub fn neighbour_sum(&self, x: &Tensor) -> Result<Tensor> {
        let (_, n, _) = x.dims3()?;
        if n != self.vertex_count {
            return Err(ModelError::Input(format!(
                "neighbour sum over {n} vertices, but the graph has {}",
                self.vertex_count
            )));
        }
        if self.directed_edges == 0 {
            return Ok(x.zeros_like()?);
        }
        let gathered = x.index_select(&self.sources, 1)?;
        Ok(x.zeros_like()?.index_add(&self.targets, &gathered, 1)?)
    }
}

/// One pytorch3d-style graph convolution.
#[derive(Debug, Clone)]
pub struct GraphConv {
    w0: Linear,
    /// None in the no-edges ablation.
    w1: Option<Linear>,
}

/// pytorch3d's GraphConv initialisation: weights normal with std 0.01, biases zero.
const GRAPH_CONV_INIT: Init = Init::Randn {
    mean: 0.0,
    stdev: 0.01,
};

impl GraphConv {
    /// The Linear applied to each vertex's own feature.
    pub fn w0(&self) -> &Linear {
        &self.w0
    }

    /// The Linear applied to the neighbours' features (None without edges).
    pub fn w1(&self) -> Option<&Linear> {
        self.w1.as_ref()
    }

    pub fn new(in_dim: usize, out_dim: usize, use_edges: bool, vb: VarBuilder) -> Result<Self> {
        let w0 = linear_init(in_dim, out_dim, GRAPH_CONV_INIT, vb.pp("w0"))?;
        let w1 = if use_edges {
            Some(linear_init(in_dim, out_dim, GRAPH_CONV_INIT, vb.pp("w1"))?)
        } else {
            None
        };
        Ok(Self { w0, w1 })
    }

    /// `x (B, N, in)` -> `(B, N, out)`.
    pub fn forward(&self, x: &Tensor, graph: &NeighbourGraph) -> Result<Tensor> {
        let own = linear_rows(&self.w0, x)?;
        match &self.w1 {
            Some(w1) => Ok((own + graph.neighbour_sum(&linear_rows(w1, x)?)?)?),
            None => Ok(own),
        }
    }
}
