//! The assembled stage-1 network ([`Stage1`]): speech-feature windows + template ->
//! animated vertices, one mesh per frame.
//!
//! `[ALM(d) | AGM(d) broadcast | MLM] -> FsM -> displacement; output = template + it`.
//! Which of ALM / AGM / graph edges take part is the config's `variant`.
//!
//! Input normalisation: a checkpoint may carry `input_norm.{mean,std}` (`D` values each, the
//! training corpus's per-dimension feature statistics, see [`crate::norm`]); every window
//! (zero padding included) is then `(d - mean) / std` before ALM and AGM. Whisper's encoder
//! states mix dimensions of very different scales; checkpoints without the statistics take
//! raw features.

use std::sync::Arc;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;

use crate::agm::Agm;
use crate::alm::Alm;
use crate::config::ModelConfig;
use crate::error::{ModelError, Result};
use crate::fsm::Fsm;
use crate::graph::{FusedFsm, NeighbourGraph};
use crate::mlm::fourier_embedding;
use crate::norm::InputNorm;

#[derive(Debug, Clone)]
pub struct Stage1 {
    cfg: ModelConfig,
    graph: NeighbourGraph,
    norm: Option<InputNorm>,
    alm: Option<Alm>,
    agm: Option<Agm>,
    mlm: Tensor,
    fsm: Fsm,
}

impl Stage1 {
    /// Builds stage 1 for a mesh whose neighbour lists are the CSR slices (neighbours of
    /// vertex i: `indices[offsets[i]..offsets[i + 1]]`, each edge in both directions).
    /// Weights come from `vb` at the paths `alm`, `agm`, `fsm`.
    pub fn new(
        cfg: &ModelConfig,
        offsets: &[u32],
        indices: &[u32],
        vb: VarBuilder,
    ) -> Result<Self> {
        cfg.validate().map_err(|message| ModelError::Config {
            origin: "<in memory>".into(),
            message,
        })?;
        let device = vb.device().clone();
        let graph = NeighbourGraph::from_csr(offsets, indices, &device)?;
        let n = graph.vertex_count();
        let norm = InputNorm::load(cfg.features.dim, &vb)?;
        let alm = if cfg.variant.has_alm() {
            Some(Alm::new(cfg, n, vb.pp("alm"))?)
        } else {
            None
        };
        let agm = if cfg.variant.has_agm() {
            Some(Agm::new(cfg, vb.pp("agm"))?)
        } else {
            None
        };
        let mlm = fourier_embedding(n, cfg.mlm.frequencies, &device)?;
        let fsm = Fsm::new(cfg, vb.pp("fsm"))?;
        Ok(Self {
            cfg: cfg.clone(),
            graph,
            norm,
            alm,
            agm,
            mlm,
            fsm,
        })
    }

    /// The same model with its FsM run as `fused` (see [`crate::graph::FusedFsm`]);
    /// weights are shared, not copied.
    pub fn with_fused_fsm(mut self, fused: Arc<dyn FusedFsm>) -> Self {
        self.graph = self.graph.with_fused(fused);
        self
    }

    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }
    pub fn graph(&self) -> &NeighbourGraph {
        &self.graph
    }
    pub fn vertex_count(&self) -> usize {
        self.graph.vertex_count()
    }
    pub fn alm(&self) -> Option<&Alm> {
        self.alm.as_ref()
    }
    /// Whether the model normalises its input windows (`input_norm.*` in its weights).
    pub fn normalises_input(&self) -> bool {
        self.norm.is_some()
    }
    pub fn agm(&self) -> Option<&Agm> {
        self.agm.as_ref()
    }
    pub fn fsm(&self) -> &Fsm {
        &self.fsm
    }
    /// The constant MLM embedding, `(N, 2F + 1)`.
    pub fn mlm(&self) -> &Tensor {
        &self.mlm
    }
    pub fn device(&self) -> &Device {
        self.mlm.device()
    }

    fn check_features(&self, features: &Tensor) -> Result<usize> {
        let f = &self.cfg.features;
        match features.dims() {
            &[b, w, d] if w == f.window && d == f.dim && features.dtype() == DType::F32 => Ok(b),
            dims => Err(ModelError::Input(format!(
                "speech features must be f32 (frames, {}, {}) windows of backend '{}', got {:?} {dims:?}",
                f.window,
                f.dim,
                f.backend,
                features.dtype()
            ))),
        }
    }

    /// The parts of FsM's per-vertex input: the local feature `(B, N, c_local)` and the
    /// global one `(B, s)` (each None when the variant lacks its module).
    fn feature_parts(&self, features: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        self.check_features(features)?;
        let normalised;
        let features = match &self.norm {
            Some(norm) => {
                normalised = norm.apply(features)?;
                &normalised
            }
            None => features,
        };
        let local = self.alm.as_ref().map(|a| a.forward(features)).transpose()?;
        let global = self.agm.as_ref().map(|a| a.forward(features)).transpose()?;
        Ok((local, global))
    }

    /// The per-vertex feature fed to FsM: `(B, N, fsm_in_dim)`, `[local | global | mlm]`.
    pub fn fused_features(&self, features: &Tensor) -> Result<Tensor> {
        let (local, global) = self.feature_parts(features)?;
        crate::fsm::concat_parts(local.as_ref(), global.as_ref(), &self.mlm)
    }

    /// Speech-feature windows `(B, W, D)` -> vertex displacements `(B, N, 3)` (through the
    /// graph's fused FsM when it carries one).
    pub fn displacement(&self, features: &Tensor) -> Result<Tensor> {
        let (local, global) = self.feature_parts(features)?;
        self.fsm
            .forward_parts(local.as_ref(), global.as_ref(), &self.mlm, &self.graph)
    }

    /// Speech-feature windows `(B, W, D)` and template `(N, 3)` -> vertices `(B, N, 3)`.
    pub fn forward(&self, features: &Tensor, template: &Tensor) -> Result<Tensor> {
        let n = self.vertex_count();
        if template.dims() != [n, 3] {
            return Err(ModelError::Input(format!(
                "template must be ({n}, 3) for this mesh, got {:?}",
                template.dims()
            )));
        }
        let d = self.displacement(features)?;
        Ok(d.broadcast_add(&template.unsqueeze(0)?)?)
    }
}
